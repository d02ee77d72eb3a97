/* The generic partly stable computed-torque law of eq. (4)-(6) for any m_u
 * controlled coordinates out of n, with dense solvers: its types (PSCLaw,
 * PSCInfo) and psc_control.  Inline so that a caller with constant n and m_u
 * gets code specialised to its sizes.  Knows nothing of the PPR robot. */
#ifndef PSC_H
#define PSC_H

#include <math.h>
#include <stddef.h>
#include <string.h>

#define PSC_MAX_N 6      /* largest system the generic controller handles */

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

/* psc_control is forced inline: a caller with a constant law (indices) then
 * gets it specialised, which the compiler does not do by itself for a body
 * this size. */
#if defined(__GNUC__)
#define PSC_INLINE static inline __attribute__((always_inline))
#else
#define PSC_INLINE static inline
#endif

/* Solve A x = b (A is n x n row-major, destroyed) by Gaussian elimination
 * with partial pivoting; returns the determinant of A (0 when singular, then
 * x is left untouched). */
static inline double dense_solve(int n, double *A, double *b, double *x) {
    if (n == 1) {
        if (A[0] == 0.0) return 0.0;
        x[0] = b[0] / A[0];
        return A[0];
    }
    if (n == 2) {   /* Cramer's rule: same result class, no pivoting branches */
        const double det2 = A[0] * A[3] - A[1] * A[2];
        if (det2 == 0.0) return 0.0;
        const double inv = 1.0 / det2;
        x[0] = (b[0] * A[3] - A[1] * b[1]) * inv;
        x[1] = (A[0] * b[1] - A[2] * b[0]) * inv;
        return det2;
    }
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

/* Damped least squares for eq. (6): F = Mc^T (Mc Mc^T + lambda^2 I)^-1 rhs
 * (Mc mu x mu, row-major), finite and continuous in Mc at every Mc, its
 * singularities included. */
static inline void psc_dls(int mu, const double *Mc, const double *rhs, double lambda, double *F) {
    double A[PSC_MAX_N * PSC_MAX_N], b[PSC_MAX_N], y[PSC_MAX_N] = {0.0};
    for (int i = 0; i < mu; i++) {
        for (int j = 0; j < mu; j++) {
            double s = (i == j) ? lambda * lambda : 0.0;
            for (int k = 0; k < mu; k++) s += Mc[i * mu + k] * Mc[j * mu + k];
            A[i * mu + j] = s;
        }
        b[i] = rhs[i];
    }
    dense_solve(mu, A, b, y);
    for (int j = 0; j < mu; j++) {
        double s = 0.0;
        for (int i = 0; i < mu; i++) s += Mc[i * mu + j] * y[i];
        F[j] = s;
    }
}

/* The square of the smaller singular value of Mc (mu x mu, row-major, mu <= 2),
 * without cancellation where det(Mc) is small. */
static inline double psc_sigma_min2(int mu, const double *Mc) {
    if (mu == 1) return Mc[0] * Mc[0];
    const double T = Mc[0] * Mc[0] + Mc[1] * Mc[1] + Mc[2] * Mc[2] + Mc[3] * Mc[3];
    const double D = Mc[0] * Mc[3] - Mc[1] * Mc[2];
    const double disc = T * T - 4.0 * D * D;
    const double den = T + sqrt(disc > 0.0 ? disc : 0.0);
    return den > 0.0 ? 2.0 * D * D / den : 0.0;
}

/* M^-1 of the n x n symmetric positive definite M (row-major) whose
 * determinant is det_m: the adjugate for n <= 3 (no pivoting branches, a few
 * dozen operations), column by column by dense_solve otherwise. */
static inline void psc_inverse(int n, const double *M, double det_m, double *Minv) {
    if (n == 3) {
        const double a = M[0], b = M[1], c = M[2], d = M[4], e = M[5], f = M[8];
        const double inv = 1.0 / det_m;
        Minv[0] = (d * f - e * e) * inv;
        Minv[1] = Minv[3] = (c * e - b * f) * inv;
        Minv[2] = Minv[6] = (b * e - c * d) * inv;
        Minv[4] = (a * f - c * c) * inv;
        Minv[5] = Minv[7] = (b * c - a * e) * inv;
        Minv[8] = (a * d - b * b) * inv;
        return;
    }
    for (int c = 0; c < n; c++) {
        double A[PSC_MAX_N * PSC_MAX_N], e[PSC_MAX_N] = {0.0}, col[PSC_MAX_N] = {0.0};
        memcpy(A, M, sizeof(double) * (size_t)(n * n));
        e[c] = 1.0;
        dense_solve(n, A, e, col);
        for (int i = 0; i < n; i++) Minv[i * n + c] = col[i];
    }
}

/* The partly stable computed-torque law, eq. (4)-(6), for any m_u = mu
 * controlled coordinates out of n, with the actuators on joints 0 .. mu-1.
 * M (n x n, row-major, symmetric positive definite, determinant det_m) and
 * h are those of M q'' + h = [F; 0]; sdd_star holds s*'' of the controlled
 * coordinates.  Writes the forces to F and the closed loop's q'' to qdd.
 *
 * Eq. (6), F = Mc^-1 (s*'' + N h) with N = rows `controlled` of M^-1 and Mc
 * its actuated columns, is solved in its equivalent inverse-dynamics form,
 * without M^-1: with q''_c = s*'' prescribed, the n - mu unactuated rows give
 * the free accelerations (K q''_free = -h_u - M[u, c] s*'', K = M[unactuated,
 * free]) and the actuated rows then give F = M[a, :] q'' + h_a.  Jacobi's
 * complementary-minor identity gives det(Mc) = (-1)^(sum c + sum a) det(K) /
 * det(M) for ascending c (times the sign of c's order otherwise), so the
 * singularity test and info->det are those of eq. (6).
 * Where |det(Mc)| < det_min, eq. (6) is solved by damped least squares
 * (psc_dls, lambda = det_min^(1/mu)) instead.  With dls_lambda > 0 it is solved
 * by damped least squares at every state, with lambda = dls_lambda, or with
 * dls_sigma > 0 (and mu <= 2) lambda = dls_lambda exp(-s^2 / (2 dls_sigma^2)),
 * s Mc's smaller singular value: the force is then a continuous function of the
 * state through the singularity (the exact law's changes sign through infinity
 * there), and det_min only sets the near_singular flag.  Each force is then
 * clipped to [-f_max, f_max], or with smooth_limit limited to
 * F / sqrt(1 + (F / f_max)^2); after a clip, the limit or damped least squares
 * q'' is solved from M q'' = [F; 0] - h.
 * `controlled`: mu distinct indices below n <= PSC_MAX_N, in any order (the
 * order of Mc's rows, which sets the sign of det). */
PSC_INLINE void psc_control(int n, int mu, const int *controlled, const double *M, double det_m,
                            const double *h, const double *sdd_star, double det_min, double dls_lambda,
                            double dls_sigma, double f_max, int smooth_limit, double *F, double *qdd,
                            PSCInfo *info) {
    int is_controlled[PSC_MAX_N] = {0}, free_idx[PSC_MAX_N];
    int parity = 0, nf = 0;
    for (int i = 0; i < mu; i++) {
        is_controlled[controlled[i]] = 1;
        qdd[controlled[i]] = sdd_star[i];
        parity += controlled[i] + i;
        for (int j = i + 1; j < mu; j++) parity += controlled[j] < controlled[i];   /* Mc's row order */
    }
    for (int j = 0; j < n; j++)
        if (!is_controlled[j]) free_idx[nf++] = j;
    double K[PSC_MAX_N * PSC_MAX_N], b[PSC_MAX_N], x[PSC_MAX_N] = {0.0};
    for (int r = 0; r < nf; r++) {
        const double *row = M + (mu + r) * n;
        double s = -h[mu + r];
        for (int i = 0; i < mu; i++) s -= row[controlled[i]] * sdd_star[i];
        b[r] = s;
        for (int c = 0; c < nf; c++) K[r * nf + c] = row[free_idx[c]];
    }
    const double det_k = dense_solve(nf, K, b, x);
    const double det = ((parity & 1) ? -det_k : det_k) / det_m;
    /* det_k = 0: K is exactly singular (x untouched), whatever det_min is */
    const int near_singular = det_k == 0.0 || !(fabs(det) >= det_min);
    const int damped = near_singular || dls_lambda > 0.0;
    double Minv[PSC_MAX_N * PSC_MAX_N];
    if (damped) {
        /* eq. (6) by DLS: N = rows `controlled` of M^-1, Mc its actuated columns. */
        double Mc[PSC_MAX_N * PSC_MAX_N], rhs[PSC_MAX_N];
        psc_inverse(n, M, det_m, Minv);
        for (int i = 0; i < mu; i++) {
            const double *N = Minv + controlled[i] * n;   /* M^-1 is symmetric: row = column */
            double Nh = 0.0;
            for (int j = 0; j < n; j++) Nh += N[j] * h[j];
            rhs[i] = sdd_star[i] + Nh;
            for (int j = 0; j < mu; j++) Mc[i * mu + j] = N[j];
        }
        double lambda = dls_lambda > 0.0 ? dls_lambda : pow(det_min, 1.0 / mu);
        if (dls_lambda > 0.0 && dls_sigma > 0.0 && mu <= 2)
            lambda *= exp(-0.5 * psc_sigma_min2(mu, Mc) / (dls_sigma * dls_sigma));
        psc_dls(mu, Mc, rhs, lambda, F);
    } else {
        for (int c = 0; c < nf; c++) qdd[free_idx[c]] = x[c];
        for (int j = 0; j < mu; j++) {
            double s = h[j];
            for (int k = 0; k < n; k++) s += M[j * n + k] * qdd[k];
            F[j] = s;
        }
    }
    int saturated = 0;
    const double inv_f_max = smooth_limit ? 1.0 / f_max : 0.0;
    for (int j = 0; j < mu; j++) {
        saturated |= F[j] > f_max || F[j] < -f_max;
        if (smooth_limit) { const double u = F[j] * inv_f_max; F[j] = F[j] / sqrt(1.0 + u * u); }
        else if (F[j] > f_max) F[j] = f_max;
        else if (F[j] < -f_max) F[j] = -f_max;
    }
    if (damped || smooth_limit) {
        if (!damped) psc_inverse(n, M, det_m, Minv);   /* q'' = M^-1 ([F; 0] - h) with the inverse at hand */
        for (int i = 0; i < n; i++) {
            double a = 0.0;
            for (int j = 0; j < n; j++) a += Minv[i * n + j] * ((j < mu ? F[j] : 0.0) - h[j]);
            qdd[i] = a;
        }
    } else if (saturated) {
        double A[PSC_MAX_N * PSC_MAX_N], r[PSC_MAX_N];
        memcpy(A, M, sizeof(double) * (size_t)(n * n));
        for (int j = 0; j < n; j++) r[j] = (j < mu ? F[j] : 0.0) - h[j];
        dense_solve(n, A, r, qdd);
    }
    info->det = det;
    info->near_singular = near_singular;
    info->saturated = saturated;
}

#endif
