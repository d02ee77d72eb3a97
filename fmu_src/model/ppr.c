/* PPR manipulator equations (see ppr.h).  No FMI and no controller in here. */
#include "ppr.h"
#include "ppr_checks.h"

#include <math.h>
#include <stdio.h>

double ppr_mass_and_bias(const PPRParams *p, const double z[PPR_NZ],
                         double M[PPR_N * PPR_N], double h[PPR_N]) {
    const double s = sin(z[2]), c = cos(z[2]);
    const double mlg = p->m * p->l_g;
    const double a = p->m_x + p->m_y + p->m, b = p->m_y + p->m, e = p->m * p->l_g * p->l_g + p->I;
    const double m13 = -mlg * s, m23 = mlg * c;
    M[0] = a;   M[1] = 0.0; M[2] = m13;
    M[3] = 0.0; M[4] = b;   M[5] = m23;
    M[6] = m13; M[7] = m23; M[8] = e;
    const double w2 = z[5] * z[5];
    h[0] = -mlg * c * w2 + p->d_x * z[3];
    h[1] = -mlg * s * w2 + p->d_y * z[4];
    h[2] = p->d_theta * z[5];
    return a * (b * e - m23 * m23) - m13 * m13 * b;
}

void ppr_inverse_and_bias(const PPRParams *p, const double z[PPR_NZ],
                          double Minv[PPR_N * PPR_N], double h[PPR_N]) {
    double M[PPR_N * PPR_N];
    const double inv_d = 1.0 / ppr_mass_and_bias(p, z, M, h);
    const double a = M[0], b = M[4], e = M[8], m13 = M[2], m23 = M[5];   /* M12 = 0 */
    /* Cofactors of the symmetric M (eq. 12). */
    const double c11 = b * e - m23 * m23, c12 = m23 * m13, c13 = -m13 * b;
    const double c22 = a * e - m13 * m13, c23 = -a * m23, c33 = a * b;
    Minv[0] = c11 * inv_d; Minv[1] = c12 * inv_d; Minv[2] = c13 * inv_d;
    Minv[3] = Minv[1];     Minv[4] = c22 * inv_d; Minv[5] = c23 * inv_d;
    Minv[6] = Minv[2];     Minv[7] = Minv[5];     Minv[8] = c33 * inv_d;
}

void ppr_plant_derivative(const PPRParams *p, const double F[PPR_M_U],
                          const double z[PPR_NZ], double dz[PPR_NZ]) {
    double Minv[PPR_N * PPR_N], h[PPR_N];
    ppr_inverse_and_bias(p, z, Minv, h);
    const double r[PPR_N] = {F[0] - h[0], F[1] - h[1], -h[2]};
    for (int i = 0; i < PPR_N; i++) {
        dz[i] = z[PPR_N + i];
        dz[PPR_N + i] = Minv[i * PPR_N] * r[0] + Minv[i * PPR_N + 1] * r[1] + Minv[i * PPR_N + 2] * r[2];
    }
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
