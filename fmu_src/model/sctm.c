/* Switched computed-torque task (see sctm.h).  No FMI in here. */
#include "sctm.h"
#include "psc.h"
#include "integrate.h"
#include "ppr_checks.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

const PSCLaw SCTM_LAWS[SCTM_N_LAWS] = {
    {PPR_N, PPR_M_U, {0, 1}},  /* law 1: x, y */
    {PPR_N, PPR_M_U, {1, 2}},  /* law 2: y, theta (singular where sin(theta) = 0) */
    {PPR_N, PPR_M_U, {0, 2}},  /* law 3: x, theta (singular where cos(theta) = 0) */
};

/* psc_control for one law with the eq. (7) servo toward the goal. */
PSC_INLINE void apply_law(const PSCLaw *law, SCTMContext *ctx, const double z[PPR_NZ],
                          double F[PPR_M_U], double qdd[PPR_N]) {
    const SCTMSettings *s = ctx->set;
    double M[PPR_N * PPR_N], h[PPR_N], sdd[PPR_M_U];
    const double det_m = ppr_mass_and_bias(&s->robot, z, M, h);
    for (int i = 0; i < PPR_M_U; i++) {
        const int j = law->controlled[i];
        /* eq. (7) with a set-point: s''_d = 0 */
        sdd[i] = s->Kv[j] * (s->goal[PPR_N + j] - z[PPR_N + j]) + s->Kp[j] * (s->goal[j] - z[j]);
    }
    psc_control(law->n, law->m_u, law->controlled, M, det_m, h, sdd, s->det_min, s->dls_lambda[law - SCTM_LAWS],
                s->dls_sigma, s->f_max, s->smooth_limit, F, qdd, &ctx->info);
    ctx->any_saturated |= ctx->info.saturated;
    ctx->any_near_singular |= ctx->info.near_singular;
}

/* Forces F of the active law at state z and the closed loop's q'' under
 * them (actuators off for law 0). */
static void closed_loop(SCTMContext *ctx, const double z[PPR_NZ], double F[PPR_M_U], double qdd[PPR_N]) {
    /* A call per law with its constant SCTM_LAWS entry, so that each is
     * specialised to its indices (measured: 1.2 times faster than one generic call). */
    switch (ctx->law) {
    case 1: apply_law(&SCTM_LAWS[0], ctx, z, F, qdd); return;
    case 2: apply_law(&SCTM_LAWS[1], ctx, z, F, qdd); return;
    case 3: apply_law(&SCTM_LAWS[2], ctx, z, F, qdd); return;
    default: {
        double dz[PPR_NZ];
        F[0] = F[1] = 0.0;
        ctx->info.det = 0.0; ctx->info.near_singular = 0; ctx->info.saturated = 0;
        ppr_plant_derivative(&ctx->set->robot, F, z, dz);
        memcpy(qdd, dz + PPR_N, sizeof(double) * PPR_N);
    }
    }
}

void sctm_forces(SCTMContext *ctx, const double z[PPR_NZ], double F[PPR_M_U]) {
    double qdd[PPR_N];
    closed_loop(ctx, z, F, qdd);
}

/* Starts watching a new interval of fragile use under `law`. */
static void watch_reset(SCTMCost *c, int law) {
    c->watch_law = law;
    c->det_low = INFINITY;
    for (int j = 0; j < PPR_M_U; j++) { c->f_low[j] = INFINITY; c->f_high[j] = -INFINITY; }
}

/* Whether the watched interval was fragile use of its law. */
static int watch_fragile(const SCTMSettings *s, const SCTMCost *c) {
    if (c->watch_law == 0) return 0;
    int fragile = s->det_guard > 0.0 && c->det_low < s->det_guard;
    for (int j = 0; j < PPR_M_U; j++)
        fragile |= s->swing_guard > 0.0 && c->f_high[j] - c->f_low[j] > s->swing_guard;
    return fragile;
}

void sctm_derivative(void *vctx, const double z[PPR_NZ], double dz[PPR_NZ]) {
    SCTMContext *ctx = (SCTMContext *)vctx;
    double F[PPR_M_U];
    closed_loop(ctx, z, F, dz + PPR_N);
    for (int i = 0; i < PPR_N; i++) dz[i] = z[PPR_N + i];
    SCTMCost *c = ctx->cost;
    const SCTMSettings *s = ctx->set;
    c->sat_pending |= ctx->info.saturated;
    if (ctx->law == 0 || !(s->det_guard > 0.0 || s->swing_guard > 0.0)) return;   /* nothing to watch */
    if (c->watch_law != ctx->law) {   /* a law switch closes the interval and starts a new one */
        c->fragile_pending |= watch_fragile(s, c);
        watch_reset(c, ctx->law);
    }
    const double d = fabs(ctx->info.det);
    if (!(d >= c->det_low)) c->det_low = d;
    for (int j = 0; j < PPR_M_U; j++) {
        if (F[j] < c->f_low[j]) c->f_low[j] = F[j];
        if (F[j] > c->f_high[j]) c->f_high[j] = F[j];
    }
}

/* Eq. (29) for an ellipse with centre (xc, yc), angle th (s = sin th,
 * c = cos th) and semi-axes a, b, evaluated at (x, y): negative inside.
 * It is the same quadratic as the paper's A x^2 + B x y + ... + F, written in
 * the ellipse's own frame: expanded, its terms grow with (|xc| / b)^2 and
 * cancel, so far from the origin a point's side came out of rounding. */
static double ellipse_value(double xc, double yc, double s, double c, double a, double b,
                            double x, double y) {
    const double dx = x - xc, dy = y - yc;
    const double u = (dx * c + dy * s) / a, v = (dy * c - dx * s) / b;
    return u * u + v * v - 1.0;
}

/* One ellipse-obstacle term of P_Total: 1 inside, with its depth -value added to *depth. */
static int inside(double value, double *depth) {
    if (!(value < 0.0)) return 0;
    *depth -= value;
    return 1;
}

/* (x, y) in the frame of the ellipse (xc, yc, angle with sine s, cosine c, semi-axes a, b) scaled
 * to its unit circle: eq. (29)'s normalised level there is u^2 + v^2 - 1 (ellipse_value). */
static void unit_frame(double xc, double yc, double s, double c, double a, double b, double x, double y,
                       double *u, double *v) {
    const double dx = x - xc, dy = y - yc;
    *u = (dx * c + dy * s) / a;
    *v = (dy * c - dx * s) / b;
}

/* Whether polygon obstacle o's vertex run has at least one vertex and lies in the pool: checked
 * at initialisation, and here again so that a restored FMU state (whose parameters need not have
 * been validated yet) never reads outside it. */
static int polygon_in_pool(const SCTMSettings *s, int o) {
    const int first = s->obstacle_first[o], n = s->obstacle_count[o];
    return n >= 1 && first >= 1 && first <= SCTM_MAX_VERTICES - n + 1;
}

/* The least eq. (29) level over polygon obstacle o for that ellipse.  The map to the unit-circle
 * frame is affine, so the mapped polygon is convex and the least level is the squared distance
 * from the origin (the ellipse's centre) to it, minus 1: -1 if it holds the origin, else the
 * nearest point of its edges.  For a single point this is ellipse_value. */
static double polygon_level(const SCTMSettings *s, int o, double xc, double yc, double sn, double cs,
                            double a, double b) {
    const int n = s->obstacle_count[o];
    if (!polygon_in_pool(s, o)) return 1.0;   /* never after initialisation (sctm_check_obstacles) */
    const double *vx = s->vertex_x + (s->obstacle_first[o] - 1), *vy = s->vertex_y + (s->obstacle_first[o] - 1);
    double pu, pv, best = INFINITY;
    int left = 0, right = 0;
    unit_frame(xc, yc, sn, cs, a, b, vx[n - 1], vy[n - 1], &pu, &pv);
    for (int k = 0; k < n; k++) {
        double qu, qv;
        unit_frame(xc, yc, sn, cs, a, b, vx[k], vy[k], &qu, &qv);
        const double eu = qu - pu, ev = qv - pv;
        const double side = pu * ev - pv * eu;   /* > 0: the origin is left of the edge p -> q */
        left |= side > 0.0;
        right |= side < 0.0;
        double t = -(pu * eu + pv * ev) / (eu * eu + ev * ev);   /* edges have length > 0 (checked) */
        t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
        const double du = pu + t * eu, dv = pv + t * ev;
        const double d2 = du * du + dv * dv;
        if (d2 < best) best = d2;
        pu = qu;
        pv = qv;
    }
    return (left && right) ? best - 1.0 : -1.0;   /* the origin on no edge's outer side: inside */
}

/* An axis-aligned box [x0, x1] x [y0, y1]. */
typedef struct { double x0, x1, y0, y1; } Box;

/* The bounding box of polygon obstacle o (empty, so apart from everything, if its vertex run is
 * outside the pool). */
static Box polygon_box(const SCTMSettings *s, int o) {
    Box box = {INFINITY, -INFINITY, INFINITY, -INFINITY};
    if (!polygon_in_pool(s, o)) return box;
    const int first = s->obstacle_first[o] - 1, n = s->obstacle_count[o];
    for (int k = first; k < first + n; k++) {   /* comparisons, not fmin/fmax: those are calls */
        const double x = s->vertex_x[k], y = s->vertex_y[k];
        if (x < box.x0) box.x0 = x;
        if (x > box.x1) box.x1 = x;
        if (y < box.y0) box.y0 = y;
        if (y > box.y1) box.y1 = y;
    }
    return box;
}

/* One link's ellipse at the current state: centre, angle (sine, cosine), semi-axes, and, with
 * polygons about, the half sides ex, ey of its bounding box (a little enlarged against rounding). */
typedef struct { double xc, yc, sn, cs, a, b, ex, ey; } LinkEllipse;

static LinkEllipse link_ellipse(double xc, double yc, double sn, double cs, double a, double b, int polygons) {
    LinkEllipse e = {xc, yc, sn, cs, a, b, 0.0, 0.0};
    if (polygons) {
        e.ex = hypot(a * cs, b * sn) * (1.0 + 1e-9);
        e.ey = hypot(a * sn, b * cs) * (1.0 + 1e-9);
    }
    return e;
}

/* Obstacle o's term of P_Total for ellipse e (its depth added to *depth); box: o's bounding box if
 * it is a polygon.  A polygon whose box is apart from the ellipse's is outside the ellipse. */
static int obstacle_term(const SCTMSettings *s, int o, const Box *box, const LinkEllipse *e, double *depth) {
    if (s->obstacle_kind[o] == SCTM_OBSTACLE_POLYGON) {
        if (box->x0 > e->xc + e->ex || box->x1 < e->xc - e->ex || box->y0 > e->yc + e->ey || box->y1 < e->yc - e->ey)
            return 0;
        return inside(polygon_level(s, o, e->xc, e->yc, e->sn, e->cs, e->a, e->b), depth);
    }
    return inside(ellipse_value(e->xc, e->yc, e->sn, e->cs, e->a, e->b, s->obstacle_x[o], s->obstacle_y[o]), depth);
}

int sctm_penalty(const SCTMSettings *s, const double z[PPR_NZ], double *depth) {
    /* Link poses: X carriage at (x, 0), Y carriage at (x, y), both at angle
     * 0; the arm's ellipse sits at the bar's midpoint, along theta. */
    const double half = 0.5 * s->arm_length;
    int p = 0;
    *depth = 0.0;
    Box box[SCTM_MAX_OBSTACLES];   /* set for the polygons only */
    int polygons = 0;
    for (int o = 0; o < s->n_obstacles; o++)
        if (s->obstacle_kind[o] == SCTM_OBSTACLE_POLYGON) {
            box[o] = polygon_box(s, o);
            polygons = 1;
        }
    for (int i = 0; i < SCTM_LINKS; i++) {
        if (!s->check_link[i]) continue;
        const double a = s->ellipse_a[i], b = s->ellipse_b[i];
        if (i < 2) {
            const LinkEllipse e = link_ellipse(z[0], (i == 0) ? 0.0 : z[1], 0.0, 1.0, a, b, polygons);
            for (int o = 0; o < s->n_obstacles; o++) p += obstacle_term(s, o, &box[o], &e, depth);
            continue;
        }
        /* The arm's ellipse lies within half + max(a, b) of the pivot: an obstacle
         * clearly farther away is outside it, without the trigonometry. */
        const double reach = (half + (a > b ? a : b)) * (1.0 + 1e-9);
        int near = 0;
        for (int o = 0; o < s->n_obstacles && !near; o++) {
            double dx, dy;
            if (s->obstacle_kind[o] == SCTM_OBSTACLE_POLYGON) {   /* from the pivot to the box */
                dx = box[o].x0 > z[0] ? box[o].x0 - z[0] : (z[0] > box[o].x1 ? z[0] - box[o].x1 : 0.0);
                dy = box[o].y0 > z[1] ? box[o].y0 - z[1] : (z[1] > box[o].y1 ? z[1] - box[o].y1 : 0.0);
            } else {
                dx = s->obstacle_x[o] - z[0];
                dy = s->obstacle_y[o] - z[1];
            }
            near |= dx * dx + dy * dy <= reach * reach;
        }
        if (!near) continue;
        const double sn = sin(z[2]), cs = cos(z[2]);
        const LinkEllipse e = link_ellipse(z[0] + half * cs, z[1] + half * sn, sn, cs, a, b, polygons);
        for (int o = 0; o < s->n_obstacles; o++) p += obstacle_term(s, o, &box[o], &e, depth);
    }
    return p;
}

/* The energy sums' terms at a sample instant: the active law's forces at z (evaluated aside, so
 * that the step's saturated and near_singular flags and det are what the steps made them). */
static void sample_energy(SCTMContext *ctx, SCTMCost *c, const double z[PPR_NZ]) {
    const PSCInfo info = ctx->info;
    const int saturated = ctx->any_saturated, near_singular = ctx->any_near_singular;
    double F[PPR_M_U], qdd[PPR_N];
    closed_loop(ctx, z, F, qdd);
    ctx->info = info;
    ctx->any_saturated = saturated;
    ctx->any_near_singular = near_singular;
    const double T = ctx->sample_period;
    c->effort += T * (F[0] * F[0] + F[1] * F[1]);
    c->energy += T * (fabs(F[0] * z[PPR_N]) + fabs(F[1] * z[PPR_N + 1]));
    c->saturated_time += T * c->sat_pending;
}

void sctm_sample(void *vctx, long k, const double z[PPR_NZ]) {
    SCTMContext *ctx = (SCTMContext *)vctx;
    SCTMCost *c = ctx->cost;
    (void)k;
    for (int i = 0; i < PPR_NZ; i++) {
        const double e = ctx->set->goal[i] - z[i];
        c->sq_err[i] += e * e;
    }
    double depth;
    const int p = sctm_penalty(ctx->set, z, &depth);
    c->penalty += p;
    c->depth += depth;
    c->penalised_samples += (p > 0);
    c->fragile_samples += c->fragile_pending || watch_fragile(ctx->set, c);
    c->fragile_pending = 0;
    if (c->watch_law != 0) watch_reset(c, c->watch_law);
    if (ctx->set->energy_sums) sample_energy(ctx, c, z);
    c->sat_pending = 0;
    c->samples++;
}

int sctm_integrate(SCTMContext *ctx, double z[PPR_NZ], double *t, double t_end, double h_max,
                   Sampler *sampler, char *msg, size_t msg_len) {
    return rk4_integrate(sctm_derivative, ctx, z, t, t_end, h_max, sampler, sctm_sample, msg, msg_len);
}

int sctm_integrate_policy(SCTMContext *ctx, const SCTMPolicy *p, double min_dwell, double z[PPR_NZ], double *t,
                          double t_end, double h_max, Sampler *sampler, char *msg, size_t msg_len) {
    SCTMCost *c = ctx->cost;
    const double T = sampler->period, t0 = sampler->t0;
    while (*t < t_end - PPR_TIME_EPS) {
        const double k = round((*t - t0) / T);
        if (fabs(t0 + k * T - *t) <= PPR_TIME_EPS || c->last_law < 1) {   /* a decision instant (or no law yet) */
            const int law = policy_choose(p, z, ctx->set->goal, c->last_law > 0 ? c->last_law : 0,
                                          *t - c->last_switch, min_dwell);
            if (law != c->last_law) {
                if (c->last_law >= 0) {
                    c->switches++;
                    c->last_switch = *t;
                }
                c->last_law = law;
            }
        }
        ctx->law = c->last_law;
        /* to the next sample instant after *t, or t_end */
        const double next = t0 + (floor((*t - t0) / T + PPR_TIME_EPS / T) + 1.0) * T;
        if (sctm_integrate(ctx, z, t, fmin(t_end, next), h_max, sampler, msg, msg_len)) return -1;
    }
    return 0;
}

int sctm_check_laws(const SCTMSettings *s, char *msg, size_t msg_len) {
    if (ppr_check_params(&s->robot, msg, msg_len)) return -1;
    for (int i = 0; i < PPR_N; i++) {
        if (!(s->Kp[i] > 0.0) || !(s->Kv[i] > 0.0)) {
            snprintf(msg, msg_len, "gains Kp[%d] = %g, Kv[%d] = %g are invalid: both must be > 0 "
                     "for the PD servo of eq. (7) to be stable", i + 1, s->Kp[i], i + 1, s->Kv[i]);
            return -1;
        }
    }
    if (!(s->f_max > 0.0)) {
        snprintf(msg, msg_len, "f_max = %g is invalid: the force limit must be > 0 N", s->f_max);
        return -1;
    }
    if (!(s->det_min > 0.0)) {
        snprintf(msg, msg_len, "det_min = %g is invalid: the singularity guard must be > 0 (e.g. 1e-9)",
                 s->det_min);
        return -1;
    }
    for (int k = 0; k < SCTM_N_LAWS; k++) {
        if (!(s->dls_lambda[k] >= 0.0 && s->dls_lambda[k] <= 10.0)) {
            snprintf(msg, msg_len, "dls_lambda[%d] = %g is invalid: use 0 (the exact law) or a damping in (0, 10]",
                     k + 1, s->dls_lambda[k]);
            return -1;
        }
    }
    if (!(s->dls_sigma >= 0.0 && s->dls_sigma <= 10.0)) {
        snprintf(msg, msg_len, "dls_sigma = %g is invalid: use 0 (no fading) or a singular value in (0, 10]",
                 s->dls_sigma);
        return -1;
    }
    return 0;
}

#define SCTM_TWO_PI 6.283185307179586

/* Why the n vertices (x, y) are not a strictly convex, simple polygon (the rule of
 * sctm_cosim/obstacles.py's convexity_problem), or NULL; *at gets the vertex (0-based). */
static const char *polygon_problem(const double *x, const double *y, int n, int *at) {
    int sign = 0;
    double total = 0.0;
    for (int k = 0; k < n; k++) {
        const int j = (k + n - 1) % n, l = (k + 1) % n;
        const double ex = x[k] - x[j], ey = y[k] - y[j], fx = x[l] - x[k], fy = y[l] - y[k];
        const double le = hypot(ex, ey), lf = hypot(fx, fy), cross = ex * fy - ey * fx;
        *at = k;
        if (le == 0.0 || lf == 0.0) return "repeats its neighbour (give each corner once)";
        if (!(fabs(cross) > SCTM_CONVEX_TOLERANCE * le * lf))
            return "lies on the straight line through its neighbours (leave it out, or move it off the line)";
        const int turn = cross > 0.0 ? 1 : -1;
        if (sign && turn != sign)
            return "turns the other way: the polygon is not convex (list the corners of a convex shape in order)";
        sign = turn;
        total += atan2(cross, ex * fx + ey * fy);
    }
    *at = 0;
    if (fabs(fabs(total) - SCTM_TWO_PI) > 1e-6) return "starts a polygon whose edges cross (list the corners in order)";
    return NULL;
}

int sctm_check_obstacles(const SCTMSettings *s, char *msg, size_t msg_len) {
    for (int o = 0; o < s->n_obstacles; o++) {
        const int kind = s->obstacle_kind[o], first = s->obstacle_first[o], n = s->obstacle_count[o];
        if (kind == SCTM_OBSTACLE_POINT) continue;
        if (kind != SCTM_OBSTACLE_POLYGON) {
            snprintf(msg, msg_len, "obstacle_kind[%d] = %d is invalid: use 0 (a point, a disc's centre) or 1 (a "
                     "convex polygon)", o + 1, kind);
            return -1;
        }
        if (n < 3 || first < 1 || first > SCTM_MAX_VERTICES - n + 1) {
            snprintf(msg, msg_len, "obstacle_count[%d] = %d, obstacle_first[%d] = %d are invalid: a polygon "
                     "(obstacle_kind[%d] = 1) needs at least 3 vertices, all in vertex_x/vertex_y[1..%d]",
                     o + 1, n, o + 1, first, o + 1, SCTM_MAX_VERTICES);
            return -1;
        }
        int at;
        const char *why = polygon_problem(s->vertex_x + first - 1, s->vertex_y + first - 1, n, &at);
        if (why) {
            snprintf(msg, msg_len, "obstacle_first[%d] = %d: the polygon of vertex_x/vertex_y[%d..%d] is invalid: "
                     "vertex %d %s", o + 1, first, first, first + n - 1, first + at, why);
            return -1;
        }
    }
    return 0;
}
