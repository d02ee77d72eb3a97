/* The fuzzy switching policy (see policy.h).  No FMI in here. */
#include "policy.h"

#include <math.h>
#include <stdio.h>

#include "integrate.h"   /* PPR_TIME_EPS */

static const char *const INPUT_NAMES[POLICY_INPUTS] = {"e_x", "e_y", "e_theta", "e_vx", "e_vy", "e_omega"};

void policy_errors(const double z[PPR_NZ], const double goal[PPR_NZ], double e[POLICY_INPUTS]) {
    for (int i = 0; i < POLICY_INPUTS; i++) e[i] = z[i] - goal[i];
    /* theta's error as an angle: the arm at theta_d + 2 pi is at the goal's pose */
    e[2] = e[2] - 2.0 * M_PI * floor((e[2] + M_PI) / (2.0 * M_PI));
}

int policy_choose(const SCTMPolicy *p, const double z[PPR_NZ], const double goal[PPR_NZ], int current,
                  double held, double min_dwell) {
    double e[POLICY_INPUTS], score[4] = {0.0, 0.0, 0.0, 0.0};
    policy_errors(z, goal, e);
    for (int r = 0; r < p->n_rules; r++) {
        double s = 0.0;
        for (int i = 0; i < POLICY_INPUTS; i++) {
            if (!p->used[i]) continue;
            const double u = (e[i] - p->centre[r][i]) / p->width[r][i];
            s += u * u;
        }
        const double mu = exp(-0.5 * s);
        const int k = p->law[r];
        if (p->inference == 1) score[k] += mu;
        else if (mu > score[k]) score[k] = mu;
    }
    int best = 0;
    for (int k = 1; k <= 3; k++)
        if (score[k] > (best ? score[best] : 0.0)) best = k;
    if (best == 0) return current ? current : 1;   /* nothing fires: hold */
    if (current < 1 || current > 3) return best;
    if (best == current || held < fmax(p->dwell, min_dwell) - PPR_TIME_EPS) return current;
    return score[best] > (1.0 + p->hysteresis) * score[current] ? best : current;
}

int policy_check(const SCTMPolicy *p, char *msg, size_t msg_len) {
    if (p->n_rules < 0 || p->n_rules > POLICY_MAX_RULES) {
        snprintf(msg, msg_len, "policy_rules = %d is out of range: use 0 (no policy) to %d", p->n_rules,
                 POLICY_MAX_RULES);
        return 1;
    }
    if (p->n_rules == 0) return 0;
    if (p->inference != 0 && p->inference != 1) {
        snprintf(msg, msg_len, "policy_inference = %d is invalid: use 0 (winner takes all) or 1 (weighted vote)",
                 p->inference);
        return 1;
    }
    int any = 0;
    for (int i = 0; i < POLICY_INPUTS; i++) any |= p->used[i] != 0;
    if (!any) {
        snprintf(msg, msg_len, "the policy uses no input: set at least one of policy_use[1..%d] "
                 "(e_x, e_y, e_theta, e_vx, e_vy, e_omega)", POLICY_INPUTS);
        return 1;
    }
    if (!(p->hysteresis >= 0.0 && isfinite(p->hysteresis)) || !(p->dwell >= 0.0 && isfinite(p->dwell))) {
        snprintf(msg, msg_len, "policy_hysteresis = %g and policy_dwell = %g must be finite and >= 0",
                 p->hysteresis, p->dwell);
        return 1;
    }
    for (int r = 0; r < p->n_rules; r++) {
        if (p->law[r] < 1 || p->law[r] > 3) {
            snprintf(msg, msg_len, "policy_law[%d] = %d is invalid: a rule proposes law 1, 2 or 3", r + 1, p->law[r]);
            return 1;
        }
        for (int i = 0; i < POLICY_INPUTS; i++) {
            if (!p->used[i]) continue;
            if (!isfinite(p->centre[r][i])) {
                snprintf(msg, msg_len, "policy_centre[%d,%d] (%s) = %g must be finite", r + 1, i + 1, INPUT_NAMES[i],
                         p->centre[r][i]);
                return 1;
            }
            if (!(p->width[r][i] > 0.0) || !isfinite(p->width[r][i])) {
                snprintf(msg, msg_len, "policy_width[%d,%d] (%s) = %g must be finite and > 0", r + 1, i + 1,
                         INPUT_NAMES[i], p->width[r][i]);
                return 1;
            }
        }
    }
    return 0;
}
