/* Variable-table rows shared by the PPR FMUs (format: see
 * fmi/model_api.h): the robot parameters of Table 1 (start values), the
 * initial state, the integrator step, and the six state outputs.  R is the
 * ModelData member that holds the PPRParams. */
#ifndef PPR_VARIABLES_H
#define PPR_VARIABLES_H

/* Declared ranges (modelDescription.xml min/max; fmi2SetReal refuses a value outside): what the
 * FMUs are built and tested for.  Within them the arithmetic of a 32 s run stays finite; beyond
 * them a parameter is no longer a robot (a 1e308 kg carriage overflows M(q) h(q, q')). */
#define PPR_MAX_COEFF 1e6    /* masses [kg], inertia [kg m2], damping, gains, force limit */
#define PPR_MAX_LENGTH 1e3   /* lengths, semi-axes [m] */
#define PPR_MAX_STATE 1e3    /* |start state|, |goal|, |obstacle centre| [m, rad, m/s, rad/s] */

#define PPR_ROBOT_VARIABLES(X, R) PPR_MASS_VARIABLES(X, R) PPR_START_VARIABLES(X)

/* The robot's masses, inertia and damping (Table 1), in the settings struct R. */
#define PPR_MASS_VARIABLES(X, R) \
    X(m_x, "m_x", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.5, 0.0, PPR_MAX_COEFF, "kg", R.m_x, "Mass of the X carriage") \
    X(m_y, "m_y", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.8, 0.0, PPR_MAX_COEFF, "kg", R.m_y, "Mass of the Y carriage") \
    X(m, "m", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.5, 0.0, PPR_MAX_COEFF, "kg", R.m, "Mass of the arm") \
    X(l_g, "l_g", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.2, 0.0, PPR_MAX_LENGTH, "m", R.l_g, "Distance from the arm pivot to its centre of mass") \
    X(I, "I", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 6.7e-3, 0.0, PPR_MAX_COEFF, "kg.m2", R.I, "Moment of inertia of the arm about its centre of mass") \
    X(d_x, "d_x", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.001, 0.0, PPR_MAX_COEFF, "N.s/m", R.d_x, "Viscous damping of the X carriage") \
    X(d_y, "d_y", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.001, 0.0, PPR_MAX_COEFF, "N.s/m", R.d_y, "Viscous damping of the Y carriage") \
    X(d_theta, "d_theta", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.01, 0.0, PPR_MAX_COEFF, "N.m.s/rad", R.d_theta, "Viscous damping of the arm joint")

/* The start state and the internal step: the models that integrate (z0, step_size). */
#define PPR_START_VARIABLES(X) \
    X(x0, "x0", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.5, -PPR_MAX_STATE, PPR_MAX_STATE, "m", z0[0], "Initial X carriage position") \
    X(y0, "y0", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.5, -PPR_MAX_STATE, PPR_MAX_STATE, "m", z0[1], "Initial Y carriage position") \
    X(theta0, "theta0", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 1.0, -PPR_MAX_STATE, PPR_MAX_STATE, "rad", z0[2], "Initial arm angle from the X axis") \
    X(vx0, "vx0", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "m/s", z0[3], "Initial X carriage velocity") \
    X(vy0, "vy0", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "m/s", z0[4], "Initial Y carriage velocity") \
    X(omega0, "omega0", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "rad/s", z0[5], "Initial arm angular velocity") \
    X(step_size, "step_size", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.01, 1e-6, 1.0, "s", step_size, "Largest internal RK4 step; steps are cut to land on every communication point")

#define PPR_STATE_OUTPUTS(X) \
    X(x, "x", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "m", z[0], "X carriage position") \
    X(y, "y", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "m", z[1], "Y carriage position") \
    X(theta, "theta", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "rad", z[2], "Arm angle from the X axis") \
    X(vx, "vx", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "m/s", z[3], "X carriage velocity") \
    X(vy, "vy", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "m/s", z[4], "Y carriage velocity") \
    X(omega, "omega", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "rad/s", z[5], "Arm angular velocity")

#endif
