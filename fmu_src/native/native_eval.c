/* The native limit: evaluates a switching sequence with the same model and
 * controller code as PPRSCTM.fmu, with no FMI boundary.  It integrates
 * between the same communication points as the Python evaluator (each law
 * switch, the weight switch, the end), so the fitness is bit-identical. */
#include <string.h>

#include "sctm.h"

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

/* Fitness of eq. (30): the squared errors weighted by w before t_split and
 * by w_star after it, plus zeta times the summed penalty.  Returns 0, or -1
 * if the state became non-finite (then *fitness is untouched). */
EXPORT int sctm_native_fitness(const SCTMSettings *set, const double z0[PPR_NZ], double step_size,
                               double sample_period, const int *genes, int n_genes, double gene_dt,
                               double t_split, const double w[PPR_NZ], const double w_star[PPR_NZ],
                               double zeta, double *fitness, int *collisions) {
    double z[PPR_NZ], t = 0.0;
    char msg[256];
    SCTMCost cost, split;
    memset(&cost, 0, sizeof cost);
    memcpy(z, z0, sizeof z);
    Sampler sampler = {0.0, sample_period, 1};
    SCTMContext ctx = {set, 0, &cost, {0.0, 0, 0}, 0, 0, sample_period};
    memset(&split, 0, sizeof split);
    int split_done = !(t_split > 0.0);   /* t_split = 0: every sample has the w_star weights */
    /* tm is the communication point as a master holds it; like an FMU, the
     * integrator goes from its own time to tm + (t_next - tm). */
    double tm = 0.0;
    int j = 0;
    while (j < n_genes) {
        ctx.law = genes[j];
        int k = j + 1;
        while (k < n_genes && genes[k] == genes[j]) k++;
        const double t_next = (double)k * gene_dt;
        if (!split_done && t_split <= t_next) {
            if (t_split > tm) {
                if (sctm_integrate(&ctx, z, &t, tm + (t_split - tm), step_size, &sampler, msg, sizeof msg))
                    return -1;
                tm = t_split;
            }
            split = cost;
            split_done = 1;
        }
        if (t_next > tm) {
            if (sctm_integrate(&ctx, z, &t, tm + (t_next - tm), step_size, &sampler, msg, sizeof msg))
                return -1;
            tm = t_next;
        }
        j = k;
    }
    double f = zeta * cost.penalty;
    for (int i = 0; i < PPR_NZ; i++) f += w[i] * split.sq_err[i] + w_star[i] * (cost.sq_err[i] - split.sq_err[i]);
    *fitness = f;
    *collisions = cost.penalised_samples;
    return 0;
}

EXPORT int sctm_native_settings_size(void) { return (int)sizeof(SCTMSettings); }

EXPORT int sctm_native_policy_size(void) { return (int)sizeof(SCTMPolicy); }

/* One episode under the switching policy: eq. (30) of the run from z0 to t_end with the law
 * chosen by `policy` at every sample instant (sctm_integrate_policy, the FMU's own loop), the
 * final state, the penalised samples and the law switches.  The training loop of the policy
 * calls this; the same code in PPRSCTM gives bit for bit the same run.  Returns 0, or -1 if
 * the state became non-finite. */
EXPORT int sctm_native_policy_episode(const SCTMSettings *set, const SCTMPolicy *policy, const double z0[PPR_NZ],
                                      double step_size, double sample_period, double t_end, double t_split,
                                      double min_dwell, const double w[PPR_NZ], const double w_star[PPR_NZ],
                                      double zeta, double z_end[PPR_NZ], double *fitness, int *collisions,
                                      int *switches) {
    double t = 0.0;
    char msg[256];
    SCTMCost cost, split;
    memset(&cost, 0, sizeof cost);
    memset(&split, 0, sizeof split);
    cost.last_law = -1;
    memcpy(z_end, z0, sizeof(double) * PPR_NZ);
    Sampler sampler = {0.0, sample_period, 1};
    SCTMContext ctx = {set, 0, &cost, {0.0, 0, 0}, 0, 0, sample_period};
    if (t_split > 0.0) {
        if (sctm_integrate_policy(&ctx, policy, min_dwell, z_end, &t, t_split, step_size, &sampler, msg, sizeof msg))
            return -1;
        split = cost;
    }
    if (sctm_integrate_policy(&ctx, policy, min_dwell, z_end, &t, t_end, step_size, &sampler, msg, sizeof msg))
        return -1;
    double f = zeta * cost.penalty;
    for (int i = 0; i < PPR_NZ; i++) f += w[i] * split.sq_err[i] + w_star[i] * (cost.sq_err[i] - split.sq_err[i]);
    *fitness = f;
    *collisions = cost.penalised_samples;
    *switches = cost.switches;
    return 0;
}
