/* The library sctm_master (native/libsctm_master, what Evaluator(master="c")
 * loads): a minimal co-simulation master loop in C, called from Python through
 * ctypes with the function pointers of an FMU that fmpy has loaded: it
 * drives one FMI 2.0 instance through a piecewise-constant Integer input
 * and reads Real outputs at given times.  The FMI calls are the same ones
 * the Python loop would make; only the interpreter overhead per call goes. */
#include <stddef.h>

#include "fmi2FunctionTypes.h"

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

/* On [t[i], t[i+1]) the Integer input input_vr holds values[i]
 * (i = 0 .. n_segments-1; it is set only where it changes, and always on
 * the first segment).  At each read_times[j] (ascending, inside
 * [t[0], t[n_segments]]) the n_read_vrs Reals read_vrs are read into
 * out[j * n_read_vrs ...]; a read time that is not a segment bound becomes
 * an extra communication point.  After segment save_after[k] (ascending;
 * its reads done) the instance's state is taken with get_state into
 * states[k], which must be NULL on entry (n_saves = 0 takes none; a failed
 * run leaves the states it did not reach NULL).  Returns fmi2OK, or the
 * status of the first call worse than fmi2Warning, with the time of that
 * call in *failed_at.  no_set_prior is every fmi2DoStep's
 * noSetFMUStatePriorToCurrentPoint: fmi2False when the caller may restore an
 * earlier state later (prefix reuse). */
EXPORT int sctm_master_run(fmi2Component comp, fmi2DoStepTYPE *do_step,
                           fmi2SetIntegerTYPE *set_integer, fmi2GetRealTYPE *get_real,
                           fmi2ValueReference input_vr, int n_segments, const double *t,
                           const int *values, int n_reads, const double *read_times,
                           int n_read_vrs, const fmi2ValueReference *read_vrs, double *out,
                           double *failed_at, fmi2GetFMUstateTYPE *get_state, int n_saves,
                           const int *save_after, fmi2FMUstate *states, fmi2Boolean no_set_prior) {
    double now = t[0];
    int j = 0, k = 0, have_value = 0;
    fmi2Integer current = 0;
    fmi2Status st;
    for (int i = 0; i < n_segments; i++) {
        if (!have_value || values[i] != current) {
            current = values[i];
            have_value = 1;
            if ((st = set_integer(comp, &input_vr, 1, &current)) > fmi2Warning) goto failed;
        }
        const double end = t[i + 1];
        while (j < n_reads && read_times[j] <= end) {
            if (read_times[j] > now) {
                if ((st = do_step(comp, now, read_times[j] - now, no_set_prior)) > fmi2Warning) goto failed;
                now = read_times[j];
            }
            if ((st = get_real(comp, read_vrs, (size_t)n_read_vrs, out + (size_t)j * (size_t)n_read_vrs)) > fmi2Warning)
                goto failed;
            j++;
        }
        if (end > now) {
            if ((st = do_step(comp, now, end - now, no_set_prior)) > fmi2Warning) goto failed;
            now = end;
        }
        if (k < n_saves && save_after[k] == i) {
            if ((st = get_state(comp, &states[k])) > fmi2Warning) goto failed;
            k++;
        }
    }
    return fmi2OK;
failed:
    *failed_at = now;
    return (int)st;
}

/* Frees n states of one instance (a batch of fmi2FreeFMUstate calls in one
 * ctypes call); NULL entries are skipped.  Returns the worst status. */
EXPORT int sctm_master_free_states(fmi2Component comp, fmi2FreeFMUstateTYPE *free_state, int n,
                                   fmi2FMUstate *states) {
    fmi2Status worst = fmi2OK;
    for (int i = 0; i < n; i++) {
        if (!states[i]) continue;
        const fmi2Status st = free_state(comp, &states[i]);
        if (st > worst) worst = st;
    }
    return (int)worst;
}
