/* PPRSCTM equations: the manipulator closed by the active partly stable
 * law, with the sampled cost sums. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model_hooks.h"
#include "sctm.h"

int model_validate(const ModelData *d, char *msg, size_t msg_len) {
    if (sctm_check_laws(&d->set, msg, msg_len)) return -1;
    if (!(d->set.det_guard >= 0.0) || !(d->set.swing_guard >= 0.0) || !isfinite(d->set.det_guard) ||
        !isfinite(d->set.swing_guard)) {
        snprintf(msg, msg_len, "det_guard = %g, swing_guard = %g are invalid: each must be 0 (off) or a "
                 "finite threshold > 0", d->set.det_guard, d->set.swing_guard);
        return -1;
    }
    if (!(d->twin_eps >= 0.0 && d->twin_eps <= 1e-2)) {
        snprintf(msg, msg_len, "twin_eps = %g is invalid: use 0 (no twin) or a start offset in (0, 0.01]",
                 d->twin_eps);
        return -1;
    }
    if (d->sample_period != 0.0 && !(d->sample_period >= 1e-6)) {
        snprintf(msg, msg_len, "sample_period = %g is invalid: use 0 (no cost sums) or at least 1e-6 s",
                 d->sample_period);
        return -1;
    }
    if (sctm_check_obstacles(&d->set, msg, msg_len)) return -1;
    if (policy_check(&d->policy, msg, msg_len)) return -1;
    if (d->policy.n_rules > 0 && !(d->sample_period > 0.0)) {
        snprintf(msg, msg_len, "policy_rules = %d needs sample_period > 0: the policy chooses the law at the "
                 "sample instants", d->policy.n_rules);
        return -1;
    }
    if (d->policy.n_rules > 0 && d->twin_eps > 0.0) {
        snprintf(msg, msg_len, "twin_eps = %g with a policy (policy_rules = %d) is not supported: the twin "
                 "follows the controller input; set twin_eps = 0", d->twin_eps, d->policy.n_rules);
        return -1;
    }
    for (int i = 0; i < SCTM_LINKS; i++) {
        if (d->set.check_link[i] && !(d->set.ellipse_a[i] > 0.0 && d->set.ellipse_b[i] > 0.0)) {
            snprintf(msg, msg_len, "ellipse_a[%d] = %g, ellipse_b[%d] = %g: a checked link needs both "
                     "semi-axes > 0", i + 1, d->set.ellipse_a[i], i + 1, d->set.ellipse_b[i]);
            return -1;
        }
    }
    return 0;
}

int model_check_state(const ModelData *d, char *msg, size_t msg_len) {
    const Sampler *s = &d->sampler;
    const SCTMCost *c = &d->cost;
    int ok = isfinite(s->t0) && isfinite(s->period) && s->period >= 0.0 && s->next >= 0 &&
             c->samples >= 0 && c->penalised_samples >= 0 && c->penalised_samples <= c->samples &&
             c->fragile_samples >= 0 && c->fragile_samples <= c->samples &&
             c->watch_law >= 0 && c->watch_law <= SCTM_N_LAWS && (c->fragile_pending & ~1) == 0 &&
             !isnan(c->det_low) && c->det_low >= 0.0 &&
             isfinite(c->penalty) && c->penalty >= 0.0 && isfinite(c->depth) && c->depth >= 0.0 && isfinite(d->det) &&
             isfinite(c->effort) && c->effort >= 0.0 && isfinite(c->energy) && c->energy >= 0.0 &&
             isfinite(c->saturated_time) && c->saturated_time >= 0.0 && (c->sat_pending & ~1) == 0 &&
             c->switches >= 0 && c->last_law >= -1 && c->last_law <= SCTM_N_LAWS && isfinite(c->last_switch) &&
             !(d->twin_eps < 0.0);
    for (int j = 0; j < PPR_M_U; j++) ok = ok && !isnan(c->f_low[j]) && !isnan(c->f_high[j]);
    for (int i = 0; i < PPR_NZ; i++) ok = ok && isfinite(c->sq_err[i]) && c->sq_err[i] >= 0.0;
    if (!ok) {
        snprintf(msg, msg_len, "the sample clock or the cost sums are inconsistent");
        return -1;
    }
    return 0;
}

static SCTMContext context(ModelData *d) {
    SCTMContext ctx = {&d->set, d->controller, &d->cost, {0.0, 0, 0}, 0, 0, d->sample_period};
    return ctx;
}

void model_update_outputs(ModelData *d) {
    SCTMContext ctx = context(d);
    if (d->policy.n_rules > 0) ctx.law = d->active_law;   /* the policy's law, not the input's */
    sctm_forces(&ctx, d->z, d->F);
    d->det = ctx.info.det;
    double dev = 0.0;
    if (d->twin_eps > 0.0)
        for (int i = 0; i < PPR_NZ; i++) {
            const double e = fabs(d->twin[i] - d->z[i]);
            dev = (e <= dev) ? dev : (isfinite(e) ? e : DBL_MAX);   /* a failed twin: DBL_MAX, never NaN */
        }
    d->twin_deviation = dev;
}

void model_initialize(ModelData *d) {
    memcpy(d->z, d->z0, sizeof d->z);
    memset(&d->cost, 0, sizeof d->cost);
    d->sampler.t0 = d->time;
    d->sampler.period = d->sample_period;
    d->sampler.next = 1;
    for (int i = 0; i < PPR_NZ; i++) d->twin[i] = d->z0[i] + ((i & 1) ? -d->twin_eps : d->twin_eps);
    memset(&d->twin_cost, 0, sizeof d->twin_cost);
    d->saturated = d->near_singular = 0;
    d->cost.last_law = -1;   /* no step yet: the first law stepped is not a switch */
    d->cost.last_switch = d->time;
    d->active_law = 0;
    model_update_outputs(d);
}

/* A step under the policy: it chooses the law at every sample instant (the controller input is
 * not read). */
static int policy_step(ModelData *d, double t_end, char *msg, size_t msg_len) {
    SCTMContext ctx = context(d);
    const int rc = sctm_integrate_policy(&ctx, &d->policy, d->min_dwell, d->z, &d->time, t_end, d->step_size,
                                         &d->sampler, msg, msg_len);
    d->saturated = ctx.any_saturated;
    d->near_singular = ctx.any_near_singular;
    d->active_law = d->cost.last_law > 0 ? d->cost.last_law : 0;
    return rc;
}

int model_do_step(ModelData *d, double t_end, char *msg, size_t msg_len) {
    if (d->policy.n_rules > 0) return policy_step(d, t_end, msg, msg_len);
    if (d->controller != d->cost.last_law) {   /* the law changed since the last step: a switch */
        if (d->cost.last_law >= 0) {
            const double held = d->time - d->cost.last_switch;
            if (d->min_dwell > 0.0 && held < d->min_dwell - PPR_TIME_EPS) {
                snprintf(msg, msg_len, "law %d follows law %d at t = %.17g, %g s after the previous switch: "
                         "less than min_dwell = %g s (hold each law longer, or lower min_dwell)",
                         d->controller, d->cost.last_law, d->time, held, d->min_dwell);
                return -1;
            }
            d->cost.switches++;
            d->cost.last_switch = d->time;
        }
        d->cost.last_law = d->controller;
    }
    SCTMContext ctx = context(d);
    const double t_start = d->time;
    const int rc = sctm_integrate(&ctx, d->z, &d->time, t_end, d->step_size,
                                 &d->sampler, msg, msg_len);
    d->saturated = ctx.any_saturated;
    d->near_singular = ctx.any_near_singular;
    d->active_law = d->controller;
    if (rc == 0 && d->twin_eps > 0.0) {
        /* The twin takes RK4 steps of twice step_size, not cut at the sample instants: its
         * deviation measures the step's error (about 15 times the state's own where the
         * trajectory is smooth, more where it is not) as well as the start offset's effect.
         * A failing twin is not the state's failure: it is left non-finite and shows in
         * twin_deviation. */
        SCTMContext tctx = {&d->set, d->controller, &d->twin_cost, {0.0, 0, 0}, 0, 0, d->sample_period};
        double t = t_start;
        char tmsg[16];
        if (all_finite(d->twin) && sctm_integrate(&tctx, d->twin, &t, t_end, 2.0 * d->step_size, NULL,
                                                  tmsg, sizeof tmsg))
            for (int i = 0; i < PPR_NZ; i++) d->twin[i] = NAN;
    }
    return rc;   /* fx, fy, det_Mc: model_update_outputs, when the layer reads them */
}
