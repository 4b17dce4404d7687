/* The FMI 3.0 co-simulation functions of every C model: checks at the boundary, then instance.c.
 * The FMI 3.0 standard (Modelica Association, 2022) gives the functions, their states and statuses.  Co-simulation
 * only: no model exchange, no scheduled execution, no event mode, no early return, no clocks. */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "instance.h"

#define ANY_MODE (MODE(MODEL_INSTANTIATED) | MODE(MODEL_INITIALIZATION) | MODE(MODEL_STEPPING) | \
                  MODE(MODEL_TERMINATED) | MODE(MODEL_FAILED))
#define SETTABLE (MODE(MODEL_INSTANTIATED) | MODE(MODEL_INITIALIZATION) | MODE(MODEL_STEPPING))

typedef struct {
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
} Fmi3Logger;

static void host_log(void *env, const char *instance_name, int status, const char *category, const char *message) {
    const Fmi3Logger *host = (const Fmi3Logger *)env;
    (void)instance_name;
    if (host->log != NULL) host->log(host->env, (fmi3Status)status, category, message);
}

typedef struct {
    ModelInstance *m;
    Fmi3Logger logger;
} Fmi3Instance;

static ModelInstance *instance(fmi3Instance c, const char *function, unsigned allowed) {
    Fmi3Instance *fi = (Fmi3Instance *)c;
    if (fi == NULL || fi->m == NULL) return NULL;
    if (instance_refuses(fi->m, function, allowed)) return NULL;
    return fi->m;
}

#define INSTANCE(function, allowed) \
    ModelInstance *m = instance(c, function, allowed); \
    if (m == NULL) return fmi3Error

static fmi3Status unsupported(fmi3Instance c, const char *function, const char *why) {
    INSTANCE(function, ANY_MODE);
    return (fmi3Status)model_error(m, "%s: %s", function, why);
}

#define NO_CLOCKS "this FMU has no clocks"
#define CO_SIMULATION_ONLY "this FMU is for co-simulation only"

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    INSTANCE("fmi3SetDebugLogging", ANY_MODE);
    (void)nCategories;
    (void)categories;
    m->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

static void refuse_instantiation(fmi3String name, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                 const char *message) {
    (void)name;
    if (log != NULL) log(env, fmi3Error, "logStatusError", message);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    refuse_instantiation(instanceName, instanceEnvironment, logMessage,
                         "fmi3InstantiateModelExchange: " CO_SIMULATION_ONLY);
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
    Fmi3Instance *fi;
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {  /* (early return allowed is harmless: this FMU never returns early) */
        refuse_instantiation(instanceName, instanceEnvironment, logMessage,
                             "fmi3InstantiateCoSimulation: eventModeUsed: this FMU has no event mode (hasEventMode=false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        refuse_instantiation(instanceName, instanceEnvironment, logMessage,
                             "fmi3InstantiateCoSimulation: this FMU offers no intermediate variables");
        return NULL;
    }
    fi = (Fmi3Instance *)calloc(1, sizeof *fi);
    if (fi == NULL) return NULL;
    fi->logger.log = logMessage;
    fi->logger.env = instanceEnvironment;
    fi->m = instance_new("fmi3InstantiateCoSimulation", instanceName, instantiationToken, resourcePath, host_log,
                         &fi->logger, loggingOn ? 1 : 0);
    if (fi->m == NULL) {
        free(fi);
        return NULL;
    }
    return fi;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    refuse_instantiation(instanceName, instanceEnvironment, logMessage,
                         "fmi3InstantiateScheduledExecution: " CO_SIMULATION_ONLY);
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    Fmi3Instance *fi = (Fmi3Instance *)c;
    if (fi == NULL) return;
    instance_free(fi->m);
    free(fi);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmi3Status status;
    INSTANCE("fmi3EnterInitializationMode", MODE(MODEL_INSTANTIATED));
    (void)toleranceDefined;
    (void)tolerance;
    if (stopTimeDefined && stopTime < startTime) {
        return (fmi3Status)model_error(m, "fmi3EnterInitializationMode: the stop time %g is before the start time %g",
                                       stopTime, startTime);
    }
    status = (fmi3Status)instance_setup(m, startTime);
    if (status > fmi3Warning) return status;
    return (fmi3Status)instance_enter_initialization(m);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    INSTANCE("fmi3ExitInitializationMode", MODE(MODEL_INITIALIZATION));
    return (fmi3Status)instance_exit_initialization(m);
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) { return unsupported(c, "fmi3EnterEventMode", "this FMU has no event mode"); }

fmi3Status fmi3Terminate(fmi3Instance c) {
    INSTANCE("fmi3Terminate", MODE(MODEL_STEPPING) | MODE(MODEL_FAILED) | MODE(MODEL_INITIALIZATION));
    return (fmi3Status)instance_terminate(m);
}

fmi3Status fmi3Reset(fmi3Instance c) {
    INSTANCE("fmi3Reset", ANY_MODE);
    return (fmi3Status)instance_reset(m);
}

/* --- values: the types this FMU has move; the others are refused by type (no variable of theirs) ------------- */
#define GETTER(fmi_type, name, host) \
    fmi3Status fmi3Get##name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi_type values[], \
                             size_t nValues) { \
        INSTANCE("fmi3Get" #name, ANY_MODE); \
        return (fmi3Status)instance_get(m, "fmi3Get" #name, vr, nvr, host, (void *)values, nValues); \
    }
#define SETTER(fmi_type, name, host) \
    fmi3Status fmi3Set##name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi_type values[], \
                             size_t nValues) { \
        INSTANCE("fmi3Set" #name, SETTABLE); \
        return (fmi3Status)instance_set(m, "fmi3Set" #name, vr, nvr, host, (const void *)values, nValues); \
    }
#define NO_TYPE(fmi_type, name) \
    fmi3Status fmi3Get##name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi_type values[], \
                             size_t nValues) { \
        (void)vr; (void)nvr; (void)values; (void)nValues; \
        return unsupported(c, "fmi3Get" #name, "this FMU has no " #name " variable"); \
    } \
    fmi3Status fmi3Set##name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi_type values[], \
                             size_t nValues) { \
        (void)vr; (void)nvr; (void)values; (void)nValues; \
        return unsupported(c, "fmi3Set" #name, "this FMU has no " #name " variable"); \
    }

GETTER(fmi3Float64, Float64, HOST_FLOAT64)
SETTER(fmi3Float64, Float64, HOST_FLOAT64)
GETTER(fmi3Int32, Int32, HOST_INT32)
SETTER(fmi3Int32, Int32, HOST_INT32)
GETTER(fmi3Int64, Int64, HOST_INT64)
SETTER(fmi3Int64, Int64, HOST_INT64)
GETTER(fmi3UInt64, UInt64, HOST_UINT64)
SETTER(fmi3UInt64, UInt64, HOST_UINT64)
GETTER(fmi3Boolean, Boolean, HOST_BOOLEAN)
SETTER(fmi3Boolean, Boolean, HOST_BOOLEAN)
GETTER(fmi3String, String, HOST_STRING)
SETTER(fmi3String, String, HOST_STRING)
NO_TYPE(fmi3Float32, Float32)
NO_TYPE(fmi3Int8, Int8)
NO_TYPE(fmi3UInt8, UInt8)
NO_TYPE(fmi3Int16, Int16)
NO_TYPE(fmi3UInt16, UInt16)
NO_TYPE(fmi3UInt32, UInt32)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(c, "fmi3GetBinary", "this FMU has no Binary variable");
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(c, "fmi3SetBinary", "this FMU has no Binary variable");
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr; (void)nvr; (void)values;
    return unsupported(c, "fmi3GetClock", NO_CLOCKS);
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)vr; (void)nvr; (void)values;
    return unsupported(c, "fmi3SetClock", NO_CLOCKS);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
    (void)vr; (void)n;
    return unsupported(c, "fmi3GetNumberOfVariableDependencies", "the dependencies are in the model description");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(c, "fmi3GetVariableDependencies", "the dependencies are in the model description");
}

/* --- FMU state ---------------------------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    INSTANCE("fmi3GetFMUState", ANY_MODE);
    return (fmi3Status)instance_get_state(m, "fmi3GetFMUState", (void **)FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState) {
    INSTANCE("fmi3SetFMUState", ANY_MODE);
    return (fmi3Status)instance_set_state(m, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    INSTANCE("fmi3FreeFMUState", ANY_MODE);
    instance_free_state((void **)FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size) {
    INSTANCE("fmi3SerializedFMUStateSize", ANY_MODE);
    return (fmi3Status)instance_serialized_size(m, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    INSTANCE("fmi3SerializeFMUState", ANY_MODE);
    return (fmi3Status)instance_serialize(m, FMUState, (unsigned char *)serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    INSTANCE("fmi3DeserializeFMUState", ANY_MODE);
    return (fmi3Status)instance_deserialize(m, "fmi3DeserializeFMUState", (const unsigned char *)serializedState, size,
                                            (void **)FMUState);
}

/* --- what co-simulation without events does not have --------------------------------------------------------- */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(c, "fmi3GetDirectionalDerivative", "this FMU provides no derivatives");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(c, "fmi3GetAdjointDerivative", "this FMU provides no derivatives");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(c, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    return unsupported(c, "fmi3EvaluateDiscreteStates", "this FMU has no event mode");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean *terminate,
                                    fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminate; (void)nominalsChanged; (void)valuesChanged;
    (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(c, "fmi3UpdateDiscreteStates", "this FMU has no event mode");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterContinuousTimeMode", CO_SIMULATION_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(c, "fmi3CompletedIntegratorStep", CO_SIMULATION_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    (void)time;
    return unsupported(c, "fmi3SetTime", CO_SIMULATION_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    (void)x; (void)nx;
    return unsupported(c, "fmi3SetContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nx) {
    (void)derivatives; (void)nx;
    return unsupported(c, "fmi3GetContinuousStateDerivatives", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t ni) {
    (void)eventIndicators; (void)ni;
    return unsupported(c, "fmi3GetEventIndicators", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    (void)x; (void)nx;
    return unsupported(c, "fmi3GetContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    (void)nominals; (void)nx;
    return unsupported(c, "fmi3GetNominalsOfContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    (void)n;
    return unsupported(c, "fmi3GetNumberOfEventIndicators", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    (void)n;
    return unsupported(c, "fmi3GetNumberOfContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterStepMode", "without event mode, this FMU is in step mode after initialisation");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(c, "fmi3GetOutputDerivatives", "this FMU provides no output derivatives");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    fmi3Status status;
    INSTANCE("fmi3DoStep", MODE(MODEL_STEPPING));
    (void)noSetFMUStatePriorToCurrentPoint;
    status = (fmi3Status)instance_do_step(m, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded != NULL) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation != NULL) *terminateSimulation = fmi3False;
    if (earlyReturn != NULL) *earlyReturn = fmi3False;
    if (lastSuccessfulTime != NULL) *lastSuccessfulTime = m->time;
    return status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(c, "fmi3ActivateModelPartition", CO_SIMULATION_ONLY);
}
