/* Exports psc_control of fmu_src/model/psc.h (static inline there) so that
 * tests/test_psc_generic.py can check it, for sizes other than the PPR
 * robot's, against numpy's eq. (6).  flags[0] = near_singular,
 * flags[1] = saturated. */
#include "psc.h"

void psc_control_export(int n, int mu, const int *controlled, const double *M, double det_m,
                        const double *h, const double *sdd_star, double det_min, double dls_lambda, double dls_sigma,
                        double f_max, int smooth_limit, double *F, double *qdd, double *det, int flags[2]) {
    PSCInfo info;
    psc_control(n, mu, controlled, M, det_m, h, sdd_star, det_min, dls_lambda, dls_sigma, f_max, smooth_limit, F, qdd,
                &info);
    *det = info.det;
    flags[0] = info.near_singular;
    flags[1] = info.saturated;
}
