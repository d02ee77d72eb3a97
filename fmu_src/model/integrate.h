/* The fixed-step RK4 integrator of the PPR state z (PPR_NZ values): its
 * right-hand-side and sample callbacks, the sample grid, and rk4_integrate,
 * inline so that a caller with a known right-hand side gets it inlined.
 * Knows nothing of the controller. */
#ifndef INTEGRATE_H
#define INTEGRATE_H

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "ppr.h"

/* Right-hand side z' = f(z) for the integrator. */
typedef void (*DerivFn)(void *ctx, const double z[PPR_NZ], double dz[PPR_NZ]);

/* Called when the integrator lands on a sample instant t0 + k * period. */
typedef void (*SampleFn)(void *ctx, long k, const double z[PPR_NZ]);

/* Sample grid for SampleFn: period <= 0 switches sampling off. */
typedef struct {
    double t0, period;
    long next;          /* index k of the next sample instant */
} Sampler;

/* Times closer than this are the same instant [s] (also the FMI layer's
 * tolerance on the communication point). */
#define PPR_TIME_EPS 1e-9

/* Most internal steps (plus sample instants) one call may take. */
#define PPR_MAX_STEPS 1e7

static inline void rk4_step(DerivFn f, void *ctx, double z[PPR_NZ], double h) {
    double k1[PPR_NZ], k2[PPR_NZ], k3[PPR_NZ], k4[PPR_NZ], y[PPR_NZ];
    f(ctx, z, k1);
    for (int i = 0; i < PPR_NZ; i++) y[i] = z[i] + 0.5 * h * k1[i];
    f(ctx, y, k2);
    for (int i = 0; i < PPR_NZ; i++) y[i] = z[i] + 0.5 * h * k2[i];
    f(ctx, y, k3);
    for (int i = 0; i < PPR_NZ; i++) y[i] = z[i] + h * k3[i];
    f(ctx, y, k4);
    for (int i = 0; i < PPR_NZ; i++) z[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
}

static inline int all_finite(const double z[PPR_NZ]) {
    for (int i = 0; i < PPR_NZ; i++)
        if (!isfinite(z[i])) return 0;
    return 1;
}

/* Integrate z from *t to t_end with RK4 steps of at most h_max, cut so that
 * every sample instant and t_end are hit exactly (sampler and on_sample may
 * be NULL).  Returns 0, or -1 when the state became non-finite (then *t is
 * the last good time and msg says why) or the call would need more than
 * PPR_MAX_STEPS steps. */
static inline int rk4_integrate(DerivFn f, void *ctx, double z[PPR_NZ], double *t, double t_end,
                                double h_max, Sampler *sampler, SampleFn on_sample,
                                char *msg, size_t msg_len) {
    if (!(h_max > 0.0) || !isfinite(t_end)) {
        snprintf(msg, msg_len, "the integrator step %g must be > 0 and the end time %g finite", h_max, t_end);
        return -1;
    }
    const int sampling = sampler && sampler->period > 0.0;
    double now = *t;
    /* Bounded work: refuse a step that needs more than PPR_MAX_STEPS internal
     * steps or cannot advance the time at all, instead of hanging. */
    const double span = t_end - now;
    const double steps = span / h_max + (sampling ? span / sampler->period : 0.0);
    if (steps > PPR_MAX_STEPS || (span > PPR_TIME_EPS && now + h_max == now)) {
        snprintf(msg, msg_len, "the step from t = %.17g to %.17g needs about %.3g internal steps of at "
                 "most %g s (limit %g, and the step must advance the time): take shorter communication "
                 "steps", now, t_end, steps, h_max, (double)PPR_MAX_STEPS);
        return -1;
    }
    if (sampling) {
        /* After a state restore the next sample may lie in the past: skip to now. */
        const double k_now = ceil((now - sampler->t0 - PPR_TIME_EPS) / sampler->period);
        if (k_now > (double)sampler->next) sampler->next = (long)k_now;
        if (fabs(sampler->t0 + (double)sampler->next * sampler->period - now) <= PPR_TIME_EPS) {
            if (on_sample) on_sample(ctx, sampler->next, z);
            sampler->next++;
        }
    }
    while (t_end - now > PPR_TIME_EPS) {
        double stop = t_end;
        double t_sample = sampling ? sampler->t0 + (double)sampler->next * sampler->period : INFINITY;
        if (t_sample < stop) stop = t_sample;
        const double h = (stop - now < h_max) ? stop - now : h_max;
        double saved[PPR_NZ];
        memcpy(saved, z, sizeof saved);
        rk4_step(f, ctx, z, h);
        if (!all_finite(z)) {
            memcpy(z, saved, sizeof saved);
            snprintf(msg, msg_len,
                     "the state became non-finite in the RK4 step from t = %.17g to t = %.17g "
                     "(state before the step: x = %g, y = %g, theta = %g, vx = %g, vy = %g, omega = %g)",
                     now, now + h, z[0], z[1], z[2], z[3], z[4], z[5]);
            *t = now;
            return -1;
        }
        now = (fabs(stop - (now + h)) <= PPR_TIME_EPS) ? stop : now + h;
        if (sampling && fabs(now - t_sample) <= PPR_TIME_EPS) {
            now = t_sample;
            if (on_sample) on_sample(ctx, sampler->next, z);
            sampler->next++;
        }
    }
    *t = t_end;
    return 0;
}

#endif
