/* PPRSCTM: the PPR manipulator with the switched computed-torque controller
 * inside; the Integer input `controller` selects the active partly stable
 * law.  It also accumulates, at every sample instant, the squared state
 * errors and the ellipse obstacle penalty of eq. (30)-(31), so that an
 * importer can weight them without reading the state at every sample. */
#ifndef CONFIG_H
#define CONFIG_H

#include "integrate.h"   /* Sampler; PPR_TIME_EPS, the FMI layer's tolerance on the communication point */
#include "model_api.h"
#include "ppr.h"
#include "ppr_variables.h"
#include "policy.h"
#include "sctm.h"
#include "sctm_variables.h"

#define MODEL_IDENTIFIER PPRSCTM
#define MODEL_NAME "PPRSCTM"
#define MODEL_GUID "{c7e2f9a4-31d6-4b8a-8e07-6a4d2b9f5c02}"
#define MODEL_DESCRIPTION \
    "PPR manipulator under the switching computed torque method (Udawatta et al. 2002): " \
    "three partly stable computed-torque laws, eq. (6)-(7), selected by an Integer input"
#define MODEL_STOP_TIME 32.0
#define MODEL_STEP_SIZE 0.01

typedef struct {
    double time;
    SCTMSettings set;
    double z0[PPR_NZ];
    double step_size, sample_period;
    double min_dwell;        /* the shortest time a law may hold before the next switch [s] (0: any) */
    int controller;          /* input */
    double z[PPR_NZ];        /* state = outputs */
    double F[PPR_M_U];       /* applied carriage forces at the current state */
    int saturated, near_singular;
    double det;
    double twin_deviation;
    SCTMCost cost;
    Sampler sampler;
    double twin_eps;         /* start offset of the twin state (0: no twin) */
    double twin[PPR_NZ];     /* the twin: the same schedule from z0 + twin_eps * (+ - + - + -) */
    SCTMCost twin_cost;      /* the twin's fragile-use watch (scratch, not an output) */
    SCTMPolicy policy;       /* the switching policy (policy.n_rules = 0: the controller input chooses) */
    int active_law;          /* the law in force at the end of the last step (0 before the first) */
} ModelData;

/* Obstacles 1..8 keep the value references they had before the shapes (their centre rows come
 * where they always were); obstacles 9..32, the shape rows and the vertex pool follow the last
 * older row, so every earlier variable keeps its value reference. */
#define SCTM_OBSTACLE(X, i, n, x0, y0) \
    X(obstacle_x_##n, "obstacle_x[" #n "]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, x0, -PPR_MAX_STATE, PPR_MAX_STATE, "m", set.obstacle_x[i], "X of obstacle centre " #n " (a point obstacle; unused by a polygon)") \
    X(obstacle_y_##n, "obstacle_y[" #n "]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, y0, -PPR_MAX_STATE, PPR_MAX_STATE, "m", set.obstacle_y[i], "Y of obstacle centre " #n " (a point obstacle; unused by a polygon)")

#define SCTM_OBSTACLE0(X, i, n) SCTM_OBSTACLE(X, i, n, 0.0, 0.0)

#define SCTM_OBSTACLE_SHAPE(X, i, n) \
    X(obstacle_kind_##n, "obstacle_kind[" #n "]", VT_INTEGER, CA_PARAMETER, VA_FIXED, IN_EXACT, 0, 0, 1, "", set.obstacle_kind[i], "Shape of obstacle " #n ": 0 = the point obstacle_x/obstacle_y (a disc's centre), 1 = the convex polygon of obstacle_count vertices from obstacle_first on") \
    X(obstacle_first_##n, "obstacle_first[" #n "]", VT_INTEGER, CA_PARAMETER, VA_FIXED, IN_EXACT, 1, 1, SCTM_MAX_VERTICES, "", set.obstacle_first[i], "First vertex (vertex_x/vertex_y index) of polygon obstacle " #n) \
    X(obstacle_count_##n, "obstacle_count[" #n "]", VT_INTEGER, CA_PARAMETER, VA_FIXED, IN_EXACT, 0, 0, SCTM_MAX_VERTICES, "", set.obstacle_count[i], "Number of vertices (at least 3, convex, in order) of polygon obstacle " #n)

#define SCTM_VERTEX(X, i, n) \
    X(vertex_x_##n, "vertex_x[" #n "]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "m", set.vertex_x[i], "X of polygon vertex " #n " (the pool the polygon obstacles take their vertices from)") \
    X(vertex_y_##n, "vertex_y[" #n "]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, "m", set.vertex_y[i], "Y of polygon vertex " #n)

#define SCTM_LINK(X, i, n, name, a, b, check) \
    X(ellipse_a_##n, "ellipse_a[" #n "]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, a, 0.0, PPR_MAX_LENGTH, "m", set.ellipse_a[i], "Inflated major semi-axis a of the " name " ellipse, eq. (28) plus the margin d") \
    X(ellipse_b_##n, "ellipse_b[" #n "]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, b, 0.0, PPR_MAX_LENGTH, "m", set.ellipse_b[i], "Inflated minor semi-axis b of the " name " ellipse, eq. (28) plus the margin d") \
    X(check_link_##n, "check_link[" #n "]", VT_BOOLEAN, CA_PARAMETER, VA_FIXED, IN_EXACT, check, NONE, NONE, "", set.check_link[i], "Whether the " name " ellipse is penalised, eq. (31)")

#define SCTM_SQ_ERR(X, i, n, what, u) \
    X(sq_err_sum_##n, "sq_err_sum[" #n "]", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, u, cost.sq_err[i], "Sum over the sample instants so far of the squared error of " what)

#define POLICY_INPUT(X, r, n, i, m, what, unit) \
    X(policy_centre_##n##_##m, "policy_centre[" #n "," #m "]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, -PPR_MAX_STATE, PPR_MAX_STATE, unit, policy.centre[r][i], "Centre of rule " #n "'s Gaussian on input " #m " (" what ")") \
    X(policy_width_##n##_##m, "policy_width[" #n "," #m "]", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 1.0, 0.0, PPR_MAX_STATE, unit, policy.width[r][i], "Width (> 0) of rule " #n "'s Gaussian on input " #m " (" what ")")

#define POLICY_RULE(X, r, n) \
    X(policy_law_##n, "policy_law[" #n "]", VT_INTEGER, CA_PARAMETER, VA_FIXED, IN_EXACT, 1, 1, SCTM_N_LAWS, "", policy.law[r], "The law rule " #n " proposes: 1, 2 or 3") \
    POLICY_INPUT(X, r, n, 0, 1, "e_x", "m") POLICY_INPUT(X, r, n, 1, 2, "e_y", "m") POLICY_INPUT(X, r, n, 2, 3, "e_theta", "rad") \
    POLICY_INPUT(X, r, n, 3, 4, "e_vx", "m/s") POLICY_INPUT(X, r, n, 4, 5, "e_vy", "m/s") POLICY_INPUT(X, r, n, 5, 6, "e_omega", "rad/s")

#define POLICY_USE(X, i, n, what) \
    X(policy_use_##n, "policy_use[" #n "]", VT_BOOLEAN, CA_PARAMETER, VA_FIXED, IN_EXACT, 1, NONE, NONE, "", policy.used[i], "Whether the policy's rules use input " #n ", the error " what)

#define POLICY_VARIABLES(X) \
    X(policy_rules, "policy_rules", VT_INTEGER, CA_PARAMETER, VA_FIXED, IN_EXACT, 0, 0, POLICY_MAX_RULES, "", policy.n_rules, "Rules of the switching policy in use (0: no policy, the controller input chooses the law); with rules, the policy chooses the law at every sample instant from the state's error") \
    X(policy_inference, "policy_inference", VT_INTEGER, CA_PARAMETER, VA_FIXED, IN_EXACT, 0, 0, 1, "", policy.inference, "A law's score: 0 = its rules' largest membership (winner takes all), 1 = their sum (weighted vote)") \
    X(policy_hysteresis, "policy_hysteresis", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, 0.0, PPR_MAX_COEFF, "1", policy.hysteresis, "The best law replaces the law in force only when its score is more than 1 + policy_hysteresis times that law's") \
    X(policy_dwell, "policy_dwell", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, 0.0, PPR_MAX_COEFF, "s", policy.dwell, "The policy keeps a law at least this long (and min_dwell, if longer)") \
    POLICY_USE(X, 0, 1, "x - x_d") POLICY_USE(X, 1, 2, "y - y_d") POLICY_USE(X, 2, 3, "theta - theta_d wrapped to [-pi, pi)") \
    POLICY_USE(X, 3, 4, "vx - vx_d") POLICY_USE(X, 4, 5, "vy - vy_d") POLICY_USE(X, 5, 6, "omega - omega_d") \
    POLICY_RULE(X, 0, 1) POLICY_RULE(X, 1, 2) POLICY_RULE(X, 2, 3) POLICY_RULE(X, 3, 4) POLICY_RULE(X, 4, 5) POLICY_RULE(X, 5, 6) \
    POLICY_RULE(X, 6, 7) POLICY_RULE(X, 7, 8) POLICY_RULE(X, 8, 9) POLICY_RULE(X, 9, 10) POLICY_RULE(X, 10, 11) POLICY_RULE(X, 11, 12) \
    X(active_law, "active_law", VT_INTEGER, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "", active_law, "The law in force at the end of the last step: the controller input's, or the policy's choice (0 before the first step)")

#define MODEL_VARIABLES(X) \
    PPR_ROBOT_VARIABLES(X, set.robot) \
    SCTM_LAW_VARIABLES(X) \
    X(energy_sums, "energy_sums", VT_BOOLEAN, CA_PARAMETER, VA_FIXED, IN_EXACT, 0, NONE, NONE, "", set.energy_sums, "Also sum, at the sample instants, the control effort, the mechanical energy and the time saturated (effort_sum, energy_sum, saturated_time; one more law evaluation a sample)") \
    X(det_guard, "det_guard", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, 0.0, NONE, "", set.det_guard, "Fragile-use guard: a sample counts in fragile_samples if the active law's |det(Mc)| fell below det_guard since the previous sample (0: off)") \
    X(swing_guard, "swing_guard", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, 0.0, NONE, "N", set.swing_guard, "Fragile-use guard: a sample counts in fragile_samples if a force of the active law swung over more than swing_guard since the previous sample, law switches aside (0: off)") \
    X(twin_eps, "twin_eps", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, 0.0, 1e-2, "", twin_eps, "Start offset of a twin state integrated beside the state under the same schedule, in signs (+ - + - + -) over x, y, theta, vx, vy, omega, with RK4 steps of twice step_size not cut at the sample instants (0: no twin)") \
    X(min_dwell, "min_dwell", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.0, 0.0, PPR_MAX_COEFF, "s", min_dwell, "Shortest time between two law switches, and from the start to the first (a hardware limit on chattering): fmi2DoStep refuses a step under a law that changed sooner (0: no limit)") \
    X(sample_period, "sample_period", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.01, 0.0, NONE, "s", sample_period, "Period of the sample instants k*T at which the cost sums are accumulated (0: none)") \
    X(n_obstacles, "n_obstacles", VT_INTEGER, CA_PARAMETER, VA_FIXED, IN_EXACT, 1, 0, SCTM_MAX_OBSTACLES, "", set.n_obstacles, "Number of obstacles used (obstacle_kind/obstacle_x/... [1..n_obstacles])") \
    SCTM_OBSTACLE(X, 0, 1, 0.25, 0.25) SCTM_OBSTACLE0(X, 1, 2) SCTM_OBSTACLE0(X, 2, 3) SCTM_OBSTACLE0(X, 3, 4) \
    SCTM_OBSTACLE0(X, 4, 5) SCTM_OBSTACLE0(X, 5, 6) SCTM_OBSTACLE0(X, 6, 7) SCTM_OBSTACLE0(X, 7, 8) \
    SCTM_LINK(X, 0, 1, "X carriage", 0.1707, 0.1354, 0) \
    SCTM_LINK(X, 1, 2, "Y carriage", 0.1707, 0.1707, 0) \
    SCTM_LINK(X, 2, 3, "arm", 0.34, 0.12, 1) \
    X(arm_length, "arm_length", VT_REAL, CA_PARAMETER, VA_FIXED, IN_EXACT, 0.4, 0.0, PPR_MAX_LENGTH, "m", set.arm_length, "Arm length; its ellipse is centred at the arm's midpoint") \
    X(controller, "controller", VT_INTEGER, CA_INPUT, VA_DISCRETE, IN_NONE, 1, 0, SCTM_N_LAWS, "", controller, "Active law: 1 = (x, y), 2 = (y, theta), 3 = (x, theta) controlled; 0 = actuators off") \
    PPR_STATE_OUTPUTS(X) \
    X(fx, "fx", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "N", F[0], "Force on the X carriage at the current state") \
    X(fy, "fy", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "N", F[1], "Force on the Y carriage at the current state") \
    X(saturated, "saturated", VT_BOOLEAN, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "", saturated, "A force was clipped to f_max during the last step") \
    X(near_singular, "near_singular", VT_BOOLEAN, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "", near_singular, "The active law was at its singularity (|det(Mc)| < det_min) during the last step") \
    X(det_Mc, "det_Mc", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "", det, "det(Mc) of the active law at the current state (0 for law 0)") \
    SCTM_SQ_ERR(X, 0, 1, "x", "m2") SCTM_SQ_ERR(X, 1, 2, "y", "m2") SCTM_SQ_ERR(X, 2, 3, "theta", "rad2") \
    SCTM_SQ_ERR(X, 3, 4, "vx", "m2/s2") SCTM_SQ_ERR(X, 4, 5, "vy", "m2/s2") SCTM_SQ_ERR(X, 5, 6, "omega", "rad2/s2") \
    X(penalty_sum, "penalty_sum", VT_REAL, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "1", cost.penalty, "Sum over the sample instants so far of P_Total(k), eq. (31)") \
    X(penalty_depth, "penalty_depth", VT_REAL, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "1", cost.depth, "Sum over the sample instants so far of how deep the obstacle centres inside the checked ellipses are: 1 - the normalised eq. (29) level, 0 on the ellipse and 1 at its centre (a graded P_Total)") \
    X(penalised_samples, "penalised_samples", VT_INTEGER, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "", cost.penalised_samples, "Number of sample instants so far with P_Total(k) > 0") \
    X(twin_deviation, "twin_deviation", VT_REAL, CA_OUTPUT, VA_CONTINUOUS, IN_CALCULATED, NONE, NONE, NONE, "", twin_deviation, "Max-norm distance of the twin state from the state (0 without a twin): the schedule's sensitivity to the step and to its start") \
    X(fragile_samples, "fragile_samples", VT_INTEGER, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "", cost.fragile_samples, "Number of sample instants so far that close an interval of fragile law use (det_guard, swing_guard)") \
    X(effort_sum, "effort_sum", VT_REAL, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "N2.s", cost.effort, "With energy_sums: the control effort so far, sum over the sample instants t_k of T (fx^2 + fy^2) at t_k (T = sample_period)") \
    X(energy_sum, "energy_sum", VT_REAL, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "J", cost.energy, "With energy_sums: the mechanical energy the actuators spent so far, sum over the sample instants of T (|fx vx| + |fy vy|)") \
    X(saturated_time, "saturated_time", VT_REAL, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "s", cost.saturated_time, "With energy_sums: the time so far, in sample periods, in which a force reached f_max (the clip, or the smooth limit's knee)") \
    X(switch_count, "switch_count", VT_INTEGER, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "", cost.switches, "Number of law changes so far between steps (chattering; the first law is not one)") \
    X(sample_count, "sample_count", VT_INTEGER, CA_OUTPUT, VA_DISCRETE, IN_CALCULATED, NONE, NONE, NONE, "", cost.samples, "Number of sample instants so far") \
    SCTM_OBSTACLE0(X, 8, 9) SCTM_OBSTACLE0(X, 9, 10) SCTM_OBSTACLE0(X, 10, 11) SCTM_OBSTACLE0(X, 11, 12) \
    SCTM_OBSTACLE0(X, 12, 13) SCTM_OBSTACLE0(X, 13, 14) SCTM_OBSTACLE0(X, 14, 15) SCTM_OBSTACLE0(X, 15, 16) \
    SCTM_OBSTACLE0(X, 16, 17) SCTM_OBSTACLE0(X, 17, 18) SCTM_OBSTACLE0(X, 18, 19) SCTM_OBSTACLE0(X, 19, 20) \
    SCTM_OBSTACLE0(X, 20, 21) SCTM_OBSTACLE0(X, 21, 22) SCTM_OBSTACLE0(X, 22, 23) SCTM_OBSTACLE0(X, 23, 24) \
    SCTM_OBSTACLE0(X, 24, 25) SCTM_OBSTACLE0(X, 25, 26) SCTM_OBSTACLE0(X, 26, 27) SCTM_OBSTACLE0(X, 27, 28) \
    SCTM_OBSTACLE0(X, 28, 29) SCTM_OBSTACLE0(X, 29, 30) SCTM_OBSTACLE0(X, 30, 31) SCTM_OBSTACLE0(X, 31, 32) \
    SCTM_OBSTACLE_SHAPE(X, 0, 1) SCTM_OBSTACLE_SHAPE(X, 1, 2) SCTM_OBSTACLE_SHAPE(X, 2, 3) SCTM_OBSTACLE_SHAPE(X, 3, 4) \
    SCTM_OBSTACLE_SHAPE(X, 4, 5) SCTM_OBSTACLE_SHAPE(X, 5, 6) SCTM_OBSTACLE_SHAPE(X, 6, 7) SCTM_OBSTACLE_SHAPE(X, 7, 8) \
    SCTM_OBSTACLE_SHAPE(X, 8, 9) SCTM_OBSTACLE_SHAPE(X, 9, 10) SCTM_OBSTACLE_SHAPE(X, 10, 11) SCTM_OBSTACLE_SHAPE(X, 11, 12) \
    SCTM_OBSTACLE_SHAPE(X, 12, 13) SCTM_OBSTACLE_SHAPE(X, 13, 14) SCTM_OBSTACLE_SHAPE(X, 14, 15) SCTM_OBSTACLE_SHAPE(X, 15, 16) \
    SCTM_OBSTACLE_SHAPE(X, 16, 17) SCTM_OBSTACLE_SHAPE(X, 17, 18) SCTM_OBSTACLE_SHAPE(X, 18, 19) SCTM_OBSTACLE_SHAPE(X, 19, 20) \
    SCTM_OBSTACLE_SHAPE(X, 20, 21) SCTM_OBSTACLE_SHAPE(X, 21, 22) SCTM_OBSTACLE_SHAPE(X, 22, 23) SCTM_OBSTACLE_SHAPE(X, 23, 24) \
    SCTM_OBSTACLE_SHAPE(X, 24, 25) SCTM_OBSTACLE_SHAPE(X, 25, 26) SCTM_OBSTACLE_SHAPE(X, 26, 27) SCTM_OBSTACLE_SHAPE(X, 27, 28) \
    SCTM_OBSTACLE_SHAPE(X, 28, 29) SCTM_OBSTACLE_SHAPE(X, 29, 30) SCTM_OBSTACLE_SHAPE(X, 30, 31) SCTM_OBSTACLE_SHAPE(X, 31, 32) \
    SCTM_VERTEX(X, 0, 1) SCTM_VERTEX(X, 1, 2) SCTM_VERTEX(X, 2, 3) SCTM_VERTEX(X, 3, 4) SCTM_VERTEX(X, 4, 5) SCTM_VERTEX(X, 5, 6) \
    SCTM_VERTEX(X, 6, 7) SCTM_VERTEX(X, 7, 8) SCTM_VERTEX(X, 8, 9) SCTM_VERTEX(X, 9, 10) SCTM_VERTEX(X, 10, 11) SCTM_VERTEX(X, 11, 12) \
    SCTM_VERTEX(X, 12, 13) SCTM_VERTEX(X, 13, 14) SCTM_VERTEX(X, 14, 15) SCTM_VERTEX(X, 15, 16) SCTM_VERTEX(X, 16, 17) SCTM_VERTEX(X, 17, 18) \
    SCTM_VERTEX(X, 18, 19) SCTM_VERTEX(X, 19, 20) SCTM_VERTEX(X, 20, 21) SCTM_VERTEX(X, 21, 22) SCTM_VERTEX(X, 22, 23) SCTM_VERTEX(X, 23, 24) \
    SCTM_VERTEX(X, 24, 25) SCTM_VERTEX(X, 25, 26) SCTM_VERTEX(X, 26, 27) SCTM_VERTEX(X, 27, 28) SCTM_VERTEX(X, 28, 29) SCTM_VERTEX(X, 29, 30) \
    SCTM_VERTEX(X, 30, 31) SCTM_VERTEX(X, 31, 32) SCTM_VERTEX(X, 32, 33) SCTM_VERTEX(X, 33, 34) SCTM_VERTEX(X, 34, 35) SCTM_VERTEX(X, 35, 36) \
    SCTM_VERTEX(X, 36, 37) SCTM_VERTEX(X, 37, 38) SCTM_VERTEX(X, 38, 39) SCTM_VERTEX(X, 39, 40) SCTM_VERTEX(X, 40, 41) SCTM_VERTEX(X, 41, 42) \
    SCTM_VERTEX(X, 42, 43) SCTM_VERTEX(X, 43, 44) SCTM_VERTEX(X, 44, 45) SCTM_VERTEX(X, 45, 46) SCTM_VERTEX(X, 46, 47) SCTM_VERTEX(X, 47, 48) \
    SCTM_VERTEX(X, 48, 49) SCTM_VERTEX(X, 49, 50) SCTM_VERTEX(X, 50, 51) SCTM_VERTEX(X, 51, 52) SCTM_VERTEX(X, 52, 53) SCTM_VERTEX(X, 53, 54) \
    SCTM_VERTEX(X, 54, 55) SCTM_VERTEX(X, 55, 56) SCTM_VERTEX(X, 56, 57) SCTM_VERTEX(X, 57, 58) SCTM_VERTEX(X, 58, 59) SCTM_VERTEX(X, 59, 60) \
    SCTM_VERTEX(X, 60, 61) SCTM_VERTEX(X, 61, 62) SCTM_VERTEX(X, 62, 63) SCTM_VERTEX(X, 63, 64) SCTM_VERTEX(X, 64, 65) SCTM_VERTEX(X, 65, 66) \
    SCTM_VERTEX(X, 66, 67) SCTM_VERTEX(X, 67, 68) SCTM_VERTEX(X, 68, 69) SCTM_VERTEX(X, 69, 70) SCTM_VERTEX(X, 70, 71) SCTM_VERTEX(X, 71, 72) \
    SCTM_VERTEX(X, 72, 73) SCTM_VERTEX(X, 73, 74) SCTM_VERTEX(X, 74, 75) SCTM_VERTEX(X, 75, 76) SCTM_VERTEX(X, 76, 77) SCTM_VERTEX(X, 77, 78) \
    SCTM_VERTEX(X, 78, 79) SCTM_VERTEX(X, 79, 80) SCTM_VERTEX(X, 80, 81) SCTM_VERTEX(X, 81, 82) SCTM_VERTEX(X, 82, 83) SCTM_VERTEX(X, 83, 84) \
    SCTM_VERTEX(X, 84, 85) SCTM_VERTEX(X, 85, 86) SCTM_VERTEX(X, 86, 87) SCTM_VERTEX(X, 87, 88) SCTM_VERTEX(X, 88, 89) SCTM_VERTEX(X, 89, 90) \
    SCTM_VERTEX(X, 90, 91) SCTM_VERTEX(X, 91, 92) SCTM_VERTEX(X, 92, 93) SCTM_VERTEX(X, 93, 94) SCTM_VERTEX(X, 94, 95) SCTM_VERTEX(X, 95, 96) \
    SCTM_VERTEX(X, 96, 97) SCTM_VERTEX(X, 97, 98) SCTM_VERTEX(X, 98, 99) SCTM_VERTEX(X, 99, 100) SCTM_VERTEX(X, 100, 101) SCTM_VERTEX(X, 101, 102) \
    SCTM_VERTEX(X, 102, 103) SCTM_VERTEX(X, 103, 104) SCTM_VERTEX(X, 104, 105) SCTM_VERTEX(X, 105, 106) SCTM_VERTEX(X, 106, 107) SCTM_VERTEX(X, 107, 108) \
    SCTM_VERTEX(X, 108, 109) SCTM_VERTEX(X, 109, 110) SCTM_VERTEX(X, 110, 111) SCTM_VERTEX(X, 111, 112) SCTM_VERTEX(X, 112, 113) SCTM_VERTEX(X, 113, 114) \
    SCTM_VERTEX(X, 114, 115) SCTM_VERTEX(X, 115, 116) SCTM_VERTEX(X, 116, 117) SCTM_VERTEX(X, 117, 118) SCTM_VERTEX(X, 118, 119) SCTM_VERTEX(X, 119, 120) \
    SCTM_VERTEX(X, 120, 121) SCTM_VERTEX(X, 121, 122) SCTM_VERTEX(X, 122, 123) SCTM_VERTEX(X, 123, 124) SCTM_VERTEX(X, 124, 125) SCTM_VERTEX(X, 125, 126) \
    SCTM_VERTEX(X, 126, 127) SCTM_VERTEX(X, 127, 128) \
    POLICY_VARIABLES(X)


/* <ModelStructure>: the (output, input) pairs in which setting the input changes the output at
 * once, without a step.  The forces and det(Mc) are the active law's at the current state; the
 * state, the flags of the last step and the running sums change only in steps. */
#define MODEL_DIRECT_DEPENDENCIES(D) D(fx, controller) D(fy, controller) D(det_Mc, controller)

#endif
