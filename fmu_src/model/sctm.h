/* The switched computed-torque task on the PPR robot: the three partly
 * stable controllers, the law switch, and the sampled cost of eq. (30)-(31)
 * accumulated as running sums.  Free of FMI (used by the PPRSCTM FMU and by
 * the native benchmark driver). */
#ifndef SCTM_H
#define SCTM_H

#include <stddef.h>

#include "integrate.h"
#include "policy.h"
#include "ppr.h"
#include "psc.h"

#define SCTM_N_LAWS 3    /* C(3, 2) partly stable controllers of the PPR robot */
#define SCTM_MAX_OBSTACLES 32
#define SCTM_MAX_VERTICES 128   /* the shared pool of polygon vertices (32 rectangles) */
#define SCTM_OBSTACLE_POINT 0   /* obstacle_kind: the centre point is tested (a disc) */
#define SCTM_OBSTACLE_POLYGON 1 /* obstacle_kind: the whole convex polygon is tested */
#define SCTM_CONVEX_TOLERANCE 1e-9   /* the least |sin| of a polygon's turn at a vertex */
#define SCTM_LINKS 3     /* X carriage, Y carriage, arm */

/* Controller and cost settings (all plain values, no pointers). */
typedef struct {
    PPRParams robot;
    double Kp[PPR_N], Kv[PPR_N];   /* PD servo of eq. (7), per coordinate */
    double goal[PPR_NZ];           /* x_d = (q_d, q'_d) */
    double f_max;                  /* actuator limit per carriage [N] */
    double det_min;                /* singularity guard on det(Mc) */
    /* Obstacle penalty (eq. 29, 31): the obstacles, the inflated ellipse semi-axes a, b of each
     * link, and which links are checked.  Obstacle o is a point (obstacle_x, obstacle_y), a
     * disc's centre, when obstacle_kind[o] = SCTM_OBSTACLE_POINT; with SCTM_OBSTACLE_POLYGON it
     * is the convex polygon of the obstacle_count[o] pool vertices vertex_x/vertex_y from the
     * 1-based obstacle_first[o] on, in order (either orientation; sctm_check_obstacles). */
    int n_obstacles;
    double obstacle_x[SCTM_MAX_OBSTACLES], obstacle_y[SCTM_MAX_OBSTACLES];
    int obstacle_kind[SCTM_MAX_OBSTACLES], obstacle_first[SCTM_MAX_OBSTACLES], obstacle_count[SCTM_MAX_OBSTACLES];
    double vertex_x[SCTM_MAX_VERTICES], vertex_y[SCTM_MAX_VERTICES];
    double ellipse_a[SCTM_LINKS], ellipse_b[SCTM_LINKS];
    int check_link[SCTM_LINKS];
    double arm_length;
    /* Fragile-use guards (0 = off): a sample counts in fragile_samples when, since the
     * previous sample and under one law, the active law's |det(Mc)| fell below det_guard
     * or one of its forces swung over more than swing_guard [N]. */
    double det_guard, swing_guard;
    /* > 0: law k + 1 is solved by damped least squares with lambda dls_lambda[k] (psc_control). */
    double dls_lambda[SCTM_N_LAWS];
    /* > 0: the damping fades away from the singularity, lambda exp(-sigma^2 / (2 dls_sigma^2))
     * with sigma Mc's smaller singular value (psc_control). */
    double dls_sigma;
    /* 1: each force is limited by F / sqrt(1 + (F / f_max)^2) instead of being clipped (psc_control). */
    int smooth_limit;
    /* 1: the sample instants also sum the control effort, the mechanical energy and the time
     * saturated (SCTMCost; one more law evaluation a sample, so off by default). */
    int energy_sums;
} SCTMSettings;

/* Running sums over the sample instants k = 1, 2, ... */
typedef struct {
    double sq_err[PPR_NZ];   /* sum_k (x_d,i - x_i(k))^2 */
    double penalty;          /* sum_k P_Total(k) */
    double depth;            /* sum_k of how deep the obstacle centres are in the ellipses (sctm_penalty) */
    int penalised_samples;   /* samples with P_Total(k) > 0 */
    int fragile_samples;     /* samples closing an interval of fragile law use (guards above) */
    int samples;
    /* The interval being watched for fragile use: its law (0 = none yet), the least |det(Mc)|
     * and each force's range over every right-hand-side evaluation in it. */
    int watch_law, fragile_pending;   /* pending: an interval a law switch closed was fragile */
    double det_low, f_low[PPR_M_U], f_high[PPR_M_U];
    /* With energy_sums, over the sample instants t_k with period T: effort = sum T (fx^2 + fy^2)
     * and energy = sum T (|fx vx| + |fy vy|) at t_k, saturated_time = sum T over the intervals
     * (t_k-1, t_k] in which a force hit the limit (sat_pending: it did since the last sample). */
    double effort, energy, saturated_time;
    int sat_pending;
    int switches, last_law;   /* law changes between steps (the first law is not one); the law stepped last (-1: none) */
    double last_switch;       /* when the law last changed (the start until the first switch) [s] */
} SCTMCost;

/* Everything one evaluation of the right-hand side needs. */
typedef struct {
    const SCTMSettings *set;
    int law;                 /* 0 = actuators off, 1..3 = control law */
    SCTMCost *cost;
    PSCInfo info;            /* of the last controller evaluation */
    int any_saturated, any_near_singular;  /* during the current step */
    double sample_period;    /* T of the energy sums */
} SCTMContext;

/* Controlled coordinates of law k (1-based as in the paper): 1 = (x, y),
 * 2 = (y, theta), 3 = (x, theta). */
extern const PSCLaw SCTM_LAWS[SCTM_N_LAWS];

/* Carriage forces of the active law at state z (zero for law 0). */
void sctm_forces(SCTMContext *ctx, const double z[PPR_NZ], double F[PPR_M_U]);

/* z' of the closed loop (a DerivFn). */
void sctm_derivative(void *ctx, const double z[PPR_NZ], double dz[PPR_NZ]);

/* Adds sample k to the running sums (a SampleFn). */
void sctm_sample(void *ctx, long k, const double z[PPR_NZ]);

/* P_Total at state z: the (checked link, obstacle) pairs whose obstacle reaches inside the link's
 * ellipse.  A point obstacle is tested as eq. (31) tests an obstacle centre; a polygon by its
 * point of least eq. (29) level (the polygon point nearest the origin once mapped into the
 * ellipse's unit-circle frame; docs/OBSTACLES.md).  *depth gets the sum, over those pairs, of
 * 1 - that normalised level (0 on the ellipse, 1 at its centre): a graded measure, so that a
 * search can tell a grazing pass from one through the middle. */
int sctm_penalty(const SCTMSettings *set, const double z[PPR_NZ], double *depth);

/* Checks the obstacles: each one's kind, and a polygon's vertex range in the pool, at least 3
 * vertices, strictly convex and simple; 0 if valid, else writes the reason to msg. */
int sctm_check_obstacles(const SCTMSettings *set, char *msg, size_t msg_len);

/* Checks the robot and the laws' settings (masses, gains, f_max, det_min, the damping); 0 if
 * valid, else writes the reason, naming the parameter and the fix, to msg. */
int sctm_check_laws(const SCTMSettings *set, char *msg, size_t msg_len);

/* rk4_integrate of the closed loop with the sampled cost (inlined RHS). */
int sctm_integrate(SCTMContext *ctx, double z[PPR_NZ], double *t, double t_end, double h_max,
                   Sampler *sampler, char *msg, size_t msg_len);

/* sctm_integrate with the law chosen by policy p at every sample instant of sampler (whose
 * period must be > 0) from the state, kept at least min_dwell s: the integration is cut at the
 * sample instants, and the law in force, its start and the switches are the cost's last_law,
 * last_switch and switches. */
int sctm_integrate_policy(SCTMContext *ctx, const SCTMPolicy *p, double min_dwell, double z[PPR_NZ], double *t,
                          double t_end, double h_max, Sampler *sampler, char *msg, size_t msg_len);

#endif
