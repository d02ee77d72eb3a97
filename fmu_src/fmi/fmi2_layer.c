/* The FMI 2.0 Co-Simulation layer shared by every model here.  It knows a
 * model only through config.h (ModelData, the variable table) and the hooks
 * of model_hooks.h.  It checks the calling sequence against a state mask,
 * validates every argument, and says why it refuses through the logger.
 * All state lives in one allocated Instance: several run side by side (the
 * process shares only the list of live instances, to refuse dead pointers). */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model_hooks.h"

#ifdef _WIN32
#ifndef WIN32_LEAN_AND_MEAN
#define WIN32_LEAN_AND_MEAN
#endif
#ifndef NOMINMAX
#define NOMINMAX
#endif
#if !defined(_WIN32_WINNT) || _WIN32_WINNT < 0x0600
#undef _WIN32_WINNT
#define _WIN32_WINNT 0x0600   /* SRWLOCK: Windows Vista and later */
#endif
#include <windows.h>
#else
#include <pthread.h>
#endif

enum { MODEL_VARIABLES(MODEL_VR_ENUM) N_VARIABLES };
static const VarInfo VARIABLES[N_VARIABLES] = {MODEL_VARIABLES(MODEL_VAR_INFO)};

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5,
} State;

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define ST_GET (ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define ST_SET (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE)

/* Log categories, in the order of modelDescription.xml. */
static const char *const CATEGORIES[] = {"logStatusError", "logStatusWarning", "logCalls"};
#define N_CATEGORIES (sizeof CATEGORIES / sizeof CATEGORIES[0])
enum { CAT_ERROR = 0, CAT_WARNING = 1, CAT_CALLS = 2 };

/* What fmi2Reset restores and an FMU state captures: values only. */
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

typedef struct {
    fmi2CallbackFunctions cb;
    char instance_name[128];
    int logging_on_at_start;
    int logging_on;
    unsigned categories;    /* bit i: CATEGORIES[i] enabled */
    Run run;
    /* FMU states handed out and not yet freed: a pointer is used only if it
     * is in this set, so a stale or foreign pointer is refused, not read.  An
     * open-addressing hash table (NULL empty, DEAD_SLOT a removed entry) of
     * cap_live slots, a power of two: a master that keeps thousands of states
     * (prefix reuse) finds and frees each in constant time. */
    void **live;
    size_t n_live, n_dead, cap_live;
} Instance;

#define SNAPSHOT_MAGIC "PPRFMUS"
#define SNAPSHOT_VERSION 5u   /* 2: Run has outputs_stale; 3: a checksum; 4: the energy and switch sums; 5: the penalty depth */

typedef struct {
    char magic[8];
    uint32_t version;
    uint32_t size;
    char guid[40];
    uint64_t checksum;   /* FNV-1a of every byte with this field 0: a damaged state is refused */
    Run run;
} Snapshot;

static void free_snapshot(Instance *c, Snapshot *s);

static const char dead_slot_marker = 0;
#define DEAD_SLOT ((void *)&dead_slot_marker)   /* a removed entry of Instance.live */

/* ------------------------------------------------------------------ */
/* Live instances                                                      */

/* Every instance fmi2Instantiate returned and fmi2FreeInstance has not yet freed.  FMI
 * leaves a call on a freed or foreign pointer undefined; looking the pointer up here
 * before reading it turns that into fmi2Error (or, for fmi2FreeInstance, nothing) instead
 * of a crash or an answer read from freed memory.  The list holds pointers only, so the
 * instances stay independent; it is shared by the whole process, hence malloc (not one
 * instance's allocator) and a lock, so threads may create, use and free their own
 * instances at once; no callback runs with the lock held, so a logger or allocator that
 * calls back into the FMU cannot deadlock.  Not covered: freeing an instance while another
 * thread is inside a call on it (the caller's race), and a stale pointer whose address the
 * allocator has since given to a new instance (it then names that instance). */
static void **live_instances;
static size_t n_instances, cap_instances;

#ifdef _WIN32
static SRWLOCK instances_lock = SRWLOCK_INIT;   /* static: no init call, no DllMain */
static void lock_instances(void) { AcquireSRWLockExclusive(&instances_lock); }
static void unlock_instances(void) { ReleaseSRWLockExclusive(&instances_lock); }
#else
static pthread_mutex_t instances_lock = PTHREAD_MUTEX_INITIALIZER;
static void lock_instances(void) { pthread_mutex_lock(&instances_lock); }
static void unlock_instances(void) { pthread_mutex_unlock(&instances_lock); }
#endif

/* Index of p in the list, or n_instances; the caller holds the lock.  Only compares
 * addresses: p itself is never read. */
static size_t find_instance(const void *p) {
    size_t i = 0;
    while (i < n_instances && live_instances[i] != p) i++;
    return i;
}

/* Adds a new instance; 0 if the list cannot grow (out of memory). */
static int register_instance(void *p) {
    int ok = 1;
    lock_instances();
    if (n_instances == cap_instances) {
        const size_t cap = cap_instances ? 2 * cap_instances : 8;
        void **grown = (void **)realloc(live_instances, cap * sizeof *grown);
        if (grown) {
            live_instances = grown;
            cap_instances = cap;
        } else {
            ok = 0;
        }
    }
    if (ok) live_instances[n_instances++] = p;
    unlock_instances();
    return ok;
}

/* Removes p; 0 if it was not live (freed already, or never an instance).  The list is
 * released with the last instance, so an unloaded library leaves no block behind. */
static int unregister_instance(const void *p) {
    lock_instances();
    const size_t i = find_instance(p);
    const int found = i < n_instances;
    if (found) live_instances[i] = live_instances[--n_instances];
    if (n_instances == 0) {
        free(live_instances);
        live_instances = NULL;
        cap_instances = 0;
    }
    unlock_instances();
    return found;
}

static int is_live_instance(const void *p) {
    if (!p) return 0;
    lock_instances();
    const int found = find_instance(p) < n_instances;
    unlock_instances();
    return found;
}

/* ------------------------------------------------------------------ */
/* Logging and state checks                                            */

static void vlog(Instance *c, fmi2Status status, int cat, const char *fmt, va_list ap) {
    if (!c->cb.logger) return;
    if (cat != CAT_ERROR && !(c->logging_on && (c->categories & (1u << cat)))) return;
    char raw[1024], msg[2048];
    vsnprintf(raw, sizeof raw, fmt, ap);
    /* The logger treats its message as a format: escape '%'. */
    size_t j = 0;
    for (size_t i = 0; raw[i] && j + 2 < sizeof msg; i++) {
        msg[j++] = raw[i];
        if (raw[i] == '%') msg[j++] = '%';
    }
    msg[j] = '\0';
    c->cb.logger(c->cb.componentEnvironment, c->instance_name, status, CATEGORIES[cat], msg);
}

static void log_calls(Instance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, fmi2OK, CAT_CALLS, fmt, ap);
    va_end(ap);
}

/* Logs why, enters the error state and returns fmi2Error. */
static fmi2Status fail(Instance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, fmi2Error, CAT_ERROR, fmt, ap);
    va_end(ap);
    c->run.state = ST_ERROR;
    return fmi2Error;
}

static const char *state_name(State s) {
    switch (s) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "InitializationMode";
    case ST_STEP_COMPLETE: return "StepComplete";
    case ST_STEP_FAILED: return "StepFailed";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error (call fmi2Reset or fmi2SetFMUstate to recover)";
    }
    return "?";
}

/* Opens an FMI call: a pointer that is not a live instance (NULL, freed, foreign) gets
 * fmi2Error before it is read (nobody to log to); a call the state machine forbids is
 * logged and refused. */
#define BEGIN(fname, allowed)                                                          \
    if (!is_live_instance(comp)) return fmi2Error;                                     \
    Instance *c = (Instance *)comp;                                                    \
    if (!(c->run.state & (allowed)))                                                   \
        return fail(c, fname " is not allowed in state %s", state_name(c->run.state)); \
    log_calls(c, fname)

#define REQUIRE(cond, ...) \
    do { if (!(cond)) return fail(c, __VA_ARGS__); } while (0)

/* ------------------------------------------------------------------ */
/* Variables                                                           */

static void set_start_values(ModelData *d) {
    memset(d, 0, sizeof *d);
    for (int i = 0; i < N_VARIABLES; i++) {
        const VarInfo *v = &VARIABLES[i];
        if (isnan(v->start)) continue;
        char *p = (char *)d + v->offset;
        if (v->type == VT_REAL) *(double *)p = v->start;
        else *(int *)p = (int)v->start;
    }
}

static const char *type_name(VarType t) {
    return t == VT_REAL ? "Real" : t == VT_INTEGER ? "Integer" : "Boolean";
}

/* Checks that vr[i] exists and is of the called type. */
static fmi2Status check_vrs(Instance *c, const char *fname, const fmi2ValueReference vr[],
                            size_t nvr, const void *values, VarType type) {
    if (nvr == 0) return fmi2OK;
    REQUIRE(vr && values, "%s: vr and value must not be NULL when nvr = %zu", fname, nvr);
    for (size_t i = 0; i < nvr; i++) {
        REQUIRE(vr[i] < N_VARIABLES, "%s: value reference %u does not exist (this FMU has 0 .. %d)",
                fname, (unsigned)vr[i], N_VARIABLES - 1);
        const VarInfo *v = &VARIABLES[vr[i]];
        REQUIRE(v->type == type, "%s: value reference %u is '%s', a %s variable: use fmi2Get/Set%s",
                fname, (unsigned)vr[i], v->name, type_name(v->type), type_name(v->type));
    }
    return fmi2OK;
}

/* Whether variable v may be set in the current state; logs why not. */
static fmi2Status check_settable(Instance *c, const char *fname, const VarInfo *v) {
    REQUIRE(v->causality != CA_OUTPUT, "%s: '%s' is an output and cannot be set", fname, v->name);
    if (v->causality == CA_PARAMETER && v->variability == VA_FIXED)
        REQUIRE(c->run.state & (ST_INSTANTIATED | ST_INIT),
                "%s: '%s' is a fixed parameter: set it before fmi2ExitInitializationMode "
                "(or call fmi2Reset first)", fname, v->name);
    return fmi2OK;
}

/* Refuses x outside v's declared range, naming only the bounds that exist (NONE = no bound). */
static fmi2Status check_range(Instance *c, const char *fname, const VarInfo *v, double x) {
    if (!(x < v->min) && !(x > v->max)) return fmi2OK;
    char range[64];
    if (isnan(v->max))
        snprintf(range, sizeof range, ": it must be >= %g", v->min);
    else if (isnan(v->min))
        snprintf(range, sizeof range, ": it must be <= %g", v->max);
    else
        snprintf(range, sizeof range, " [%g, %g]", v->min, v->max);
    return fail(c, "%s: '%s' = %.17g is outside its range%s (%s)", fname, v->name, x, range,
                v->description);
}

/* Outputs in initialisation mode follow from the parameters set so far; after a step or
 * a set of an input they are computed on the first read. */
static void refresh_outputs(Instance *c) {
    if (c->run.state == ST_INIT) {
        model_initialize(&c->run.data);
    } else if (c->run.outputs_stale) {
        model_update_outputs(&c->run.data);
    }
    c->run.outputs_stale = 0;
}

/* ------------------------------------------------------------------ */
/* Inquiry, creation and destruction                                   */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", ST_ANY);
    REQUIRE(nCategories == 0 || categories, "fmi2SetDebugLogging: categories is NULL but nCategories = %zu",
            nCategories);
    unsigned mask = 0;
    for (size_t i = 0; i < nCategories; i++) {
        REQUIRE(categories[i], "fmi2SetDebugLogging: categories[%zu] is NULL", i);
        size_t k = 0;
        while (k < N_CATEGORIES && strcmp(categories[i], CATEGORIES[k]) != 0) k++;
        REQUIRE(k < N_CATEGORIES, "fmi2SetDebugLogging: unknown log category '%s' (known: "
                "logStatusError, logStatusWarning, logCalls)", categories[i]);
        mask |= 1u << k;
    }
    c->logging_on = loggingOn ? 1 : 0;
    c->categories = nCategories == 0 ? ~0u : mask;
    return fmi2OK;
}

static void reset_run(Instance *c) {
    memset(&c->run, 0, sizeof c->run);
    c->run.state = ST_INSTANTIATED;
    set_start_values(&c->run.data);
    c->logging_on = c->logging_on_at_start;
    c->categories = ~0u;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    Instance probe;   /* for logging before the instance exists */
    memset(&probe, 0, sizeof probe);
    probe.cb = *functions;
    snprintf(probe.instance_name, sizeof probe.instance_name, "%s", instanceName ? instanceName : "?");
    if (!instanceName || !*instanceName) {
        fail(&probe, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fail(&probe, "fmi2Instantiate: " MODEL_NAME " supports Co-Simulation only (fmuType = %d)", (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        fail(&probe, "fmi2Instantiate: GUID '%s' does not match this binary's " MODEL_GUID
             " (the modelDescription.xml and the binary come from different builds)", fmuGUID ? fmuGUID : "(null)");
        return NULL;
    }
    Instance *c = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!c) {
        fail(&probe, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(c, &probe, sizeof probe);
    c->logging_on_at_start = loggingOn ? 1 : 0;
    reset_run(c);
    if (!register_instance(c)) {
        functions->freeMemory(c);
        fail(&probe, "fmi2Instantiate: out of memory");
        return NULL;
    }
    return c;
}

/* A pointer that is not a live instance is ignored (a second free, NULL, a foreign
 * pointer): fmi2FreeInstance has no status to refuse with. */
void fmi2FreeInstance(fmi2Component comp) {
    if (!unregister_instance(comp)) return;
    Instance *c = (Instance *)comp;
    log_calls(c, "fmi2FreeInstance");
    for (size_t i = 0; i < c->cap_live; i++)   /* states left unfreed */
        if (c->live[i] && c->live[i] != DEAD_SLOT) free_snapshot(c, (Snapshot *)c->live[i]);
    if (c->live) c->cb.freeMemory(c->live);
    c->cb.freeMemory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", ST_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;   /* fixed-step RK4: the step is the parameter step_size */
    REQUIRE(isfinite(startTime), "fmi2SetupExperiment: startTime = %g must be finite", startTime);
    if (stopTimeDefined)
        REQUIRE(isfinite(stopTime) && stopTime >= startTime,
                "fmi2SetupExperiment: stopTime = %g must be finite and >= startTime = %g", stopTime, startTime);
    c->run.data.time = startTime;
    c->run.stop_defined = stopTimeDefined ? 1 : 0;
    c->run.stop_time = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    BEGIN("fmi2EnterInitializationMode", ST_INSTANTIATED);
    c->run.state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    BEGIN("fmi2ExitInitializationMode", ST_INIT);
    char msg[512];
    if (model_validate(&c->run.data, msg, sizeof msg) != 0)
        return fail(c, "fmi2ExitInitializationMode: %s", msg);
    model_initialize(&c->run.data);
    for (int i = 0; i < N_VARIABLES; i++) {
        const VarInfo *v = &VARIABLES[i];
        if (v->causality == CA_OUTPUT && v->type == VT_REAL)
            REQUIRE(isfinite(*(const double *)((const char *)&c->run.data + v->offset)),
                    "fmi2ExitInitializationMode: output '%s' is not finite at the initial state", v->name);
    }
    c->run.state = ST_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    BEGIN("fmi2Terminate", ST_STEP_COMPLETE | ST_STEP_FAILED);
    c->run.state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    BEGIN("fmi2Reset", ST_ANY);
    reset_run(c);
    return fmi2OK;
}

/* ------------------------------------------------------------------ */
/* Getting and setting values                                          */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN("fmi2GetReal", ST_GET);
    if (check_vrs(c, "fmi2GetReal", vr, nvr, value, VT_REAL) != fmi2OK) return fmi2Error;
    refresh_outputs(c);
    for (size_t i = 0; i < nvr; i++)
        value[i] = *(const double *)((const char *)&c->run.data + VARIABLES[vr[i]].offset);
    return fmi2OK;
}

static fmi2Status get_ints(Instance *c, const char *fname, const fmi2ValueReference vr[], size_t nvr,
                           int value[], VarType type) {
    if (check_vrs(c, fname, vr, nvr, value, type) != fmi2OK) return fmi2Error;
    refresh_outputs(c);
    for (size_t i = 0; i < nvr; i++)
        value[i] = *(const int *)((const char *)&c->run.data + VARIABLES[vr[i]].offset);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    BEGIN("fmi2GetInteger", ST_GET);
    return get_ints(c, "fmi2GetInteger", vr, nvr, value, VT_INTEGER);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", ST_GET);
    return get_ints(c, "fmi2GetBoolean", vr, nvr, value, VT_BOOLEAN);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    BEGIN("fmi2GetString", ST_GET);
    (void)value;
    REQUIRE(nvr == 0, "fmi2GetString: " MODEL_NAME " has no String variables (value reference %u)",
            vr ? (unsigned)vr[0] : 0u);
    return fmi2OK;
}

/* After a set: inputs change the outputs that depend on them. */
static fmi2Status after_set(Instance *c, int input_changed) {
    if (input_changed && c->run.state == ST_STEP_COMPLETE) c->run.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN("fmi2SetReal", ST_SET);
    if (check_vrs(c, "fmi2SetReal", vr, nvr, value, VT_REAL) != fmi2OK) return fmi2Error;
    int input = 0;
    for (size_t i = 0; i < nvr; i++) {   /* all or nothing: check first */
        const VarInfo *v = &VARIABLES[vr[i]];
        if (check_settable(c, "fmi2SetReal", v) != fmi2OK) return fmi2Error;
        REQUIRE(isfinite(value[i]), "fmi2SetReal: '%s' = %g is not a finite number", v->name, value[i]);
        if (check_range(c, "fmi2SetReal", v, value[i]) != fmi2OK) return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = &VARIABLES[vr[i]];
        *(double *)((char *)&c->run.data + v->offset) = value[i];
        input |= v->causality == CA_INPUT;
    }
    return after_set(c, input);
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", ST_SET);
    if (check_vrs(c, "fmi2SetInteger", vr, nvr, value, VT_INTEGER) != fmi2OK) return fmi2Error;
    int input = 0;
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = &VARIABLES[vr[i]];
        if (check_settable(c, "fmi2SetInteger", v) != fmi2OK) return fmi2Error;
        if (check_range(c, "fmi2SetInteger", v, (double)value[i]) != fmi2OK) return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = &VARIABLES[vr[i]];
        *(int *)((char *)&c->run.data + v->offset) = value[i];
        input |= v->causality == CA_INPUT;
    }
    return after_set(c, input);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", ST_SET);
    if (check_vrs(c, "fmi2SetBoolean", vr, nvr, value, VT_BOOLEAN) != fmi2OK) return fmi2Error;
    int input = 0;
    for (size_t i = 0; i < nvr; i++)
        if (check_settable(c, "fmi2SetBoolean", &VARIABLES[vr[i]]) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = &VARIABLES[vr[i]];
        *(int *)((char *)&c->run.data + v->offset) = value[i] ? fmi2True : fmi2False;
        input |= v->causality == CA_INPUT;
    }
    return after_set(c, input);
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    BEGIN("fmi2SetString", ST_SET);
    (void)value;
    REQUIRE(nvr == 0, "fmi2SetString: " MODEL_NAME " has no String variables (value reference %u)",
            vr ? (unsigned)vr[0] : 0u);
    return fmi2OK;
}

/* ------------------------------------------------------------------ */
/* FMU state: a copy of the Run values, serialised byte for byte        */

/* Whether a restored Run is one this FMU could have produced: one state,
 * finite times, every variable finite and in range, model fields sane. */
static int check_run(const Run *r, char *msg, size_t msg_len) {
    const unsigned st = (unsigned)r->state;
    if (!st || (st & ~(unsigned)ST_ANY) || (st & (st - 1))) {
        snprintf(msg, msg_len, "state word 0x%x is not one FMI state", st);
        return -1;
    }
    if (r->outputs_stale != 0 && r->outputs_stale != 1) {
        snprintf(msg, msg_len, "outputs flag %d is neither 0 nor 1", r->outputs_stale);
        return -1;
    }
    if (!isfinite(r->data.time) || (r->stop_defined && !isfinite(r->stop_time))) {
        snprintf(msg, msg_len, "time %g / stop time %g are invalid", r->data.time, r->stop_time);
        return -1;
    }
    for (int i = 0; i < N_VARIABLES; i++) {
        const VarInfo *v = &VARIABLES[i];
        const char *p = (const char *)&r->data + v->offset;
        const double x = v->type == VT_REAL ? *(const double *)p : (double)*(const int *)p;
        const int in_range = v->causality == CA_OUTPUT || (!(x < v->min) && !(x > v->max));
        if (!isfinite(x) || !in_range || (v->type == VT_BOOLEAN && x != 0.0 && x != 1.0)) {
            snprintf(msg, msg_len, "'%s' = %g is invalid", v->name, x);
            return -1;
        }
    }
    return model_check_state(&r->data, msg, msg_len);
}

/* FNV-1a over the snapshot's bytes with its checksum field taken as 0: any single changed byte
 * changes it (each step is a bijection of the running value). */
static uint64_t snapshot_checksum(const Snapshot *p) {
    Snapshot copy;
    memcpy(&copy, p, sizeof copy);
    copy.checksum = 0;
    const unsigned char *b = (const unsigned char *)&copy;
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < sizeof copy; i++) h = (h ^ b[i]) * 1099511628211ull;
    return h;
}

static int header_ok(const Snapshot *p) {
    return !(memcmp(p->magic, SNAPSHOT_MAGIC, sizeof p->magic) != 0 || p->version != SNAPSHOT_VERSION ||
             p->size != sizeof(Snapshot) || strncmp(p->guid, MODEL_GUID, sizeof p->guid) != 0);
}

/* The slot of p in the live set, or of the empty slot where the search for it ended. */
static size_t live_slot(const Instance *c, const void *p) {
    const size_t mask = c->cap_live - 1;
    size_t i = (size_t)(((uint64_t)(uintptr_t)p >> 4) * 0x9E3779B97F4A7C15ull >> 20) & mask;
    while (c->live[i] && c->live[i] != p) i = (i + 1) & mask;
    return i;
}

/* The snapshot behind an FMU state pointer, if this instance handed it out. */
static Snapshot *as_snapshot(const Instance *c, fmi2FMUstate s) {
    if (!s || !c->cap_live) return NULL;
    const size_t i = live_slot(c, s);
    return c->live[i] == s && header_ok((const Snapshot *)s) ? (Snapshot *)s : NULL;
}

/* Room for one more live state: the table at most half full, counting removed slots. */
static int reserve_live(Instance *c) {
    if (2 * (c->n_live + c->n_dead + 1) <= c->cap_live) return 1;
    size_t cap = c->cap_live ? c->cap_live : 16;
    while (2 * (c->n_live + 1) > cap / 2) cap *= 2;   /* rebuilt at most half full: room to grow */
    void **old = c->live;
    const size_t old_cap = c->cap_live;
    void **grown = (void **)c->cb.allocateMemory(cap, sizeof(void *));
    if (!grown) return 0;
    c->live = grown;
    c->cap_live = cap;
    c->n_dead = 0;
    for (size_t i = 0; i < old_cap; i++)
        if (old[i] && old[i] != DEAD_SLOT) c->live[live_slot(c, old[i])] = old[i];
    if (old) c->cb.freeMemory(old);
    return 1;
}

static Snapshot *new_snapshot(Instance *c) {
    if (!reserve_live(c)) return NULL;
    Snapshot *s = (Snapshot *)c->cb.allocateMemory(1, sizeof(Snapshot));
    if (!s) return NULL;
    c->live[live_slot(c, s)] = s;
    c->n_live++;
    return s;
}

static void free_snapshot(Instance *c, Snapshot *s) {
    const size_t i = live_slot(c, s);
    if (c->live[i] == s) {
        c->live[i] = DEAD_SLOT;
        c->n_live--;
        c->n_dead++;
    }
    memset(s, 0, sizeof *s);
    c->cb.freeMemory(s);
}

static void fill_snapshot(Snapshot *s, const Run *run) {
    memset(s, 0, sizeof *s);
    memcpy(s->magic, SNAPSHOT_MAGIC, sizeof s->magic);
    s->version = SNAPSHOT_VERSION;
    s->size = sizeof(Snapshot);
    snprintf(s->guid, sizeof s->guid, "%s", MODEL_GUID);
    memcpy(&s->run, run, sizeof s->run);   /* bytes, padding included, so the checksum covers what is copied */
    s->checksum = snapshot_checksum(s);
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2GetFMUstate", ST_ANY);
    REQUIRE(FMUstate, "fmi2GetFMUstate: FMUstate must not be NULL");
    Snapshot *s = (Snapshot *)*FMUstate;
    if (s) {
        REQUIRE(as_snapshot(c, s), "fmi2GetFMUstate: *FMUstate is neither NULL nor a live state of this instance");
    } else {
        s = new_snapshot(c);
        REQUIRE(s, "fmi2GetFMUstate: out of memory");
    }
    fill_snapshot(s, &c->run);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    BEGIN("fmi2SetFMUstate", ST_ANY);
    const Snapshot *s = as_snapshot(c, FMUstate);
    REQUIRE(s, "fmi2SetFMUstate: not a state of this instance (NULL, freed, or from another instance)");
    c->run = s->run;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2FreeFMUstate", ST_ANY);
    REQUIRE(FMUstate, "fmi2FreeFMUstate: FMUstate must not be NULL");
    if (!*FMUstate) return fmi2OK;
    Snapshot *s = as_snapshot(c, *FMUstate);
    REQUIRE(s, "fmi2FreeFMUstate: not a state of this instance (already freed?)");
    free_snapshot(c, s);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", ST_ANY);
    REQUIRE(size, "fmi2SerializedFMUstateSize: size must not be NULL");
    REQUIRE(as_snapshot(c, FMUstate), "fmi2SerializedFMUstateSize: not a state of this instance");
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    BEGIN("fmi2SerializeFMUstate", ST_ANY);
    const Snapshot *s = as_snapshot(c, FMUstate);
    REQUIRE(s, "fmi2SerializeFMUstate: not a state of this instance");
    REQUIRE(serializedState, "fmi2SerializeFMUstate: serializedState must not be NULL");
    REQUIRE(size >= sizeof(Snapshot), "fmi2SerializeFMUstate: buffer of %zu bytes is too small (need %zu, "
            "see fmi2SerializedFMUstateSize)", size, sizeof(Snapshot));
    memcpy(serializedState, s, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    BEGIN("fmi2DeSerializeFMUstate", ST_ANY);
    REQUIRE(serializedState && FMUstate, "fmi2DeSerializeFMUstate: serializedState and FMUstate must not be NULL");
    REQUIRE(size == sizeof(Snapshot), "fmi2DeSerializeFMUstate: %zu bytes is not a serialised state of "
            MODEL_NAME " (expected %zu)", size, sizeof(Snapshot));
    Snapshot tmp;
    memcpy(&tmp, serializedState, sizeof tmp);
    REQUIRE(header_ok(&tmp), "fmi2DeSerializeFMUstate: the bytes are not a state of this " MODEL_NAME
            " build (wrong magic, version or GUID)");
    REQUIRE(tmp.checksum == snapshot_checksum(&tmp), "fmi2DeSerializeFMUstate: the serialised state is "
            "damaged (checksum mismatch): serialise it again from a live state");
    char why[256];
    REQUIRE(check_run(&tmp.run, why, sizeof why) == 0,
            "fmi2DeSerializeFMUstate: the serialised state is corrupt: %s", why);
    Snapshot *s = (Snapshot *)*FMUstate;
    if (s) {
        REQUIRE(as_snapshot(c, s), "fmi2DeSerializeFMUstate: *FMUstate is neither NULL nor a live state of this instance");
    } else {
        s = new_snapshot(c);
        REQUIRE(s, "fmi2DeSerializeFMUstate: out of memory");
    }
    memcpy(s, &tmp, sizeof tmp);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    BEGIN("fmi2GetDirectionalDerivative", ST_ANY);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fail(c, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative = false)");
}

/* ------------------------------------------------------------------ */
/* Co-Simulation                                                       */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN("fmi2SetRealInputDerivatives", ST_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(c, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN("fmi2GetRealOutputDerivatives", ST_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(c, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN("fmi2DoStep", ST_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    ModelData *d = &c->run.data;
    const double t = currentCommunicationPoint, h = communicationStepSize;
    REQUIRE(isfinite(h) && h > 0.0, "fmi2DoStep: communicationStepSize = %g must be finite and > 0", h);
    REQUIRE(isfinite(t) && fabs(t - d->time) <= PPR_TIME_EPS * fmax(1.0, fabs(t)),
            "fmi2DoStep: currentCommunicationPoint = %.17g, but the FMU is at t = %.17g", t, d->time);
    REQUIRE(t + h > t, "fmi2DoStep: t + h == t in floating point (t = %.17g, h = %g): the step is below the "
            "resolution of the time and would do nothing; take a larger step", t, h);
    REQUIRE(!c->run.stop_defined || t + h <= c->run.stop_time + PPR_TIME_EPS * fmax(1.0, fabs(t)),
            "fmi2DoStep: t + h = %.17g is past the stopTime %.17g given to fmi2SetupExperiment",
            t + h, c->run.stop_time);
    char msg[512];
    c->run.outputs_stale = 1;
    if (model_do_step(d, t + h, msg, sizeof msg) != 0) return fail(c, "fmi2DoStep: %s", msg);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    BEGIN("fmi2CancelStep", ST_ANY);
    return fail(c, "fmi2CancelStep: fmi2DoStep always completes synchronously; there is nothing to cancel");
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN("fmi2GetStatus", ST_GET);
    (void)s; (void)value;
    return fmi2Discard;   /* no asynchronous doStep, so no pending status */
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", ST_GET);
    REQUIRE(value, "fmi2GetRealStatus: value must not be NULL");
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = c->run.data.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN("fmi2GetIntegerStatus", ST_GET);
    (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN("fmi2GetBooleanStatus", ST_GET);
    REQUIRE(value, "fmi2GetBooleanStatus: value must not be NULL");
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;   /* the model never asks to stop */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    BEGIN("fmi2GetStringStatus", ST_GET);
    (void)s; (void)value;
    return fmi2Discard;
}
