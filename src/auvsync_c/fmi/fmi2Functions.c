/* The FMI 2.0 co-simulation functions of every C model: checks at the boundary, then instance.c.
 * The FMI 2.0 standard (Modelica Association, 2014) gives the functions, their modes and statuses. */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "instance.h"

#define ANY_MODE (MODE(MODEL_INSTANTIATED) | MODE(MODEL_INITIALIZATION) | MODE(MODEL_STEPPING) | \
                  MODE(MODEL_TERMINATED) | MODE(MODEL_FAILED))
#define SETTABLE (MODE(MODEL_INSTANTIATED) | MODE(MODEL_INITIALIZATION) | MODE(MODEL_STEPPING))

typedef struct {
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
} Fmi2Logger;

/* FMI 2's logger takes a printf format: a '%' of a message is doubled so that it is printed as written */
static void host_log(void *env, const char *instance_name, int status, const char *category, const char *message) {
    const Fmi2Logger *host = (const Fmi2Logger *)env;
    char escaped[4200];
    size_t i, n = 0;
    for (i = 0; message[i] != '\0' && n + 2 < sizeof escaped; i++) {
        if (message[i] == '%') escaped[n++] = '%';
        escaped[n++] = message[i];
    }
    escaped[n] = '\0';
    host->logger(host->env, instance_name, (fmi2Status)status, category, escaped);
}

/* the host's logger lives beside the instance: one allocation holds both */
typedef struct {
    ModelInstance *m;
    Fmi2Logger logger;
} Fmi2Instance;

static ModelInstance *instance(fmi2Component c, const char *function, unsigned allowed) {
    Fmi2Instance *fi = (Fmi2Instance *)c;
    if (fi == NULL || fi->m == NULL) return NULL;
    if (instance_refuses(fi->m, function, allowed)) return NULL;
    return fi->m;
}

#define INSTANCE(function, allowed) \
    ModelInstance *m = instance(c, function, allowed); \
    if (m == NULL) return fmi2Error

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    INSTANCE("fmi2SetDebugLogging", ANY_MODE);
    (void)nCategories;
    (void)categories;
    m->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Fmi2Instance *fi;
    (void)visible;
    if (functions == NULL || functions->logger == NULL) return NULL;  /* no way to say why */
    fi = (Fmi2Instance *)calloc(1, sizeof *fi);
    if (fi == NULL) return NULL;
    fi->logger.logger = functions->logger;
    fi->logger.env = functions->componentEnvironment;
    if (fmuType != fmi2CoSimulation) {
        host_log(&fi->logger, instanceName == NULL ? "" : instanceName, fmi2Error, "logStatusError",
             "fmi2Instantiate: this FMU is for co-simulation only (fmi2CoSimulation), not model exchange");
        free(fi);
        return NULL;
    }
    fi->m = instance_new("fmi2Instantiate", instanceName, fmuGUID, fmuResourceLocation, host_log, &fi->logger,
                         loggingOn != fmi2False);
    if (fi->m == NULL) {
        free(fi);
        return NULL;
    }
    return fi;
}

void fmi2FreeInstance(fmi2Component c) {
    Fmi2Instance *fi = (Fmi2Instance *)c;
    if (fi == NULL) return;
    instance_free(fi->m);
    free(fi);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE("fmi2SetupExperiment", MODE(MODEL_INSTANTIATED));
    (void)toleranceDefined;
    (void)tolerance;
    if (stopTimeDefined && stopTime < startTime) {
        return (fmi2Status)model_error(m, "fmi2SetupExperiment: the stop time %g is before the start time %g", stopTime, startTime);
    }
    return (fmi2Status)instance_setup(m, startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INSTANCE("fmi2EnterInitializationMode", MODE(MODEL_INSTANTIATED));
    return (fmi2Status)instance_enter_initialization(m);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    INSTANCE("fmi2ExitInitializationMode", MODE(MODEL_INITIALIZATION));
    return (fmi2Status)instance_exit_initialization(m);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INSTANCE("fmi2Terminate", MODE(MODEL_STEPPING) | MODE(MODEL_FAILED) | MODE(MODEL_INITIALIZATION));
    return (fmi2Status)instance_terminate(m);
}

fmi2Status fmi2Reset(fmi2Component c) {
    INSTANCE("fmi2Reset", ANY_MODE);
    return (fmi2Status)instance_reset(m);
}

/* --- values ------------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    INSTANCE("fmi2GetReal", ANY_MODE);
    return (fmi2Status)instance_get(m, "fmi2GetReal", vr, nvr, HOST_FLOAT64, value, nvr);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    INSTANCE("fmi2GetInteger", ANY_MODE);
    return (fmi2Status)instance_get(m, "fmi2GetInteger", vr, nvr, HOST_INT32, value, nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    INSTANCE("fmi2GetBoolean", ANY_MODE);
    return (fmi2Status)instance_get(m, "fmi2GetBoolean", vr, nvr, HOST_INT_BOOLEAN, value, nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    INSTANCE("fmi2GetString", ANY_MODE);
    return (fmi2Status)instance_get(m, "fmi2GetString", vr, nvr, HOST_STRING, (void *)value, nvr);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    INSTANCE("fmi2SetReal", SETTABLE);
    return (fmi2Status)instance_set(m, "fmi2SetReal", vr, nvr, HOST_FLOAT64, value, nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    INSTANCE("fmi2SetInteger", SETTABLE);
    return (fmi2Status)instance_set(m, "fmi2SetInteger", vr, nvr, HOST_INT32, value, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    INSTANCE("fmi2SetBoolean", SETTABLE);
    return (fmi2Status)instance_set(m, "fmi2SetBoolean", vr, nvr, HOST_INT_BOOLEAN, value, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    INSTANCE("fmi2SetString", SETTABLE);
    return (fmi2Status)instance_set(m, "fmi2SetString", vr, nvr, HOST_STRING, value, nvr);
}

/* --- FMU state ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE("fmi2GetFMUstate", ANY_MODE);
    return (fmi2Status)instance_get_state(m, "fmi2GetFMUstate", (void **)FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    INSTANCE("fmi2SetFMUstate", ANY_MODE);
    return (fmi2Status)instance_set_state(m, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE("fmi2FreeFMUstate", ANY_MODE);
    instance_free_state((void **)FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    INSTANCE("fmi2SerializedFMUstateSize", ANY_MODE);
    return (fmi2Status)instance_serialized_size(m, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    INSTANCE("fmi2SerializeFMUstate", ANY_MODE);
    return (fmi2Status)instance_serialize(m, FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    INSTANCE("fmi2DeSerializeFMUstate", ANY_MODE);
    return (fmi2Status)instance_deserialize(m, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                                            (void **)FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    INSTANCE("fmi2GetDirectionalDerivative", ANY_MODE);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return (fmi2Status)model_error(m, "fmi2GetDirectionalDerivative: this FMU provides no directional derivatives");
}

/* --- co-simulation ------------------------------------------------------------------------------------------ */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    INSTANCE("fmi2SetRealInputDerivatives", ANY_MODE);
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)model_error(m, "fmi2SetRealInputDerivatives: this FMU takes no input derivatives (the rate inputs are variables)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    INSTANCE("fmi2GetRealOutputDerivatives", ANY_MODE);
    (void)vr; (void)nvr; (void)order; (void)value;
    return (fmi2Status)model_error(m, "fmi2GetRealOutputDerivatives: this FMU provides no output derivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    INSTANCE("fmi2DoStep", MODE(MODEL_STEPPING));
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)instance_do_step(m, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    INSTANCE("fmi2CancelStep", ANY_MODE);
    return (fmi2Status)model_error(m, "fmi2CancelStep: steps are never asynchronous here");
}

static fmi2Status no_status(fmi2Component c, const char *function) {
    INSTANCE(function, ANY_MODE);
    return (fmi2Status)model_error(m, "%s: this FMU's steps always complete (never fmi2Pending)", function);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s == fmi2LastSuccessfulTime && value != NULL && c != NULL && ((Fmi2Instance *)c)->m != NULL) {
        *value = ((Fmi2Instance *)c)->m->time;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetStringStatus");
}
