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
    PPR_STATE_ROWS(PPR_START_ROW, X) \
    X(step_size, "step_size", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.01, 1e-6, 1.0, "s", step_size, "Largest internal RK4 step; steps are cut to land on every communication point")

/* The six state variables: R(X, id, index, Table 1 start, unit, description) for each, so that
 * the state is declared once whether a model outputs it (the plants) or reads it (a controller). */
#define PPR_STATE_ROWS(R, X) \
    R(X, x, 0, 0.5, "m", "X carriage position") \
    R(X, y, 1, 0.5, "m", "Y carriage position") \
    R(X, theta, 2, 1.0, "rad", "Arm angle from the X axis") \
    R(X, vx, 3, 0.0, "m/s", "X carriage velocity") \
    R(X, vy, 4, 0.0, "m/s", "Y carriage velocity") \
    R(X, omega, 5, 0.0, "rad/s", "Arm angular velocity")

#define PPR_START_ROW(X, id, i, start, u, desc) \
    X(id##0, #id "0", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, start, -PPR_MAX_STATE, PPR_MAX_STATE, u, z0[i], \
      "Start state: " desc)
#define PPR_STATE_OUTPUT(X, id, i, start, u, desc) \
    X(id, #id, VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, u, z[i], desc)
#define PPR_STATE_OUTPUTS(X) PPR_STATE_ROWS(PPR_STATE_OUTPUT, X)

#endif
