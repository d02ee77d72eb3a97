/* The FMI layer's shared part (see fmi_core.h): everything about an instance that does not
 * depend on the FMI version.  It knows a model only through config.h (ModelData, the
 * variable table) and the hooks of model_hooks.h, and the version only through the Layer
 * it is given: the calls' names, the logger and the allocator.  It checks the calling
 * sequence against a state mask, validates every argument, and says why it refuses.  All
 * state lives in one allocated Instance: several run side by side (the process shares only
 * the list of live instances, to refuse dead pointers). */
#if defined(_MSC_VER) && !defined(_CRT_SECURE_NO_WARNINGS)
#define _CRT_SECURE_NO_WARNINGS   /* fopen and strerror are standard C: no _s variants */
#endif
#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_core.h"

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

static const VarInfo VARIABLES[N_VARIABLES] = {MODEL_VARIABLES(MODEL_VAR_INFO)};

/* Log categories, in the order of modelDescription.xml. */
static const char *const CATEGORIES[] = {"logStatusError", "logStatusWarning", "logCalls"};
#define N_CATEGORIES (sizeof CATEGORIES / sizeof CATEGORIES[0])
enum { CAT_ERROR = 0, CAT_WARNING = 1, CAT_CALLS = 2 };

#define SNAPSHOT_MAGIC "PPRFMUS"
#define SNAPSHOT_VERSION 7u   /* 2: Run has outputs_stale; 3: a checksum; 4: the energy and switch sums; 5: the penalty depth;
                                 6: obstacle shapes (kinds, the vertex pool; 32 obstacles); 7: the switching policy */

/* The same bytes from the FMI 2.0 and the FMI 3.0 binary of a model: a state serialised by
 * one is restored by the other. */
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

/* Every instance an Instantiate call returned and FreeInstance has not yet freed.  FMI
 * leaves a call on a freed or foreign pointer undefined; looking the pointer up here
 * before reading it turns that into an error (or, for FreeInstance, nothing) instead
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
int core_register(Instance *p) {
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
int core_unregister(const void *p) {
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

int core_is_live(const void *p) {
    if (!p) return 0;
    lock_instances();
    const int found = find_instance(p) < n_instances;
    unlock_instances();
    return found;
}


/* ------------------------------------------------------------------ */
/* Logging and state checks                                            */

static void vlog(Instance *c, CoreStatus status, int cat, const char *fmt, va_list ap) {
    if (!c->layer->log) return;
    if (cat != CAT_ERROR && !(c->logging_on && (c->categories & (1u << cat)))) return;
    char msg[1024];
    vsnprintf(msg, sizeof msg, fmt, ap);
    c->layer->log(c, status, CATEGORIES[cat], msg);
}

void core_log_calls(Instance *c, const char *fname) {
    if (c->layer->log && c->logging_on && (c->categories & (1u << CAT_CALLS)))
        c->layer->log(c, CORE_OK, CATEGORIES[CAT_CALLS], fname);
}

/* Logs why, enters the error state and returns CORE_ERROR. */
CoreStatus core_fail(Instance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, CORE_ERROR, CAT_ERROR, fmt, ap);
    va_end(ap);
    c->run.state = ST_ERROR;
    return CORE_ERROR;
}

const char *core_state_name(const Instance *c) {
    switch (c->run.state) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "InitializationMode";
    case ST_STEP_COMPLETE: return c->layer->step_state;
    case ST_STEP_FAILED: return "StepFailed";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return c->layer->reset_hint;
    }
    return "?";
}

#define REQUIRE(cond, ...) \
    do { if (!(cond)) return core_fail(c, __VA_ARGS__); } while (0)

/* ------------------------------------------------------------------ */
/* Life cycle                                                          */

static void set_value(ModelData *d, const VarInfo *v, double x) {
    char *p = (char *)d + v->offset;
    if (v->type == VT_REAL) *(double *)p = x;
    else *(int *)p = (int)x;
}

/* The variable table's compiled starts, then the instance's start_values.txt over them. */
static void set_start_values(const Instance *c, ModelData *d) {
    memset(d, 0, sizeof *d);
    for (int i = 0; i < N_VARIABLES; i++)
        if (!isnan(VARIABLES[i].start)) set_value(d, &VARIABLES[i], VARIABLES[i].start);
    for (int k = 0; k < c->n_start_file; k++)
        set_value(d, &VARIABLES[c->start_file[k].vr], c->start_file[k].value);
}

void core_reset(Instance *c) {
    memset(&c->run, 0, sizeof c->run);
    c->run.state = ST_INSTANTIATED;
    set_start_values(c, &c->run.data);
    c->logging_on = c->logging_on_at_start;
    c->categories = ~0u;
}

void core_init(Instance *c, const Layer *layer, const char *instance_name, int logging_on) {
    c->layer = layer;
    snprintf(c->instance_name, sizeof c->instance_name, "%s", instance_name ? instance_name : "?");
    c->logging_on_at_start = logging_on ? 1 : 0;
    core_reset(c);
}

void core_release_states(Instance *c) {
    for (size_t i = 0; i < c->cap_live; i++)   /* states left unfreed */
        if (c->live[i] && c->live[i] != DEAD_SLOT) free_snapshot(c, (Snapshot *)c->live[i]);
    if (c->live) c->layer->release(c, c->live);
    c->live = NULL;
    c->cap_live = c->n_live = c->n_dead = 0;
    if (c->start_file) c->layer->release(c, c->start_file);
    c->start_file = NULL;
    c->n_start_file = 0;
}

CoreStatus core_set_debug_logging(Instance *c, const char *fname, int on, size_t n, const char *const categories[]) {
    REQUIRE(n == 0 || categories, "%s: categories is NULL but nCategories = %zu", fname, n);
    unsigned mask = 0;
    for (size_t i = 0; i < n; i++) {
        REQUIRE(categories[i], "%s: categories[%zu] is NULL", fname, i);
        size_t k = 0;
        while (k < N_CATEGORIES && strcmp(categories[i], CATEGORIES[k]) != 0) k++;
        REQUIRE(k < N_CATEGORIES, "%s: unknown log category '%s' (known: "
                "logStatusError, logStatusWarning, logCalls)", fname, categories[i]);
        mask |= 1u << k;
    }
    c->logging_on = on ? 1 : 0;
    c->categories = n == 0 ? ~0u : mask;
    return CORE_OK;
}

CoreStatus core_setup(Instance *c, const char *fname, double start_time, int stop_defined, double stop_time) {
    REQUIRE(isfinite(start_time), "%s: startTime = %g must be finite", fname, start_time);
    if (stop_defined)
        REQUIRE(isfinite(stop_time) && stop_time >= start_time,
                "%s: stopTime = %g must be finite and >= startTime = %g", fname, stop_time, start_time);
    c->run.data.time = start_time;
    c->run.stop_defined = stop_defined ? 1 : 0;
    c->run.stop_time = stop_time;
    return CORE_OK;
}

CoreStatus core_exit_init(Instance *c, const char *fname) {
    char msg[512];
    if (model_validate(&c->run.data, msg, sizeof msg) != 0) return core_fail(c, "%s: %s", fname, msg);
    model_initialize(&c->run.data);
    for (int i = 0; i < N_VARIABLES; i++) {
        const VarInfo *v = &VARIABLES[i];
        if (v->causality == CA_OUTPUT && v->type == VT_REAL)
            REQUIRE(isfinite(*(const double *)((const char *)&c->run.data + v->offset)),
                    "%s: output '%s' is not finite at the initial state", fname, v->name);
    }
    c->run.state = ST_STEP_COMPLETE;
    return CORE_OK;
}

/* ------------------------------------------------------------------ */
/* Values                                                              */

static int is_time(const Instance *c, unsigned vr) {
    return c->layer->time_vr >= 0 && vr == (unsigned)c->layer->time_vr;
}

/* Checks that vr[i] exists and is of the called type. */
static CoreStatus check_vrs(Instance *c, const char *fname, const unsigned vr[], size_t nvr,
                            const void *values, VarType type) {
    if (nvr == 0) return CORE_OK;
    const char *const *tn = c->layer->type_names;
    REQUIRE(vr && values, "%s: vr and values must not be NULL when nvr = %zu", fname, nvr);
    for (size_t i = 0; i < nvr; i++) {
        if (type == VT_REAL && is_time(c, vr[i])) continue;
        REQUIRE(vr[i] < N_VARIABLES, "%s: value reference %u does not exist (this FMU has 0 .. %d%s)",
                fname, vr[i], N_VARIABLES - 1, c->layer->time_vr >= 0 ? ", and time" : "");
        const VarInfo *v = &VARIABLES[vr[i]];
        REQUIRE(v->type == type, "%s: value reference %u is '%s', a %s variable: use %sGet/Set%s",
                fname, vr[i], v->name, tn[v->type], c->layer->prefix, tn[v->type]);
    }
    return CORE_OK;
}

/* Whether variable vr may be set in the current state; logs why not. */
static CoreStatus check_settable(Instance *c, const char *fname, unsigned vr) {
    REQUIRE(!is_time(c, vr), "%s: 'time' is the independent variable and cannot be set", fname);
    const VarInfo *v = &VARIABLES[vr];
    REQUIRE(v->causality != CA_OUTPUT, "%s: '%s' is an output and cannot be set", fname, v->name);
    if (v->causality == CA_PARAMETER && v->variability == VA_FIXED)
        REQUIRE(c->run.state & (ST_INSTANTIATED | ST_INIT),
                "%s: '%s' is a fixed parameter: set it before %sExitInitializationMode "
                "(or call %sReset first)", fname, v->name, c->layer->prefix, c->layer->prefix);
    return CORE_OK;
}

static int in_range(const VarInfo *v, double x) { return !(x < v->min) && !(x > v->max); }

/* v's declared range as a message puts it, naming only the bounds that exist (NONE = no bound). */
static void range_text(const VarInfo *v, char *out, size_t len) {
    if (isnan(v->max))
        snprintf(out, len, ": it must be >= %g", v->min);
    else if (isnan(v->min))
        snprintf(out, len, ": it must be <= %g", v->max);
    else
        snprintf(out, len, " [%g, %g]", v->min, v->max);
}

/* Refuses x outside v's declared range. */
static CoreStatus check_range(Instance *c, const char *fname, const VarInfo *v, double x) {
    if (in_range(v, x)) return CORE_OK;
    char range[64];
    range_text(v, range, sizeof range);
    return core_fail(c, "%s: '%s' = %.17g is outside its range%s (%s)", fname, v->name, x, range,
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

static char *field(Instance *c, unsigned vr) { return (char *)&c->run.data + VARIABLES[vr].offset; }

/* Element i of an Integer (int) or Boolean (int, or the 1-byte FMI 3.0 bool) array. */
static int int_at(const void *values, size_t i, size_t width) {
    return width == 1 ? ((const unsigned char *)values)[i] != 0 : ((const int *)values)[i];
}

CoreStatus core_get(Instance *c, const char *fname, const unsigned vr[], size_t nvr, void *values,
                    VarType type, size_t width) {
    if (check_vrs(c, fname, vr, nvr, values, type) != CORE_OK) return CORE_ERROR;
    refresh_outputs(c);
    for (size_t i = 0; i < nvr; i++) {
        if (type == VT_REAL)
            ((double *)values)[i] = is_time(c, vr[i]) ? c->run.data.time : *(const double *)field(c, vr[i]);
        else if (width == 1)
            ((unsigned char *)values)[i] = *(const int *)field(c, vr[i]) != 0;
        else
            ((int *)values)[i] = *(const int *)field(c, vr[i]);
    }
    return CORE_OK;
}

/* All or nothing: every value is checked before any is written. */
CoreStatus core_set(Instance *c, const char *fname, const unsigned vr[], size_t nvr, const void *values,
                    VarType type, size_t width) {
    if (check_vrs(c, fname, vr, nvr, values, type) != CORE_OK) return CORE_ERROR;
    for (size_t i = 0; i < nvr; i++) {
        if (check_settable(c, fname, vr[i]) != CORE_OK) return CORE_ERROR;
        const VarInfo *v = &VARIABLES[vr[i]];
        if (type == VT_REAL) {
            const double x = ((const double *)values)[i];
            REQUIRE(isfinite(x), "%s: '%s' = %g is not a finite number", fname, v->name, x);
            if (check_range(c, fname, v, x) != CORE_OK) return CORE_ERROR;
        } else if (type == VT_INTEGER) {
            if (check_range(c, fname, v, (double)int_at(values, i, width)) != CORE_OK) return CORE_ERROR;
        }
    }
    int input = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (type == VT_REAL) *(double *)field(c, vr[i]) = ((const double *)values)[i];
        else if (type == VT_INTEGER) *(int *)field(c, vr[i]) = int_at(values, i, width);
        else *(int *)field(c, vr[i]) = int_at(values, i, width) ? 1 : 0;
        input |= VARIABLES[vr[i]].causality == CA_INPUT;
    }
    if (input && c->run.state == ST_STEP_COMPLETE) c->run.outputs_stale = 1;   /* outputs follow inputs */
    return CORE_OK;
}

CoreStatus core_no_such_type(Instance *c, const char *fname, const unsigned vr[], size_t nvr) {
    REQUIRE(nvr == 0, "%s: " MODEL_NAME " has no variables of this type (value reference %u)", fname,
            vr ? vr[0] : 0u);
    return CORE_OK;
}

/* ------------------------------------------------------------------ */
/* Start values from the resources folder                              */

/* An FMU whose resources hold START_FILE_NAME starts from the values it gives instead of the
 * variable table's: `sctm-cosim export-fmu --policy` writes one so that a tool that sets nothing
 * runs the trained policy.  The values are read once, when the instance is created, and kept in
 * it; every reset applies them again (set_start_values). */

#define START_LINE_MAX 1024   /* characters of a line, its newline not counted */

static void warn(Instance *c, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static void warn(Instance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, CORE_WARNING, CAT_WARNING, fmt, ap);
    va_end(ap);
}

static int hex_digit(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* Whether s starts with a URI scheme (RFC 3986: a letter, then letters, digits, + - ., then ':');
 * a single letter is a Windows drive (C:\dir), not a scheme. */
static int has_scheme(const char *s) {
    if (!isalpha((unsigned char)s[0])) return 0;
    size_t i = 1;
    while (isalnum((unsigned char)s[i]) || s[i] == '+' || s[i] == '-' || s[i] == '.') i++;
    return s[i] == ':' && i >= 2;
}

static int is_file_scheme(const char *s) {
    static const char file[] = "file:";
    for (size_t i = 0; i < sizeof file - 1; i++)
        if (tolower((unsigned char)s[i]) != file[i]) return 0;
    return 1;
}

/* The local path of a file: URI (file:///p, file://localhost/p, file:/p), its %XX escapes decoded,
 * written to out (room for strlen(uri) + 1 bytes); NULL, or why the URI names no local path. */
static const char *uri_path(const char *uri, char *out) {
    const char *p = uri + 5;   /* after "file:" */
    if (p[0] == '/' && p[1] == '/') {   /* an authority: empty or localhost */
        p += 2;
        const char *end = strchr(p, '/');
        const size_t host = end ? (size_t)(end - p) : strlen(p);
        if (host != 0 && !(host == 9 && strncmp(p, "localhost", 9) == 0))
            return "names another host (only a local folder is read)";
        p += host;
    }
    if (*p != '/') return "is not an absolute file: URI";
    size_t j = 0;
    for (; *p; p++) {
        if (*p != '%') {
            out[j++] = *p;
            continue;
        }
        const int hi = hex_digit(p[1]), lo = hi < 0 ? -1 : hex_digit(p[2]);
        if (lo < 0) return "has a '%' that is not followed by two hex digits";
        if (hi == 0 && lo == 0) return "has %00 (a NUL byte) in its path";
        out[j++] = (char)(hi * 16 + lo);
        p += 2;
    }
    out[j] = '\0';
#ifdef _WIN32
    if (out[0] == '/' && isalpha((unsigned char)out[1]) && out[2] == ':') memmove(out, out + 1, j);   /* /C:/dir */
#endif
    return NULL;
}

static char *trim(char *s) {
    while (isspace((unsigned char)*s)) s++;
    size_t n = strlen(s);
    while (n > 0 && isspace((unsigned char)s[n - 1])) s[--n] = '\0';
    return s;
}

/* A decimal (or C99 hexadecimal) number written with '.', whatever the process's locale. */
static int parse_real(const char *s, double *x) {
    char buf[128];
    const size_t n = strlen(s);
    if (n == 0 || n >= sizeof buf || strchr(s, ',')) return 0;
    memcpy(buf, s, n + 1);
    const char point = localeconv()->decimal_point[0];
    if (point && point != '.')
        for (char *q = buf; *q; q++)
            if (*q == '.') *q = point;
    char *end;
    *x = strtod(buf, &end);
    return end != buf && *end == '\0';
}

/* 1 and a whole number in x, 0 if s is none, -1 if it is one beyond a 32-bit integer. */
static int parse_integer(const char *s, double *x) {
    char *end;
    errno = 0;
    const long k = strtol(s, &end, 10);
    if (end == s || *end != '\0') return 0;
    if (errno == ERANGE || k < INT_MIN || k > INT_MAX) return -1;
    *x = (double)k;
    return 1;
}

typedef struct {
    Instance *c;
    const char *fname, *path;
    int line;
} StartFile;

static CoreStatus bad_line(const StartFile *sf, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* Refuses the file: the call, the file, the line, what is wrong and what to write instead. */
static CoreStatus bad_line(const StartFile *sf, const char *fmt, ...) {
    char why[768];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    return core_fail(sf->c, "%s: %s, line %d: %s", sf->fname, sf->path, sf->line, why);
}

/* One line: nothing (blank, a comment after '#'), or `name = value` for a parameter not set yet. */
static CoreStatus start_line(const StartFile *sf, char *text) {
    Instance *c = sf->c;
    if (sf->line == 1 && strncmp(text, "\xEF\xBB\xBF", 3) == 0) text += 3;   /* a UTF-8 byte order mark */
    char *hash = strchr(text, '#');
    if (hash) *hash = '\0';
    char *s = trim(text);
    if (!*s) return CORE_OK;
    char *eq = strchr(s, '=');
    if (!eq)
        return bad_line(sf, "'%s' is not `name = value`: write one parameter a line, e.g. Kp[1] = 25 "
                        "('#' starts a comment)", s);
    *eq = '\0';
    const char *name = trim(s), *value = trim(eq + 1);
    if (!*name) return bad_line(sf, "nothing before '=': write the parameter's name as modelDescription.xml has it");
    int vr = 0;
    while (vr < N_VARIABLES && strcmp(VARIABLES[vr].name, name) != 0) vr++;
    if (vr == N_VARIABLES)
        return bad_line(sf, "'%s' is not a variable of " MODEL_NAME ": use a parameter's name exactly as "
                        "modelDescription.xml spells it (e.g. Kp[1]), or remove the line", name);
    const VarInfo *v = &VARIABLES[vr];
    if (v->causality != CA_PARAMETER || (v->variability != VA_FIXED && v->variability != VA_TUNABLE))
        return bad_line(sf, "'%s' is %s, not a parameter: only parameters take a start value from this "
                        "file; remove the line (the importer sets inputs while it runs)", name,
                        v->causality == CA_INPUT ? "an input" : v->causality == CA_OUTPUT ? "an output"
                                                                                         : "not fixed or tunable");
    for (int k = 0; k < c->n_start_file; k++)
        if (c->start_file[k].vr == vr)
            return bad_line(sf, "'%s' is set on line %d already: give each parameter once", name,
                            c->start_file[k].line);
    double x = 0.0;
    if (v->type == VT_REAL) {
        if (!parse_real(value, &x))
            return bad_line(sf, "'%s' = '%s' is not a number: write a decimal number with '.', e.g. 0.25 "
                            "or 1e-3", name, value);
        if (!isfinite(x))
            return bad_line(sf, "'%s' = '%s' is not a finite number: write a finite decimal number", name, value);
    } else if (v->type == VT_INTEGER) {
        const int got = parse_integer(value, &x);
        if (got == 0)
            return bad_line(sf, "'%s' = '%s' is not an integer: write a whole number, e.g. 3", name, value);
        if (got < 0)
            return bad_line(sf, "'%s' = '%s' is out of range: it is beyond a 32-bit integer", name, value);
    } else {
        if (strcmp(value, "true") == 0 || strcmp(value, "1") == 0) x = 1.0;
        else if (strcmp(value, "false") == 0 || strcmp(value, "0") == 0) x = 0.0;
        else return bad_line(sf, "'%s' = '%s' is not a Boolean: write true or false", name, value);
    }
    if (!in_range(v, x)) {
        char range[64];
        range_text(v, range, sizeof range);
        return bad_line(sf, "'%s' = %s is out of range%s (%s): give a value in the range", name, value, range,
                        v->description);
    }
    StartValue *sv = &c->start_file[c->n_start_file++];   /* each parameter once: N_VARIABLES suffice */
    sv->vr = vr;
    sv->line = sf->line;
    sv->value = x;
    return CORE_OK;
}

static CoreStatus unreadable(const StartFile *sf, int err) {
    return core_fail(sf->c, "%s: %s cannot be read (%s): make it a readable text file, or remove it to "
                     "start from the compiled defaults", sf->fname, sf->path, strerror(err));
}

/* The file at path, line by line; a missing file (or folder) is no file. */
static CoreStatus read_start_lines(StartFile *sf) {
    errno = 0;
    FILE *f = fopen(sf->path, "rb");
    if (!f) return errno == ENOENT || errno == ENOTDIR ? CORE_OK : unreadable(sf, errno);
    sf->c->start_file = (StartValue *)sf->c->layer->alloc(sf->c, N_VARIABLES * sizeof(StartValue));
    if (!sf->c->start_file) {
        fclose(f);
        return core_fail(sf->c, "%s: out of memory", sf->fname);
    }
    char text[START_LINE_MAX + 1];
    size_t len = 0;
    CoreStatus st = CORE_OK;
    sf->line = 1;
    for (;;) {
        const int ch = getc(f);
        if (ch == EOF && ferror(f)) {
            st = unreadable(sf, errno ? errno : EIO);
            break;
        }
        if (ch == EOF || ch == '\n') {
            text[len] = '\0';
            st = start_line(sf, text);
            if (st != CORE_OK || ch == EOF) break;
            len = 0;
            sf->line++;
        } else if (ch == '\0') {
            st = bad_line(sf, "a NUL byte: the file is not text; write it as plain text, one `name = value` a line");
            break;
        } else if (len == START_LINE_MAX) {
            st = bad_line(sf, "longer than %d characters: write one `name = value` a line", START_LINE_MAX);
            break;
        } else {
            text[len++] = (char)ch;
        }
    }
    fclose(f);
    return st;
}

/* The file in the resources folder that location names (see core_read_start_file). */
static CoreStatus read_start_file(Instance *c, const char *fname, const char *location, int is_uri) {
    if (!location || !*location) return CORE_OK;
    const size_t n = strlen(location);
    char *path = (char *)c->layer->alloc(c, n + sizeof START_FILE_NAME + 2);
    if (!path) return core_fail(c, "%s: out of memory", fname);
    CoreStatus st = CORE_OK;
    const char *why = NULL;
    if (is_uri && has_scheme(location) && !is_file_scheme(location)) {
        warn(c, "%s: fmuResourceLocation '%s' is not a file: URI; " START_FILE_NAME " (if any) is not read "
             "and the FMU starts from its compiled defaults", fname, location);
        c->layer->release(c, path);
        return CORE_OK;
    }
    if (is_uri && has_scheme(location)) why = uri_path(location, path);
    else memcpy(path, location, n + 1);   /* FMI 3.0's path, or a path given for a URI */
    if (why) {
        st = core_fail(c, "%s: fmuResourceLocation '%s' %s: pass the FMU's resources folder as a file: "
                       "URI, e.g. file:///tmp/fmu/resources", fname, location, why);
    } else {
        size_t k = strlen(path);
        if (k > 0 && path[k - 1] != '/' && path[k - 1] != '\\') path[k++] = '/';
        memcpy(path + k, START_FILE_NAME, sizeof START_FILE_NAME);
        StartFile sf = {c, fname, path, 0};
        st = read_start_lines(&sf);
    }
    c->layer->release(c, path);
    return st;
}

CoreStatus core_read_start_file(Instance *c, const char *fname, const char *location, int is_uri) {
    c->start_file = NULL;
    c->n_start_file = 0;
    const CoreStatus st = read_start_file(c, fname, location, is_uri);
    if (st != CORE_OK && c->start_file) {   /* the caller frees the instance: nothing of it is kept */
        c->layer->release(c, c->start_file);
        c->start_file = NULL;
        c->n_start_file = 0;
    }
    core_reset(c);   /* the instance's values are the file's from now on */
    return st;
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
static Snapshot *as_snapshot(const Instance *c, const void *s) {
    if (!s || !c->cap_live) return NULL;
    const size_t i = live_slot(c, s);
    return c->live[i] == s && header_ok((const Snapshot *)s) ? (Snapshot *)(uintptr_t)s : NULL;
}

/* Room for one more live state: the table at most half full, counting removed slots. */
static int reserve_live(Instance *c) {
    if (2 * (c->n_live + c->n_dead + 1) <= c->cap_live) return 1;
    size_t cap = c->cap_live ? c->cap_live : 16;
    while (2 * (c->n_live + 1) > cap / 2) cap *= 2;   /* rebuilt at most half full: room to grow */
    void **old = c->live;
    const size_t old_cap = c->cap_live;
    void **grown = (void **)c->layer->alloc(c, cap * sizeof(void *));
    if (!grown) return 0;
    c->live = grown;
    c->cap_live = cap;
    c->n_dead = 0;
    for (size_t i = 0; i < old_cap; i++)
        if (old[i] && old[i] != DEAD_SLOT) c->live[live_slot(c, old[i])] = old[i];
    if (old) c->layer->release(c, old);
    return 1;
}

static Snapshot *new_snapshot(Instance *c) {
    if (!reserve_live(c)) return NULL;
    Snapshot *s = (Snapshot *)c->layer->alloc(c, sizeof(Snapshot));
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
    c->layer->release(c, s);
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

/* Where a Get or Deserialize call writes: the live state *FMUstate names, or a new one where it
 * is NULL; NULL (the reason logged) if it names something else or memory is out. */
static Snapshot *state_slot(Instance *c, const char *fname, void *given) {
    if (given) {
        Snapshot *s = as_snapshot(c, given);
        if (!s) core_fail(c, "%s: *FMUstate is neither NULL nor a live state of this instance", fname);
        return s;
    }
    Snapshot *s = new_snapshot(c);
    if (!s) core_fail(c, "%s: out of memory", fname);
    return s;
}

CoreStatus core_get_state(Instance *c, const char *fname, void **state) {
    REQUIRE(state, "%s: FMUstate must not be NULL", fname);
    Snapshot *s = state_slot(c, fname, *state);
    if (!s) return CORE_ERROR;
    fill_snapshot(s, &c->run);
    *state = s;
    return CORE_OK;
}

CoreStatus core_set_state(Instance *c, const char *fname, const void *state) {
    const Snapshot *s = as_snapshot(c, state);
    REQUIRE(s, "%s: not a state of this instance (NULL, freed, or from another instance)", fname);
    c->run = s->run;
    return CORE_OK;
}

CoreStatus core_free_state(Instance *c, const char *fname, void **state) {
    REQUIRE(state, "%s: FMUstate must not be NULL", fname);
    if (!*state) return CORE_OK;
    Snapshot *s = as_snapshot(c, *state);
    REQUIRE(s, "%s: not a state of this instance (already freed?)", fname);
    free_snapshot(c, s);
    *state = NULL;
    return CORE_OK;
}

CoreStatus core_state_size(Instance *c, const char *fname, const void *state, size_t *size) {
    REQUIRE(size, "%s: size must not be NULL", fname);
    REQUIRE(as_snapshot(c, state), "%s: not a state of this instance", fname);
    *size = sizeof(Snapshot);
    return CORE_OK;
}

CoreStatus core_serialize(Instance *c, const char *fname, const void *state, unsigned char *bytes, size_t size) {
    const Snapshot *s = as_snapshot(c, state);
    REQUIRE(s, "%s: not a state of this instance", fname);
    REQUIRE(bytes, "%s: serializedState must not be NULL", fname);
    REQUIRE(size >= sizeof(Snapshot), "%s: buffer of %zu bytes is too small (need %zu, "
            "see %sSerializedFMUstateSize)", fname, size, sizeof(Snapshot), c->layer->prefix);
    memcpy(bytes, s, sizeof(Snapshot));
    return CORE_OK;
}

CoreStatus core_deserialize(Instance *c, const char *fname, const unsigned char *bytes, size_t size,
                            void **state) {
    REQUIRE(bytes && state, "%s: serializedState and FMUstate must not be NULL", fname);
    REQUIRE(size == sizeof(Snapshot), "%s: %zu bytes is not a serialised state of "
            MODEL_NAME " (expected %zu)", fname, size, sizeof(Snapshot));
    Snapshot tmp;
    memcpy(&tmp, bytes, sizeof tmp);
    REQUIRE(header_ok(&tmp), "%s: the bytes are not a state of this " MODEL_NAME
            " build (wrong magic, version or GUID)", fname);
    REQUIRE(tmp.checksum == snapshot_checksum(&tmp), "%s: the serialised state is "
            "damaged (checksum mismatch): serialise it again from a live state", fname);
    char why[256];
    REQUIRE(check_run(&tmp.run, why, sizeof why) == 0, "%s: the serialised state is corrupt: %s", fname, why);
    Snapshot *s = state_slot(c, fname, *state);
    if (!s) return CORE_ERROR;
    memcpy(s, &tmp, sizeof tmp);
    *state = s;
    return CORE_OK;
}

/* ------------------------------------------------------------------ */
/* The step                                                            */

CoreStatus core_do_step(Instance *c, const char *fname, double t, double h) {
    ModelData *d = &c->run.data;
    REQUIRE(isfinite(h) && h > 0.0, "%s: communicationStepSize = %g must be finite and > 0", fname, h);
    REQUIRE(isfinite(t) && fabs(t - d->time) <= PPR_TIME_EPS * fmax(1.0, fabs(t)),
            "%s: currentCommunicationPoint = %.17g, but the FMU is at t = %.17g", fname, t, d->time);
    REQUIRE(t + h > t, "%s: t + h == t in floating point (t = %.17g, h = %g): the step is below the "
            "resolution of the time and would do nothing; take a larger step", fname, t, h);
    REQUIRE(!c->run.stop_defined || t + h <= c->run.stop_time + PPR_TIME_EPS * fmax(1.0, fabs(t)),
            "%s: t + h = %.17g is past the stopTime %.17g given to %s", fname, t + h, c->run.stop_time,
            c->layer->setup_call);
    char msg[512];
    c->run.outputs_stale = 1;
    if (model_do_step(d, t + h, msg, sizeof msg) != 0) return core_fail(c, "%s: %s", fname, msg);
    return CORE_OK;
}
