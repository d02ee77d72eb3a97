/* The FMI 3.0 Co-Simulation interface, beside the FMI 2.0 one and on the same core
 * (fmi_core.h): the same state machine, checks, values, FMU states and step, so the two
 * versions of a model compute bit for bit the same.  No event mode, clocks, arrays or Model
 * Exchange: those functions exist (an importer may load every symbol) and refuse with the
 * reason.  The independent variable `time` has the value reference after the table's rows. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmi_core.h"

typedef struct {
    Instance core;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Fmi3Instance;

#define ST3(x) ((fmi3Status)(x))
#define BEGIN(fname, allowed) CORE_BEGIN(instance, fname, allowed, ST3)

static void log_fmi3(const Instance *c, CoreStatus status, const char *category, const char *message) {
    const Fmi3Instance *f = (const Fmi3Instance *)c;
    if (f->log) f->log(f->env, (fmi3Status)status, category, message);
}

static void *alloc_fmi3(const Instance *c, size_t size) {
    (void)c;
    return calloc(1, size);
}

static void release_fmi3(const Instance *c, void *p) {
    (void)c;
    free(p);
}

static const Layer FMI3 = {
    "fmi3", {"Float64", "Int32", "Boolean"}, "fmi3EnterInitializationMode",
    "Error (call fmi3Reset or fmi3SetFMUState to recover)", "StepMode", N_VARIABLES, log_fmi3, alloc_fmi3,
    release_fmi3,
};

/* Every variable is a scalar: one value per value reference. */
#define SCALARS(fname)                                                                        \
    if (nValues != nValueReferences)                                                          \
    return ST3(core_fail(c, "%s: nValues = %zu but nValueReferences = %zu (every variable of " \
                         MODEL_NAME " is a scalar)", fname, nValues, nValueReferences))

/* ------------------------------------------------------------------ */
/* Inquiry, creation and destruction                                   */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN("fmi3SetDebugLogging", ST_ANY);
    return ST3(core_set_debug_logging(c, "fmi3SetDebugLogging", loggingOn, nCategories, categories));
}

/* Logs why an instance is not created (nobody else can be told). */
static fmi3Instance refuse_instance(fmi3String name, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                    const char *why) {
    Fmi3Instance probe;
    memset(&probe, 0, sizeof probe);
    probe.env = env;
    probe.log = log;
    core_init(&probe.core, &FMI3, name, 0);
    core_fail(&probe.core, "%s", why);
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;   /* providesIntermediateUpdate = false: never called */
    char why[512];
    if (!instanceName || !*instanceName)
        return refuse_instance(instanceName, instanceEnvironment, logMessage,
                               "fmi3InstantiateCoSimulation: instanceName must be a non-empty string");
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        snprintf(why, sizeof why, "fmi3InstantiateCoSimulation: instantiationToken '%s' does not match this "
                 "binary's " MODEL_GUID " (the modelDescription.xml and the binary come from different builds)",
                 instantiationToken ? instantiationToken : "(null)");
        return refuse_instance(instanceName, instanceEnvironment, logMessage, why);
    }
    if (eventModeUsed)
        return refuse_instance(instanceName, instanceEnvironment, logMessage,
                               "fmi3InstantiateCoSimulation: " MODEL_NAME " has no event mode "
                               "(hasEventMode = false): pass eventModeUsed = false");
    if (nRequiredIntermediateVariables != 0)
        return refuse_instance(instanceName, instanceEnvironment, logMessage,
                               "fmi3InstantiateCoSimulation: " MODEL_NAME " provides no intermediate "
                               "update: pass nRequiredIntermediateVariables = 0");
    Fmi3Instance *f = (Fmi3Instance *)calloc(1, sizeof *f);
    if (f) {
        f->env = instanceEnvironment;
        f->log = logMessage;
        core_init(&f->core, &FMI3, instanceName, loggingOn);
        /* resources/start_values.txt, if the FMU has one: its parameters' start values (or a refusal) */
        if (core_read_start_file(&f->core, "fmi3InstantiateCoSimulation", resourcePath, 0) != CORE_OK) {
            free(f);
            return NULL;
        }
    }
    if (!f || !core_register(&f->core)) {
        free(f);
        return refuse_instance(instanceName, instanceEnvironment, logMessage,
                               "fmi3InstantiateCoSimulation: out of memory");
    }
    return f;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    return refuse_instance(instanceName, instanceEnvironment, logMessage,
                           "fmi3InstantiateModelExchange: " MODEL_NAME " supports Co-Simulation only");
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    return refuse_instance(instanceName, instanceEnvironment, logMessage,
                           "fmi3InstantiateScheduledExecution: " MODEL_NAME " supports Co-Simulation only");
}

/* A pointer that is not a live instance is ignored: fmi3FreeInstance has no status. */
void fmi3FreeInstance(fmi3Instance instance) {
    if (!core_unregister(instance)) return;
    Fmi3Instance *f = (Fmi3Instance *)instance;
    core_log_calls(&f->core, "fmi3FreeInstance");
    core_release_states(&f->core);
    free(f);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN("fmi3EnterInitializationMode", ST_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;   /* fixed-step RK4: the step is the parameter step_size */
    if (core_setup(c, "fmi3EnterInitializationMode", startTime, stopTimeDefined, stopTime) != CORE_OK)
        return fmi3Error;
    c->run.state = ST_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN("fmi3ExitInitializationMode", ST_INIT);
    return ST3(core_exit_init(c, "fmi3ExitInitializationMode"));
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN("fmi3Terminate", ST_STEP_COMPLETE | ST_STEP_FAILED);
    c->run.state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN("fmi3Reset", ST_ANY);
    core_reset(c);
    return fmi3OK;
}

/* ------------------------------------------------------------------ */
/* Values: Float64, Int32 and Boolean scalars                          */

/* Get and Set of a type this FMU has (T, the core's VarType VT): scalars only, as the core does
 * them for FMI 2.0; the width of T tells the core an int from the 1-byte fmi3Boolean. */
#define SCALAR_TYPE(T, VT)                                                                           \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                          size_t nValueReferences, fmi3##T values[], size_t nValues) {               \
        BEGIN("fmi3Get" #T, ST_GET);                                                                 \
        SCALARS("fmi3Get" #T);                                                                       \
        return ST3(core_get(c, "fmi3Get" #T, valueReferences, nValueReferences, values, VT, sizeof *values)); \
    }                                                                                                \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                          size_t nValueReferences, const fmi3##T values[], size_t nValues) {         \
        BEGIN("fmi3Set" #T, ST_SET);                                                                 \
        SCALARS("fmi3Set" #T);                                                                       \
        return ST3(core_set(c, "fmi3Set" #T, valueReferences, nValueReferences, values, VT, sizeof *values)); \
    }
SCALAR_TYPE(Float64, VT_REAL)
SCALAR_TYPE(Int32, VT_INTEGER)
SCALAR_TYPE(Boolean, VT_BOOLEAN)

/* The types this FMU has no variable of: an empty call is valid, any value reference is not. */
#define NO_SUCH_TYPE(T)                                                                              \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                          size_t nValueReferences, fmi3##T values[], size_t nValues) {               \
        BEGIN("fmi3Get" #T, ST_GET);                                                                 \
        (void)values; (void)nValues;                                                                 \
        return ST3(core_no_such_type(c, "fmi3Get" #T, valueReferences, nValueReferences));           \
    }                                                                                                \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                          size_t nValueReferences, const fmi3##T values[], size_t nValues) {         \
        BEGIN("fmi3Set" #T, ST_SET);                                                                 \
        (void)values; (void)nValues;                                                                 \
        return ST3(core_no_such_type(c, "fmi3Set" #T, valueReferences, nValueReferences));           \
    }
NO_SUCH_TYPE(Float32)
NO_SUCH_TYPE(Int8)
NO_SUCH_TYPE(UInt8)
NO_SUCH_TYPE(Int16)
NO_SUCH_TYPE(UInt16)
NO_SUCH_TYPE(UInt32)
NO_SUCH_TYPE(Int64)
NO_SUCH_TYPE(UInt64)
NO_SUCH_TYPE(String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    BEGIN("fmi3GetBinary", ST_GET);
    (void)valueSizes; (void)values; (void)nValues;
    return ST3(core_no_such_type(c, "fmi3GetBinary", valueReferences, nValueReferences));
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues) {
    BEGIN("fmi3SetBinary", ST_SET);
    (void)valueSizes; (void)values; (void)nValues;
    return ST3(core_no_such_type(c, "fmi3SetBinary", valueReferences, nValueReferences));
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    BEGIN("fmi3GetClock", ST_GET);
    (void)values;
    return ST3(core_no_such_type(c, "fmi3GetClock", valueReferences, nValueReferences));
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    BEGIN("fmi3SetClock", ST_SET);
    (void)values;
    return ST3(core_no_such_type(c, "fmi3SetClock", valueReferences, nValueReferences));
}

/* ------------------------------------------------------------------ */
/* FMU state: the same bytes as the FMI 2.0 binary's                   */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3GetFMUState", ST_ANY);
    return ST3(core_get_state(c, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN("fmi3SetFMUState", ST_ANY);
    return ST3(core_set_state(c, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3FreeFMUState", ST_ANY);
    return ST3(core_free_state(c, "fmi3FreeFMUState", FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN("fmi3SerializedFMUStateSize", ST_ANY);
    return ST3(core_state_size(c, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    BEGIN("fmi3SerializeFMUState", ST_ANY);
    return ST3(core_serialize(c, "fmi3SerializeFMUState", FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    BEGIN("fmi3DeserializeFMUState", ST_ANY);
    return ST3(core_deserialize(c, "fmi3DeserializeFMUState", serializedState, size, FMUState));
}

/* ------------------------------------------------------------------ */
/* Co-Simulation                                                       */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    BEGIN("fmi3DoStep", ST_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return ST3(core_fail(c, "fmi3DoStep: eventHandlingNeeded, terminateSimulation, earlyReturn and "
                             "lastSuccessfulTime must not be NULL"));
    const CoreStatus s = core_do_step(c, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = c->run.data.time;
    return ST3(s);
}

/* A function of a feature this FMU does not have: refused with the reason. */
#define REFUSE(fname, allowed, why)                   \
    BEGIN(fname, allowed);                            \
    return ST3(core_fail(c, "%s: %s", fname, why))

#define NO_EVENTS "not available: " MODEL_NAME " has no event mode (hasEventMode = false)"
#define NO_ME "not available: " MODEL_NAME " supports Co-Simulation only"
#define NO_CLOCKS "not available: " MODEL_NAME " has no clocks"

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { REFUSE("fmi3EnterEventMode", ST_ANY, NO_EVENTS); }
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    REFUSE("fmi3EnterStepMode", ST_ANY, "not needed: without event mode the FMU is in Step Mode after "
           "fmi3ExitInitializationMode");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    REFUSE("fmi3EvaluateDiscreteStates", ST_ANY, NO_EVENTS);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    REFUSE("fmi3UpdateDiscreteStates", ST_ANY, NO_EVENTS);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    REFUSE("fmi3EnterConfigurationMode", ST_ANY, "not available: " MODEL_NAME " has no structural parameters");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    REFUSE("fmi3ExitConfigurationMode", ST_ANY, "not available: " MODEL_NAME " has no structural parameters");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    REFUSE("fmi3GetNumberOfVariableDependencies", ST_ANY,
           "not provided (providesPerElementDependencies = false; the dependencies are in modelDescription.xml)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    REFUSE("fmi3GetVariableDependencies", ST_ANY,
           "not provided (providesPerElementDependencies = false; the dependencies are in modelDescription.xml)");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    REFUSE("fmi3GetDirectionalDerivative", ST_ANY, "not provided (providesDirectionalDerivatives = false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    REFUSE("fmi3GetAdjointDerivative", ST_ANY, "not provided (providesAdjointDerivatives = false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    REFUSE("fmi3GetOutputDerivatives", ST_ANY, "not provided (maxOutputDerivativeOrder = 0)");
}

/* Clocks */
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    REFUSE("fmi3GetIntervalDecimal", ST_ANY, NO_CLOCKS);
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    REFUSE("fmi3GetIntervalFraction", ST_ANY, NO_CLOCKS);
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    REFUSE("fmi3GetShiftDecimal", ST_ANY, NO_CLOCKS);
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    REFUSE("fmi3GetShiftFraction", ST_ANY, NO_CLOCKS);
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    REFUSE("fmi3SetIntervalDecimal", ST_ANY, NO_CLOCKS);
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    REFUSE("fmi3SetIntervalFraction", ST_ANY, NO_CLOCKS);
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    REFUSE("fmi3SetShiftDecimal", ST_ANY, NO_CLOCKS);
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    REFUSE("fmi3SetShiftFraction", ST_ANY, NO_CLOCKS);
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    REFUSE("fmi3ActivateModelPartition", ST_ANY, NO_CLOCKS);
}

/* Model Exchange */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { REFUSE("fmi3EnterContinuousTimeMode", ST_ANY, NO_ME); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    REFUSE("fmi3CompletedIntegratorStep", ST_ANY, NO_ME);
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    REFUSE("fmi3SetTime", ST_ANY, NO_ME);
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    REFUSE("fmi3SetContinuousStates", ST_ANY, NO_ME);
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    REFUSE("fmi3GetContinuousStateDerivatives", ST_ANY, NO_ME);
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    REFUSE("fmi3GetEventIndicators", ST_ANY, NO_ME);
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    REFUSE("fmi3GetContinuousStates", ST_ANY, NO_ME);
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    REFUSE("fmi3GetNominalsOfContinuousStates", ST_ANY, NO_ME);
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    REFUSE("fmi3GetNumberOfEventIndicators", ST_ANY, NO_ME);
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    REFUSE("fmi3GetNumberOfContinuousStates", ST_ANY, NO_ME);
}
