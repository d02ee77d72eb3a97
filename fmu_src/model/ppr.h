/* The PPR planar manipulator alone: its parameters, dimensions, the mass
 * matrix and bias terms of eq. (9)-(10), and the open-loop plant
 * derivative.  Plain C99, free of FMI and of any controller, so the same
 * code serves both FMUs and the native benchmark driver. */
#ifndef PPR_H
#define PPR_H

#define PPR_N 3          /* generalised coordinates q = (x, y, theta) */
#define PPR_NZ 6         /* state z = (q, q') */
#define PPR_M_U 2        /* actuated joints: the X and Y carriages */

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

/* z' of the open-loop plant under carriage forces F (PPRPlant, and law 0
 * of the switched controller). */
void ppr_plant_derivative(const PPRParams *p, const double F[PPR_M_U],
                          const double z[PPR_NZ], double dz[PPR_NZ]);

#endif
