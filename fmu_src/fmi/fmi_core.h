/* The part of the FMI layer that FMI 2.0 and FMI 3.0 share (fmi_core.c): the instance and
 * its state machine, argument checks, values by value reference, FMU states and the step.
 * fmi2_layer.c and fmi3_layer.c are thin: they translate their standard's signatures,
 * callbacks and names into these calls, so both versions refuse the same bad calls for the
 * same reasons and compute bit for bit the same.  Free of any FMI header. */
#ifndef FMI_CORE_H
#define FMI_CORE_H

#include <stddef.h>

#include "model_hooks.h"

/* Numerically equal to fmi2Status and fmi3Status (OK, Warning, Discard, Error). */
typedef enum { CORE_OK = 0, CORE_WARNING = 1, CORE_DISCARD = 2, CORE_ERROR = 3 } CoreStatus;

enum { MODEL_VARIABLES(MODEL_VR_ENUM) N_VARIABLES };

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,   /* FMI 3.0: Step Mode */
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5,
} State;

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define ST_GET (ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define ST_SET (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE)

/* What fmi2Reset / fmi3Reset restore and an FMU state captures: values only. */
typedef struct {
    State state;
    int stop_defined;
    double stop_time;
    ModelData data;
    /* The calculated outputs (model_update_outputs) are behind the state or the inputs:
     * they are computed when a value is read, not after every step or set.  A master that
     * steps once per switch and reads only at the end skips two law evaluations a step. */
    int outputs_stale;
} Run;

typedef struct Instance Instance;

/* One line of the resources' start_values.txt: a parameter's start value that replaces the
 * variable table's compiled one (Integer and Boolean values are whole numbers here). */
typedef struct {
    int vr;
    int line;       /* of the file, for the message of a second line for the same parameter */
    double value;
} StartValue;

#define START_FILE_NAME "start_values.txt"

/* One FMI version's names and callbacks. */
typedef struct {
    const char *prefix;              /* "fmi2" or "fmi3": the calls' names in messages */
    const char *type_names[3];       /* of VT_REAL, VT_INTEGER, VT_BOOLEAN in Get/Set names */
    const char *setup_call;          /* the call that takes the stop time */
    const char *reset_hint;          /* how to leave the error state */
    const char *step_state;          /* the name of ST_STEP_COMPLETE: StepComplete, or Step Mode's */
    int time_vr;                     /* the value reference of time (FMI 3.0), or -1 */
    void (*log)(const Instance *c, CoreStatus status, const char *category, const char *message);
    void *(*alloc)(const Instance *c, size_t size);   /* zeroed; NULL when out of memory */
    void (*release)(const Instance *c, void *p);
} Layer;

struct Instance {
    const Layer *layer;
    char instance_name[128];
    int logging_on_at_start;
    int logging_on;
    unsigned categories;    /* bit i: the i-th log category enabled */
    Run run;
    /* The start values of resources/start_values.txt (core_read_start_file), applied after the
     * compiled ones by every reset: the instance's own, as read when it was created.  Room for
     * N_VARIABLES (each parameter once), allocated only when the file is there. */
    StartValue *start_file;
    int n_start_file;
    /* FMU states handed out and not yet freed: a pointer is used only if it is in this
     * set, so a stale or foreign pointer is refused, not read.  An open-addressing hash
     * table (NULL empty, a marker for a removed entry) of cap_live slots, a power of two:
     * a master that keeps thousands of states (prefix reuse) finds and frees each in
     * constant time. */
    void **live;
    size_t n_live, n_dead, cap_live;
};

/* Live instances: the process-wide set of instances created and not yet freed. */
int core_register(Instance *c);      /* 0 when out of memory */
int core_unregister(const void *p);  /* 0 if p was not live */
int core_is_live(const void *p);

/* Logging: calls (when enabled) and refusals (always; these enter the error state). */
void core_log_calls(Instance *c, const char *fname);
CoreStatus core_fail(Instance *c, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
const char *core_state_name(const Instance *c);

/* Opens an FMI call: a pointer that is not a live instance (NULL, freed, foreign) gets
 * an error before it is read (nobody to log to); a call the state machine forbids is
 * logged and refused.  CAST turns a CoreStatus into the layer's status type. */
#define CORE_BEGIN(comp, fname, allowed, CAST)                                              \
    if (!core_is_live(comp)) return CAST(CORE_ERROR);                                      \
    Instance *c = (Instance *)(comp);                                                      \
    if (!(c->run.state & (allowed)))                                                       \
        return CAST(core_fail(c, "%s is not allowed in state %s", fname, core_state_name(c))); \
    core_log_calls(c, fname)

/* Life cycle. */
void core_init(Instance *c, const Layer *layer, const char *instance_name, int logging_on);
void core_reset(Instance *c);
/* Reads the optional START_FILE_NAME in the resources folder, before the first reset: location
 * is FMI 2.0's fmuResourceLocation (a URI, is_uri = 1) or FMI 3.0's resourcePath (a directory
 * path); NULL or "" (or an FMI 2.0 URI of another scheme than file:, with a warning) reads
 * nothing.  Every line `name = value` must set a parameter to a value in its range; a bad line
 * or a file that is there but cannot be read is logged (the file, the line, the fix) and gives
 * CORE_ERROR: the caller then refuses to create the instance. */
CoreStatus core_read_start_file(Instance *c, const char *fname, const char *location, int is_uri);
void core_release_states(Instance *c);   /* and the start values: before the instance itself is freed */
CoreStatus core_set_debug_logging(Instance *c, const char *fname, int on, size_t n, const char *const categories[]);
CoreStatus core_setup(Instance *c, const char *fname, double start_time, int stop_defined, double stop_time);
CoreStatus core_exit_init(Instance *c, const char *fname);

/* Values: width is the size of one element of values (for Integer/Boolean: int, or the
 * FMI 3.0 bool); every vr is checked before any value is read or written. */
CoreStatus core_get(Instance *c, const char *fname, const unsigned vr[], size_t nvr, void *values,
                    VarType type, size_t width);
CoreStatus core_set(Instance *c, const char *fname, const unsigned vr[], size_t nvr, const void *values,
                    VarType type, size_t width);
/* A Get/Set of a type this FMU has no variable of: only an empty call is valid. */
CoreStatus core_no_such_type(Instance *c, const char *fname, const unsigned vr[], size_t nvr);

/* FMU states: values, serialised byte for byte with a header and a checksum. */
CoreStatus core_get_state(Instance *c, const char *fname, void **state);
CoreStatus core_set_state(Instance *c, const char *fname, const void *state);
CoreStatus core_free_state(Instance *c, const char *fname, void **state);
CoreStatus core_state_size(Instance *c, const char *fname, const void *state, size_t *size);
CoreStatus core_serialize(Instance *c, const char *fname, const void *state, unsigned char *bytes, size_t size);
CoreStatus core_deserialize(Instance *c, const char *fname, const unsigned char *bytes, size_t size,
                            void **state);

/* Advances from t to t + h (t must be where the instance is). */
CoreStatus core_do_step(Instance *c, const char *fname, double t, double h);

#endif
