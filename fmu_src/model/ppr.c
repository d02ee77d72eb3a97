/* PPR manipulator equations (see ppr.h).  No FMI in here. */
#include "ppr.h"
#include "ppr_checks.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

void ppr_inverse_and_bias(const PPRParams *p, const double z[PPR_NZ],
                          double Minv[PPR_N * PPR_N], double h[PPR_N]) {
    const double s = sin(z[2]), c = cos(z[2]);
    const double mlg = p->m * p->l_g;
    const double a = p->m_x + p->m_y + p->m, b = p->m_y + p->m, e = p->m * p->l_g * p->l_g + p->I;
    const double m13 = -mlg * s, m23 = mlg * c;   /* M12 = 0 */
    /* Cofactors of the symmetric M (eq. 12) and D = det(M). */
    const double c11 = b * e - m23 * m23, c12 = m23 * m13, c13 = -m13 * b;
    const double c22 = a * e - m13 * m13, c23 = -a * m23, c33 = a * b;
    const double inv_d = 1.0 / (a * c11 + m13 * c13);
    Minv[0] = c11 * inv_d; Minv[1] = c12 * inv_d; Minv[2] = c13 * inv_d;
    Minv[3] = Minv[1];     Minv[4] = c22 * inv_d; Minv[5] = c23 * inv_d;
    Minv[6] = Minv[2];     Minv[7] = Minv[5];     Minv[8] = c33 * inv_d;
    const double w2 = z[5] * z[5];
    h[0] = -mlg * c * w2 + p->d_x * z[3];
    h[1] = -mlg * s * w2 + p->d_y * z[4];
    h[2] = p->d_theta * z[5];
}

double dense_solve(int n, double *A, double *b, double *x) {
    double det = 1.0;
    for (int k = 0; k < n; k++) {
        int piv = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(A[i * n + k]) > fabs(A[piv * n + k])) piv = i;
        if (A[piv * n + k] == 0.0) return 0.0;
        if (piv != k) {
            for (int j = 0; j < n; j++) {
                double t = A[k * n + j]; A[k * n + j] = A[piv * n + j]; A[piv * n + j] = t;
            }
            double t = b[k]; b[k] = b[piv]; b[piv] = t;
            det = -det;
        }
        det *= A[k * n + k];
        for (int i = k + 1; i < n; i++) {
            const double f = A[i * n + k] / A[k * n + k];
            for (int j = k; j < n; j++) A[i * n + j] -= f * A[k * n + j];
            b[i] -= f * b[k];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (int j = i + 1; j < n; j++) s -= A[i * n + j] * x[j];
        x[i] = s / A[i * n + i];
    }
    return det;
}

void psc_force(const PSCLaw *law, const double *Minv, const double *h,
               const double *sdd_star, double det_min, double f_max,
               double *F, PSCInfo *info) {
    const int n = law->n, mu = law->m_u;
    double Mc[PSC_MAX_N * PSC_MAX_N], rhs[PSC_MAX_N];
    for (int i = 0; i < mu; i++) {
        const double *row = Minv + law->controlled[i] * n;
        double Nh = 0.0;
        for (int j = 0; j < n; j++) Nh += row[j] * h[j];
        rhs[i] = sdd_star[i] + Nh;
        for (int j = 0; j < mu; j++) Mc[i * mu + j] = row[j];
    }
    double A[PSC_MAX_N * PSC_MAX_N], b[PSC_MAX_N];
    memcpy(A, Mc, sizeof(double) * (size_t)(mu * mu));
    memcpy(b, rhs, sizeof(double) * (size_t)mu);
    const double det = dense_solve(mu, A, b, F);
    info->det = det;
    info->near_singular = !(fabs(det) >= det_min);
    if (info->near_singular) {
        /* Damped least squares: F = Mc^T (Mc Mc^T + lambda^2 I)^-1 rhs. */
        const double lambda = pow(det_min, 1.0 / mu);
        double y[PSC_MAX_N];
        for (int i = 0; i < mu; i++)
            for (int j = 0; j < mu; j++) {
                double s = (i == j) ? lambda * lambda : 0.0;
                for (int k = 0; k < mu; k++) s += Mc[i * mu + k] * Mc[j * mu + k];
                A[i * mu + j] = s;
            }
        memcpy(b, rhs, sizeof(double) * (size_t)mu);
        dense_solve(mu, A, b, y);
        for (int j = 0; j < mu; j++) {
            double s = 0.0;
            for (int i = 0; i < mu; i++) s += Mc[i * mu + j] * y[i];
            F[j] = s;
        }
    }
    info->saturated = 0;
    for (int j = 0; j < mu; j++) {
        if (F[j] > f_max) { F[j] = f_max; info->saturated = 1; }
        else if (F[j] < -f_max) { F[j] = -f_max; info->saturated = 1; }
    }
}

static void rk4_step(DerivFn f, void *ctx, double z[PPR_NZ], double h) {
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

static int all_finite(const double z[PPR_NZ]) {
    for (int i = 0; i < PPR_NZ; i++)
        if (!isfinite(z[i])) return 0;
    return 1;
}

int ppr_integrate(DerivFn f, void *ctx, double z[PPR_NZ], double *t, double t_end,
                  double h_max, Sampler *sampler, SampleFn on_sample,
                  char *msg, size_t msg_len) {
    const int sampling = sampler && sampler->period > 0.0;
    double now = *t;
    /* A sample instant at (or, after a state restore, before) the start. */
    while (sampling && sampler->t0 + (double)sampler->next * sampler->period <= now + PPR_TIME_EPS) {
        if (fabs(sampler->t0 + (double)sampler->next * sampler->period - now) <= PPR_TIME_EPS && on_sample)
            on_sample(ctx, sampler->next, z);
        sampler->next++;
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

int ppr_check_params(const PPRParams *p, char *msg, size_t msg_len) {
    const struct { const char *name; double v; int strict; } checks[] = {
        {"m_x", p->m_x, 1}, {"m_y", p->m_y, 1}, {"m", p->m, 1}, {"l_g", p->l_g, 1}, {"I", p->I, 1},
        {"d_x", p->d_x, 0}, {"d_y", p->d_y, 0}, {"d_theta", p->d_theta, 0},
    };
    for (size_t i = 0; i < sizeof checks / sizeof checks[0]; i++) {
        const double v = checks[i].v;
        if (!isfinite(v) || (checks[i].strict ? !(v > 0.0) : !(v >= 0.0))) {
            snprintf(msg, msg_len, "parameter %s = %g is invalid: it must be %s (masses, l_g and I "
                     "make M(q) positive definite; damping cannot add energy)",
                     checks[i].name, v, checks[i].strict ? "> 0" : ">= 0");
            return -1;
        }
    }
    return 0;
}
