/* c_step_timer.c - the cost of one FMU-step of an FMI 2 binary, timed in C (no Python, no ctypes in the loop).
 *
 * usage: c_step_timer LIBRARY GUID STEPS H [r:RESOURCES-URI] [i:VR ...] [o:VR ...]
 * (r: the file:// URI of the extracted FMU's resources/ folder, which a Python FMU needs; a C FMU needs none)
 * Loads the binary (dlopen), instantiates, initialises at t = 0, then STEPS times: fmi2SetReal of the inputs i:VR
 * (their own values, read once after initialisation, so that the FMU recomputes what depends on them),
 * fmi2GetReal of the outputs o:VR, fmi2DoStep of size H: what our master does to an FMU per communication step.
 * Prints the nanoseconds per FMU-step (CLOCK_MONOTONIC over the whole loop) and the last output read.
 * Exit codes: 0 ok, 2 usage or load error, 3 an FMI call failed. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef void *Comp;
typedef void (*LoggerFn)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    LoggerFn logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} Callbacks;
typedef Comp (*InstantiateFn)(const char *, int, const char *, const char *, const Callbacks *, int, int);
typedef int (*SetupFn)(Comp, int, double, double, int, double);
typedef int (*ModeFn)(Comp);
typedef int (*RealFn)(Comp, const unsigned *, size_t, double *);
typedef int (*StepFn)(Comp, double, double, int);

#define MAXV 512

static void logger(void *env, const char *name, int status, const char *category, const char *message, ...) {
    (void)env;
    if (status > 1) fprintf(stderr, "%s [%s] %s\n", name, category, message);
}

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "no %s in the binary\n", name);
        exit(2);
    }
    return f;
}

#define CHECK(call) do { if ((call) > 1) { fprintf(stderr, "%s failed\n", #call); return 3; } } while (0)

int main(int argc, char **argv) {
    static unsigned in_vr[MAXV], out_vr[MAXV];
    static double in_v[MAXV], out_v[MAXV];
    static Callbacks callbacks = {logger, calloc, free, NULL, NULL};
    size_t n_in = 0, n_out = 0;
    long k, steps;
    double h;
    int a;
    void *lib;
    Comp c;
    RealFn set_real, get_real;
    StepFn do_step;
    struct timespec t0, t1;
    const char *resources = "";
    if (argc < 5) {
        fprintf(stderr, "usage: %s LIBRARY GUID STEPS H [r:RESOURCES-URI] [i:VR ...] [o:VR ...]\n", argv[0]);
        return 2;
    }
    steps = atol(argv[3]);
    h = atof(argv[4]);
    for (a = 5; a < argc; a++) {
        if (!strncmp(argv[a], "i:", 2) && n_in < MAXV) in_vr[n_in++] = (unsigned)strtoul(argv[a] + 2, NULL, 10);
        else if (!strncmp(argv[a], "o:", 2) && n_out < MAXV) out_vr[n_out++] = (unsigned)strtoul(argv[a] + 2, NULL, 10);
        else if (!strncmp(argv[a], "r:", 2)) resources = argv[a] + 2;
    }
    if ((lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL)) == NULL) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], dlerror());
        return 2;
    }
    set_real = (RealFn)sym(lib, "fmi2SetReal");
    get_real = (RealFn)sym(lib, "fmi2GetReal");
    do_step = (StepFn)sym(lib, "fmi2DoStep");
    c = ((InstantiateFn)sym(lib, "fmi2Instantiate"))("timer", 1, argv[2], resources, &callbacks, 0, 0);
    if (c == NULL) {
        fprintf(stderr, "fmi2Instantiate of %s failed\n", argv[1]);
        return 3;
    }
    CHECK(((SetupFn)sym(lib, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0));
    CHECK(((ModeFn)sym(lib, "fmi2EnterInitializationMode"))(c));
    CHECK(((ModeFn)sym(lib, "fmi2ExitInitializationMode"))(c));
    if (n_in) CHECK(get_real(c, in_vr, n_in, in_v));
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < steps; k++) {
        if (n_in) CHECK(set_real(c, in_vr, n_in, in_v));
        if (n_out) CHECK(get_real(c, out_vr, n_out, out_v));
        CHECK(do_step(c, (double)k * h, h, 1));
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.1f %.17g\n", ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / (double)steps,
           n_out ? out_v[0] : 0.0);
    return 0;
}
