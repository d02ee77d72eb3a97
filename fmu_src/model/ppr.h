/* PPR planar manipulator: dynamics, partly stable computed-torque control,
 * and a fixed-step RK4 integrator.  Plain C99, free of FMI, so the same code
 * serves the FMUs and the native benchmark driver. */
#ifndef PPR_H
#define PPR_H

#include <stddef.h>

#define PPR_N 3          /* generalised coordinates q = (x, y, theta) */
#define PPR_NZ 6         /* state z = (q, q') */
#define PPR_M_U 2        /* actuated joints: the X and Y carriages */
#define PPR_LAWS 3       /* C(3, 2) partly stable controllers */
#define PSC_MAX_N 6      /* largest system the generic controller handles */

/* Table 1 of the paper. */
typedef struct {
    double m_x, m_y, m, l_g, I;
    double d_x, d_y, d_theta;
} PPRParams;

/* M(q) of eq. (9) and h(q, q') of eq. (10) at state z (one sin/cos pair);
 * returns det(M). */
double ppr_mass_and_bias(const PPRParams *p, const double z[PPR_NZ],
                         double M[PPR_N * PPR_N], double h[PPR_N]);

/* M^-1 of M(q) through the adjugate as in eq. (2), and h(q, q'), at state z. */
void ppr_inverse_and_bias(const PPRParams *p, const double z[PPR_NZ],
                          double Minv[PPR_N * PPR_N], double h[PPR_N]);

/* A partly stable controller: which m_u of the n coordinates it servoes.
 * The actuators sit on joints 0 .. m_u-1 (eq. 4-6). */
typedef struct {
    int n, m_u;
    int controlled[PSC_MAX_N];
} PSCLaw;

/* Result flags of one controller evaluation. */
typedef struct {
    double det;         /* det(Mc) of eq. (6) before any guard */
    int near_singular;  /* |det| < det_min: damped least squares was used */
    int saturated;      /* a force was clipped to +-f_max */
} PSCInfo;

/* Right-hand side z' = f(z) for the integrator. */
typedef void (*DerivFn)(void *ctx, const double z[PPR_NZ], double dz[PPR_NZ]);

/* Called when the integrator lands on a sample instant t0 + k * period. */
typedef void (*SampleFn)(void *ctx, long k, const double z[PPR_NZ]);

/* Sample grid for SampleFn: period <= 0 switches sampling off. */
typedef struct {
    double t0, period;
    long next;          /* index k of the next sample instant */
} Sampler;

/* Times closer than this are the same instant [s]. */
#define PPR_TIME_EPS 1e-9

/* Most internal steps (plus sample instants) one call may take. */
#define PPR_MAX_STEPS 1e7

/* Integrate z from *t to t_end with RK4 steps of at most h_max, cut so that
 * every sample instant and t_end are hit exactly.  Returns 0, or -1 when the
 * state became non-finite (then *t is the last good time and msg says why). */
int ppr_integrate(DerivFn f, void *ctx, double z[PPR_NZ], double *t, double t_end,
                  double h_max, Sampler *sampler, SampleFn on_sample,
                  char *msg, size_t msg_len);

#endif
