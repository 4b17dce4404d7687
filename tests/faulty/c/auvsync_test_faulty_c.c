/* A test-only FMI 2.0 co-simulation FMU in C that fails on purpose at a chosen time.
 *
 * What a Python slave cannot do: return fmi2Error (pythonfmu 0.7 returns fmi2Discard
 * when do_step returns False and fmi2Fatal when it raises), and hang in native code
 * that never returns to Python.  Variables (value references):
 *   0 fault       Integer parameter: 0 none, 1 doStep returns fmi2Error, 2 doStep returns
 *                 fmi2Fatal, 3 fmi2GetReal returns fmi2Error, 4 y becomes NaN, 5 doStep
 *                 hangs in C (sleeps forever, whatever signals arrive)
 *   1 fault_time  Real parameter [s]: the first doStep starting at or after it misbehaves
 *                 (for 3 and 4: from the step that ends at fault_time)
 *   2 y           Real output: the time at the end of the last step (a ramp)
 * The FMI types are spelled out here (no FMI headers needed); only what the tests
 * call does anything, every other function returns fmi2Error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define EXPORT __attribute__((visibility("default")))

typedef void *fmi2Component;
typedef int fmi2Status; /* 0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal */
typedef void (*fmi2Logger)(void *env, const char *instance, fmi2Status status, const char *category, const char *message, ...);
typedef struct {
    fmi2Logger logger;
    void *allocateMemory;
    void *freeMemory;
    void *stepFinished;
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef struct {
    char name[128];
    fmi2Logger logger;
    void *env;
    int fault;
    double fault_time;
    double t;
    double y;
} Faulty;

/* the message is passed as the format itself (it holds no '%'): masters on ctypes cannot format varargs */
static void say(Faulty *c, fmi2Status status, const char *message) {
    if (c->logger) c->logger(c->env, c->name, status, "fault", message);
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, int on, size_t n, const char *const cats[]) { return 0; }

EXPORT fmi2Component fmi2Instantiate(const char *name, int type, const char *guid, const char *resources,
                                     const fmi2CallbackFunctions *cb, int visible, int logging) {
    Faulty *c = calloc(1, sizeof(Faulty));
    if (!c) return NULL;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "?");
    c->logger = cb ? cb->logger : NULL;
    c->env = cb ? cb->componentEnvironment : NULL;
    c->fault_time = 1.0;
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, int tolDef, double tol, double start, int stopDef, double stop) {
    ((Faulty *)c)->t = start;
    ((Faulty *)c)->y = start;
    return 0;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return 0; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return 0; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { return 0; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { return 3; }

EXPORT fmi2Status fmi2GetReal(fmi2Component p, const unsigned int vr[], size_t n, double value[]) {
    Faulty *c = p;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 1) value[i] = c->fault_time;
        else if (vr[i] == 2) {
            if (c->fault == 3 && c->t >= c->fault_time - 1e-9) {
                say(c, 3, "injected fault: y cannot be read (fmi2Error)");
                return 3;
            }
            value[i] = c->y;
        } else return 3;
    }
    return 0;
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component p, const unsigned int vr[], size_t n, int value[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 0) return 3;
        value[i] = ((Faulty *)p)->fault;
    }
    return 0;
}
EXPORT fmi2Status fmi2SetReal(fmi2Component p, const unsigned int vr[], size_t n, const double value[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 1) return 3;
        ((Faulty *)p)->fault_time = value[i];
    }
    return 0;
}
EXPORT fmi2Status fmi2SetInteger(fmi2Component p, const unsigned int vr[], size_t n, const int value[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 0) return 3;
        ((Faulty *)p)->fault = value[i];
    }
    return 0;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component p, double t, double h, int noSetPrior) {
    Faulty *c = p;
    int due = t >= c->fault_time - 1e-9;
    if (due && c->fault == 1) {
        say(c, 3, "injected fault: doStep returns fmi2Error");
        return 3;
    }
    if (due && c->fault == 2) {
        say(c, 4, "injected fault: doStep returns fmi2Fatal");
        return 4;
    }
    if (due && c->fault == 5)
        for (;;) sleep(1000); /* returns early on a signal, and sleeps again */
    c->t = t + h;
    c->y = (c->fault == 4 && c->t >= c->fault_time - 1e-9) ? NAN : c->t;
    return 0;
}

/* not used by the tests */
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const unsigned int vr[], size_t n, int v[]) { return 3; }
EXPORT fmi2Status fmi2GetString(fmi2Component c, const unsigned int vr[], size_t n, const char *v[]) { return 3; }
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const unsigned int vr[], size_t n, const int v[]) { return 3; }
EXPORT fmi2Status fmi2SetString(fmi2Component c, const unsigned int vr[], size_t n, const char *const v[]) { return 3; }
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, void **s) { return 3; }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, void *s) { return 3; }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, void **s) { return 3; }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, void *s, size_t *n) { return 3; }
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, void *s, char b[], size_t n) { return 3; }
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const char b[], size_t n, void **s) { return 3; }
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const unsigned int u[], size_t nu, const unsigned int z[], size_t nz,
                                               const double dv[], double dz[]) { return 3; }
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const unsigned int vr[], size_t n, const int order[], const double v[]) { return 3; }
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const unsigned int vr[], size_t n, const int order[], double v[]) { return 3; }
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return 3; }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, int kind, fmi2Status *v) { return 3; }
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, int kind, double *v) { return 3; }
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, int kind, int *v) { return 3; }
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, int kind, int *v) { return 3; }
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, int kind, const char **v) { return 3; }
