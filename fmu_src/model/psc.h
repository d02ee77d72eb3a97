/* The generic partly stable computed-torque law of eq. (4)-(6) for any m_u
 * controlled coordinates out of n, with a dense solver.  Inline so that a
 * caller with constant n and m_u gets code specialised to its sizes. */
#ifndef PSC_H
#define PSC_H

#include <math.h>
#include <string.h>

#include "ppr.h"

/* Solve A x = b (A is n x n row-major, destroyed) by Gaussian elimination
 * with partial pivoting; returns the determinant of A (0 when singular, then
 * x is left untouched). */
static inline double dense_solve(int n, double *A, double *b, double *x) {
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

/* Eq. (6): F = Mc^-1 (s*'' + N h) with N = rows `controlled` of M^-1 and
 * Mc = the actuated columns (joints 0 .. mu-1) of N.  Minv is n x n,
 * sdd_star has mu entries.  Where |det(Mc)| < det_min the solve is replaced
 * by damped least squares (damping det_min^(1/mu)), so the force stays
 * finite; each force is then clipped to [-f_max, f_max]. */
static inline void psc_force(int n, int mu, const int *controlled, const double *Minv,
                             const double *h, const double *sdd_star, double det_min,
                             double f_max, double *F, PSCInfo *info) {
    double Mc[PSC_MAX_N * PSC_MAX_N], rhs[PSC_MAX_N];
    for (int i = 0; i < mu; i++) {
        const double *row = Minv + controlled[i] * n;
        double Nh = 0.0;
        for (int j = 0; j < n; j++) Nh += row[j] * h[j];
        rhs[i] = sdd_star[i] + Nh;
        for (int j = 0; j < mu; j++) Mc[i * mu + j] = row[j];
    }
    double A[PSC_MAX_N * PSC_MAX_N], b[PSC_MAX_N];
    memcpy(A, Mc, sizeof(double) * (size_t)(mu * mu));
    memcpy(b, rhs, sizeof(double) * (size_t)mu);
    for (int j = 0; j < mu; j++) F[j] = 0.0;
    const double det = dense_solve(mu, A, b, F);
    info->det = det;
    info->near_singular = !(fabs(det) >= det_min);
    if (info->near_singular) {
        /* Damped least squares: F = Mc^T (Mc Mc^T + lambda^2 I)^-1 rhs. */
        const double lambda = pow(det_min, 1.0 / mu);
        double y[PSC_MAX_N] = {0.0};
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

#endif
