/* The FMI 2.0 Co-Simulation interface: each function translates its signature, the
 * callbacks and the names into the shared core (fmi_core.h), which checks the calling
 * sequence and every argument and logs why it refuses. */
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi_core.h"

/* An instance as fmi2Instantiate allocates it: the core's fields first, then the callbacks. */
typedef struct {
    Instance core;
    fmi2CallbackFunctions cb;
} Fmi2Instance;

#define ST2(x) ((fmi2Status)(x))
#define BEGIN(fname, allowed) CORE_BEGIN(comp, fname, allowed, ST2)

/* The logger takes its message as a format: '%' is escaped. */
static void log_fmi2(const Instance *c, CoreStatus status, const char *category, const char *message) {
    const Fmi2Instance *f = (const Fmi2Instance *)c;
    if (!f->cb.logger) return;
    char msg[2048];
    size_t j = 0;
    for (size_t i = 0; message[i] && j + 2 < sizeof msg; i++) {
        msg[j++] = message[i];
        if (message[i] == '%') msg[j++] = '%';
    }
    msg[j] = '\0';
    f->cb.logger(f->cb.componentEnvironment, c->instance_name, (fmi2Status)status, category, msg);
}

static void *alloc_fmi2(const Instance *c, size_t size) {
    return ((const Fmi2Instance *)c)->cb.allocateMemory(1, size);
}

static void release_fmi2(const Instance *c, void *p) { ((const Fmi2Instance *)c)->cb.freeMemory(p); }

static const Layer FMI2 = {
    "fmi2", {"Real", "Integer", "Boolean"}, "fmi2SetupExperiment",
    "Error (call fmi2Reset or fmi2SetFMUstate to recover)", "StepComplete", -1, log_fmi2, alloc_fmi2,
    release_fmi2,
};

/* ------------------------------------------------------------------ */
/* Inquiry, creation and destruction                                   */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", ST_ANY);
    return ST2(core_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn, nCategories, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    Fmi2Instance probe;   /* for logging before the instance exists */
    memset(&probe, 0, sizeof probe);
    probe.cb = *functions;
    core_init(&probe.core, &FMI2, instanceName, loggingOn);
    Instance *p = &probe.core;
    if (!instanceName || !*instanceName) {
        core_fail(p, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        core_fail(p, "fmi2Instantiate: " MODEL_NAME " supports Co-Simulation only (fmuType = %d)", (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        core_fail(p, "fmi2Instantiate: GUID '%s' does not match this binary's " MODEL_GUID
                  " (the modelDescription.xml and the binary come from different builds)",
                  fmuGUID ? fmuGUID : "(null)");
        return NULL;
    }
    Fmi2Instance *c = (Fmi2Instance *)functions->allocateMemory(1, sizeof(Fmi2Instance));
    if (!c) {
        core_fail(p, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(c, &probe, sizeof probe);
    /* resources/start_values.txt, if the FMU has one: its parameters' start values (or a refusal) */
    if (core_read_start_file(&c->core, "fmi2Instantiate", fmuResourceLocation, 1) != CORE_OK) {
        functions->freeMemory(c);
        return NULL;
    }
    if (!core_register(&c->core)) {
        functions->freeMemory(c);
        core_fail(p, "fmi2Instantiate: out of memory");
        return NULL;
    }
    return c;
}

/* A pointer that is not a live instance is ignored (a second free, NULL, a foreign
 * pointer): fmi2FreeInstance has no status to refuse with. */
void fmi2FreeInstance(fmi2Component comp) {
    if (!core_unregister(comp)) return;
    Fmi2Instance *c = (Fmi2Instance *)comp;
    core_log_calls(&c->core, "fmi2FreeInstance");
    core_release_states(&c->core);
    c->cb.freeMemory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment", ST_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;   /* fixed-step RK4: the step is the parameter step_size */
    return ST2(core_setup(c, "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    BEGIN("fmi2EnterInitializationMode", ST_INSTANTIATED);
    c->run.state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    BEGIN("fmi2ExitInitializationMode", ST_INIT);
    return ST2(core_exit_init(c, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    BEGIN("fmi2Terminate", ST_STEP_COMPLETE | ST_STEP_FAILED);
    c->run.state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    BEGIN("fmi2Reset", ST_ANY);
    core_reset(c);
    return fmi2OK;
}

/* ------------------------------------------------------------------ */
/* Getting and setting values                                          */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN("fmi2GetReal", ST_GET);
    return ST2(core_get(c, "fmi2GetReal", vr, nvr, value, VT_REAL, sizeof *value));
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    BEGIN("fmi2GetInteger", ST_GET);
    return ST2(core_get(c, "fmi2GetInteger", vr, nvr, value, VT_INTEGER, sizeof *value));
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", ST_GET);
    return ST2(core_get(c, "fmi2GetBoolean", vr, nvr, value, VT_BOOLEAN, sizeof *value));
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    BEGIN("fmi2GetString", ST_GET);
    (void)value;
    return ST2(core_no_such_type(c, "fmi2GetString", vr, nvr));
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN("fmi2SetReal", ST_SET);
    return ST2(core_set(c, "fmi2SetReal", vr, nvr, value, VT_REAL, sizeof *value));
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", ST_SET);
    return ST2(core_set(c, "fmi2SetInteger", vr, nvr, value, VT_INTEGER, sizeof *value));
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", ST_SET);
    return ST2(core_set(c, "fmi2SetBoolean", vr, nvr, value, VT_BOOLEAN, sizeof *value));
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    BEGIN("fmi2SetString", ST_SET);
    (void)value;
    return ST2(core_no_such_type(c, "fmi2SetString", vr, nvr));
}

/* ------------------------------------------------------------------ */
/* FMU state                                                           */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2GetFMUstate", ST_ANY);
    return ST2(core_get_state(c, "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    BEGIN("fmi2SetFMUstate", ST_ANY);
    return ST2(core_set_state(c, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2FreeFMUstate", ST_ANY);
    return ST2(core_free_state(c, "fmi2FreeFMUstate", FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", ST_ANY);
    return ST2(core_state_size(c, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    BEGIN("fmi2SerializeFMUstate", ST_ANY);
    return ST2(core_serialize(c, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    BEGIN("fmi2DeSerializeFMUstate", ST_ANY);
    return ST2(core_deserialize(c, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                                FMUstate));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    BEGIN("fmi2GetDirectionalDerivative", ST_ANY);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return ST2(core_fail(c, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative = false)"));
}

/* ------------------------------------------------------------------ */
/* Co-Simulation                                                       */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN("fmi2SetRealInputDerivatives", ST_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    return ST2(core_fail(c, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false)"));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN("fmi2GetRealOutputDerivatives", ST_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    return ST2(core_fail(c, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)"));
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN("fmi2DoStep", ST_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    return ST2(core_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    BEGIN("fmi2CancelStep", ST_ANY);
    return ST2(core_fail(c, "fmi2CancelStep: fmi2DoStep always completes synchronously; there is nothing to cancel"));
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN("fmi2GetStatus", ST_GET);
    (void)s; (void)value;
    return fmi2Discard;   /* no asynchronous doStep, so no pending status */
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", ST_GET);
    if (!value) return ST2(core_fail(c, "fmi2GetRealStatus: value must not be NULL"));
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
    if (!value) return ST2(core_fail(c, "fmi2GetBooleanStatus: value must not be NULL"));
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;   /* the model never asks to stop */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    BEGIN("fmi2GetStringStatus", ST_GET);
    (void)s; (void)value;
    return fmi2Discard;
}
