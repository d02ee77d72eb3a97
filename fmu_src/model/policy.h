/* The online switching policy (paper, Section VI): a fuzzy rule base with Gaussian membership
 * functions on the state's error from the goal that picks one of the partly stable laws at each
 * sample instant.  Free of FMI (used by PPRSCTM and by the native driver). */
#ifndef SCTM_POLICY_H
#define SCTM_POLICY_H

#include <stddef.h>

#include "ppr.h"

#define POLICY_MAX_RULES 12
#define POLICY_INPUTS PPR_NZ   /* e_x, e_y, e_theta (wrapped to [-pi, pi)), e_vx, e_vy, e_omega */

/* Rule r fires with mu_r = exp(-1/2 sum_i used_i ((e_i - centre[r][i]) / width[r][i])^2) and
 * proposes law[r].  A law's score is the largest mu of its rules (inference 0, winner takes
 * all) or their sum (inference 1, weighted vote); the best-scoring law is taken when it beats
 * the law in force by the factor 1 + hysteresis and that law has held for dwell seconds. */
typedef struct {
    int n_rules;                 /* 0: no policy (the controller input chooses) */
    int inference;               /* 0 winner takes all, 1 weighted vote */
    int used[POLICY_INPUTS];     /* which errors are inputs */
    double centre[POLICY_MAX_RULES][POLICY_INPUTS];
    double width[POLICY_MAX_RULES][POLICY_INPUTS];
    int law[POLICY_MAX_RULES];   /* 1..3 */
    double hysteresis;           /* >= 0 */
    double dwell;                /* >= 0 [s] */
} SCTMPolicy;

/* The error inputs of state z toward goal (theta's wrapped to [-pi, pi)). */
void policy_errors(const double z[PPR_NZ], const double goal[PPR_NZ], double e[POLICY_INPUTS]);

/* The law the policy picks at state z, with `current` in force (0: none yet) since `held` s; a
 * law is kept at least max(dwell, min_dwell) s.  All memberships underflowing to 0 keep the
 * current law (law 1 if none). */
int policy_choose(const SCTMPolicy *p, const double z[PPR_NZ], const double goal[PPR_NZ], int current,
                  double held, double min_dwell);

/* 0 if the rule base can be evaluated, else writes the reason naming the parameter to msg. */
int policy_check(const SCTMPolicy *p, char *msg, size_t msg_len);

#endif
