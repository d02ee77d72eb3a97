within;
package PPR "PPR planar manipulator of Udawatta et al. (2002): two actuated carriages and a passive arm"
  // The types stand in for Modelica.Units.SI: rumoca ships no Modelica Standard Library, so
  // `import Modelica.Units.SI` does not resolve. Same names, quantities and units as the MSL.
  type Mass = Real(final quantity="Mass", final unit="kg", min=0);
  type Length = Real(final quantity="Length", final unit="m");
  type Angle = Real(final quantity="Angle", final unit="rad", displayUnit="deg");
  type Velocity = Real(final quantity="Velocity", final unit="m/s");
  type AngularVelocity = Real(final quantity="AngularVelocity", final unit="rad/s");
  type MomentOfInertia = Real(final quantity="MomentOfInertia", final unit="kg.m2", min=0);
  type Force = Real(final quantity="Force", final unit="N");
  type TranslationalDampingConstant = Real(final quantity="TranslationalDampingConstant",
    final unit="N.s/m", min=0);
  type RotationalDampingConstant = Real(final quantity="RotationalDampingConstant",
    final unit="N.m.s/rad", min=0);

  model Manipulator "Open-loop plant: carriage forces fx, fy in; state (x, y, theta, vx, vy, omega) out"
    // Geometry. The X carriage slides along the x axis and carries the Y carriage, which slides
    // along y and carries the pivot of the arm at (x, y). The arm turns freely (no actuator)
    // about the pivot; theta is its angle from the x axis, and its centre of mass is at
    //   (x + l_g cos(theta), y + l_g sin(theta)).
    // The robot moves in a horizontal plane: no potential energy, no gravity.
    //
    // Kinetic energy
    //   T = 1/2 m_x vx^2 + 1/2 m_y (vx^2 + vy^2)
    //     + 1/2 m ((vx - l_g sin(theta) omega)^2 + (vy + l_g cos(theta) omega)^2) + 1/2 I omega^2
    // Rayleigh dissipation  D = 1/2 (d_x vx^2 + d_y vy^2 + d_theta omega^2)
    // Lagrange's equations  d/dt(dT/dq') - dT/dq = Q - dD/dq',  q = (x, y, theta),  Q = (fx, fy, 0)
    // with the generalised momenta
    //   dT/dvx    = (m_x + m_y + m) vx - m l_g sin(theta) omega
    //   dT/dvy    = (m_y + m) vy + m l_g cos(theta) omega
    //   dT/domega = (m l_g^2 + I) omega + m l_g (cos(theta) vy - sin(theta) vx)
    // and dT/dx = dT/dy = 0, dT/dtheta = -m l_g omega (cos(theta) vx + sin(theta) vy).
    // The time derivatives are written out below (rumoca accepts der() of a variable only, not of
    // an expression). In the theta equation, the omega-times-velocity part of d/dt(dT/domega)
    // equals dT/dtheta and cancels.

    parameter Mass m_x = 0.5 "Mass of the X carriage (Table 1)";
    parameter Mass m_y = 0.8 "Mass of the Y carriage (Table 1)";
    parameter Mass m = 0.5 "Mass of the arm (Table 1)";
    parameter Length l_g = 0.2 "Distance from the arm pivot to its centre of mass (Table 1)";
    parameter MomentOfInertia I = 6.7e-3 "Moment of inertia of the arm about its centre of mass (Table 1)";
    parameter TranslationalDampingConstant d_x = 0.001 "Viscous damping of the X carriage (Table 1)";
    parameter TranslationalDampingConstant d_y = 0.001 "Viscous damping of the Y carriage (Table 1)";
    parameter RotationalDampingConstant d_theta = 0.01 "Viscous damping of the arm joint (Table 1)";

    input Force fx "Force on the X carriage";
    input Force fy "Force on the Y carriage";

    output Length x(start=0.5, fixed=true) "X carriage position";
    output Length y(start=0.5, fixed=true) "Y carriage position";
    output Angle theta(start=1.0, fixed=true) "Arm angle from the x axis";
    output Velocity vx(start=0.0, fixed=true) "X carriage velocity";
    output Velocity vy(start=0.0, fixed=true) "Y carriage velocity";
    output AngularVelocity omega(start=0.0, fixed=true) "Arm angular velocity";

  equation
    der(x) = vx;
    der(y) = vy;
    der(theta) = omega;

    // x: d/dt(dT/dvx) = fx - d_x vx
    (m_x + m_y + m)*der(vx) - m*l_g*(sin(theta)*der(omega) + cos(theta)*omega^2) = fx - d_x*vx;
    // y: d/dt(dT/dvy) = fy - d_y vy
    (m_y + m)*der(vy) + m*l_g*(cos(theta)*der(omega) - sin(theta)*omega^2) = fy - d_y*vy;
    // theta: d/dt(dT/domega) - dT/dtheta = -d_theta omega (the arm joint is passive)
    (m*l_g^2 + I)*der(omega) + m*l_g*(cos(theta)*der(vy) - sin(theta)*der(vx)) = -d_theta*omega;

    annotation(Documentation(info="<html><p>Eq. (1), (9), (10) of Udawatta, Watanabe, Izumi and
      Kiguchi (2002), M(q) q'' + h(q, q') = (fx, fy, 0), derived from the Lagrangian above.
      Parameters: Table 1. Start state: Case 1 of the paper.</p></html>"),
      experiment(StopTime=10.0, Interval=0.01));
  end Manipulator;
end PPR;
