/* Variable-table rows of the switched controller's laws (format: see fmi/model_api.h), shared by
 * PPRSCTM and PPRController: the PD gains of eq. (7), the goal, the force limit and the
 * singularity handling.  The ModelData holding them has an SCTMSettings member `set`. */
#ifndef SCTM_VARIABLES_H
#define SCTM_VARIABLES_H

#include "ppr_variables.h"   /* PPR_MAX_COEFF, PPR_MAX_STATE */

#define SCTM_DLS(X, i, n, law) \
    X(dls_lambda_##n, "dls_lambda[" #n "]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, 0.0, 10.0, "", set.dls_lambda[i], "Damping of " law " solved by damped least squares at every state, F = Mc^T (Mc Mc^T + lambda^2 I)^-1 (s*'' + N h), continuous through its singularity (0: the exact law of eq. (6), damped only where |det(Mc)| < det_min)")

#define SCTM_LAW_VARIABLES(X) \
    X(Kp_1, "Kp[1]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 8.0, 0.0, PPR_MAX_COEFF, "1/s2", set.Kp[0], "Position gain of x, eq. (7)") \
    X(Kp_2, "Kp[2]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 8.0, 0.0, PPR_MAX_COEFF, "1/s2", set.Kp[1], "Position gain of y, eq. (7)") \
    X(Kp_3, "Kp[3]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 15.0, 0.0, PPR_MAX_COEFF, "1/s2", set.Kp[2], "Position gain of theta, eq. (7)") \
    X(Kv_1, "Kv[1]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 4.0, 0.0, PPR_MAX_COEFF, "1/s", set.Kv[0], "Velocity gain of x, eq. (7)") \
    X(Kv_2, "Kv[2]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 4.0, 0.0, PPR_MAX_COEFF, "1/s", set.Kv[1], "Velocity gain of y, eq. (7)") \
    X(Kv_3, "Kv[3]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 1.0, 0.0, PPR_MAX_COEFF, "1/s", set.Kv[2], "Velocity gain of theta, eq. (7)") \
    X(x_d, "x_d", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "m", set.goal[0], "Goal X carriage position") \
    X(y_d, "y_d", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "m", set.goal[1], "Goal Y carriage position") \
    X(theta_d, "theta_d", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "rad", set.goal[2], "Goal arm angle") \
    X(vx_d, "vx_d", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "m/s", set.goal[3], "Goal X carriage velocity") \
    X(vy_d, "vy_d", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "m/s", set.goal[4], "Goal Y carriage velocity") \
    X(omega_d, "omega_d", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "rad/s", set.goal[5], "Goal arm angular velocity") \
    X(f_max, "f_max", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 50.0, 0.0, PPR_MAX_COEFF, "N", set.f_max, "Actuator force limit per carriage: each law's force is clipped to [-f_max, f_max]") \
    X(det_min, "det_min", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 1e-9, 0.0, NONE, "", set.det_min, "Singularity guard: where |det(Mc)| < det_min the law solves by damped least squares") \
    SCTM_DLS(X, 0, 1, "law 1 (x, y)") SCTM_DLS(X, 1, 2, "law 2 (y, theta)") SCTM_DLS(X, 2, 3, "law 3 (x, theta)") \
    X(dls_sigma, "dls_sigma", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, 0.0, 10.0, "", set.dls_sigma, "With dls_lambda[k] > 0: the damping fades with Mc's smaller singular value sigma as dls_lambda[k] exp(-sigma^2 / (2 dls_sigma^2)), so that the law is nearly exact away from its singularity (0: the same damping at every state)") \
    X(smooth_limit, "smooth_limit", VT_BOOLEAN, CA_PARAMETER, VA_FIXED, IN_EXACT, 0, NONE, NONE, "", set.smooth_limit, "Limit each force smoothly by F / sqrt(1 + (F / f_max)^2) instead of clipping it to [-f_max, f_max] (a clip's kink costs RK4 its order where a force enters or leaves the limit)")

#endif
