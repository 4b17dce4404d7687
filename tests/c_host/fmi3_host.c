/* fmi3_host.c - a small FMI 3.0 co-simulation host in C, for the auvsync test suite.
 *
 * The FMI 3 twin of fmi2_host.c: it dlopen()s an unzipped FMU's binary
 * (binaries/x86_64-linux/<id>.so) with RTLD_NOW | RTLD_LOCAL, as most FMI
 * importers do, and runs fmi3InstantiateCoSimulation, enter/exit
 * initialisation mode, then per step fmi3SetFloat64 of the given values,
 * fmi3GetFloat64 of the given variables (printed), fmi3DoStep; finally
 * fmi3Terminate and fmi3FreeInstance.  Array variables are set and got whole.
 *
 * usage: fmi3_host FMU_DIR MODEL_ID TOKEN STEPS H [s:VR:V1,V2,...]... [g:VR:N]...
 *   s:VR:values   set Float64 VR to these values before every step
 *   g:VR:N        get Float64 VR (N values) before every step and at the end
 * Output: one line "i y1 ... yM" per step i (%.17g).
 * Exit codes: 0 ok, 2 usage or load error, 3 an FMI call failed.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Inst;
typedef void (*LogFn)(void *, int, const char *, const char *);
typedef Inst (*InstantiateFn)(const char *, const char *, const char *, bool, bool, bool, bool, const unsigned *, size_t,
                              void *, LogFn, void *);
typedef int (*EnterInitFn)(Inst, bool, double, double, bool, double);
typedef int (*InstFn)(Inst);
typedef void (*FreeFn)(Inst);
typedef int (*SetF64Fn)(Inst, const unsigned *, size_t, const double *, size_t);
typedef int (*GetF64Fn)(Inst, const unsigned *, size_t, double *, size_t);
typedef int (*DoStepFn)(Inst, double, double, bool, bool *, bool *, bool *, double *);

static void log_message(void *env, int status, const char *category, const char *message)
{
    (void)env;
    fprintf(stderr, "[%d] %s: %s\n", status, category ? category : "", message ? message : "");
}

#define MAX_VARS 64
#define MAX_VALUES 4096

static void *sym(void *h, const char *name)
{
    void *f = dlsym(h, name);
    if (!f) { fprintf(stderr, "missing %s\n", name); exit(2); }
    return f;
}

int main(int argc, char **argv)
{
    char lib[PATH_MAX], res[PATH_MAX];
    unsigned set_vr[MAX_VARS], get_vr[MAX_VARS];
    size_t set_n[MAX_VARS], get_n[MAX_VARS], n_set = 0, n_get = 0;
    static double set_v[MAX_VARS][MAX_VALUES], got[MAX_VALUES];
    if (argc < 6) { fprintf(stderr, "usage: fmi3_host FMU_DIR MODEL_ID TOKEN STEPS H [s:VR:V,...]... [g:VR:N]...\n"); return 2; }
    int steps = atoi(argv[4]);
    double h = atof(argv[5]);
    for (int a = 6; a < argc; a++) {
        char *spec = argv[a], *p;
        if (!strncmp(spec, "s:", 2) && n_set < MAX_VARS) {
            set_vr[n_set] = (unsigned)strtoul(spec + 2, &p, 10);
            size_t k = 0;
            for (p = strchr(spec + 2, ':'); p && *p && k < MAX_VALUES; k++) set_v[n_set][k] = strtod(p + 1, &p);
            set_n[n_set++] = k;
        } else if (!strncmp(spec, "g:", 2) && n_get < MAX_VARS) {
            get_vr[n_get] = (unsigned)strtoul(spec + 2, &p, 10);
            get_n[n_get++] = strtoul(p + 1, NULL, 10);
        } else { fprintf(stderr, "bad argument %s\n", spec); return 2; }
    }
    snprintf(lib, sizeof lib, "%s/binaries/x86_64-linux/%s.so", argv[1], argv[2]);
    snprintf(res, sizeof res, "%s/resources/", argv[1]);
    void *h_lib = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (!h_lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    InstantiateFn instantiate = (InstantiateFn)sym(h_lib, "fmi3InstantiateCoSimulation");
    EnterInitFn enter_init = (EnterInitFn)sym(h_lib, "fmi3EnterInitializationMode");
    InstFn exit_init = (InstFn)sym(h_lib, "fmi3ExitInitializationMode"), terminate = (InstFn)sym(h_lib, "fmi3Terminate");
    FreeFn free_instance = (FreeFn)sym(h_lib, "fmi3FreeInstance");
    SetF64Fn set = (SetF64Fn)sym(h_lib, "fmi3SetFloat64");
    GetF64Fn get = (GetF64Fn)sym(h_lib, "fmi3GetFloat64");
    DoStepFn do_step = (DoStepFn)sym(h_lib, "fmi3DoStep");
    Inst c = instantiate("host", argv[3], res, false, true, false, false, NULL, 0, NULL, log_message, NULL);
    if (!c) { fprintf(stderr, "fmi3InstantiateCoSimulation failed\n"); return 3; }
    if (enter_init(c, false, 0.0, 0.0, false, 0.0) > 1 || exit_init(c) > 1) return 3;
    double t = 0.0;
    for (int i = 0; i <= steps; i++) {
        for (size_t k = 0; k < n_set; k++)
            if (set(c, &set_vr[k], 1, set_v[k], set_n[k]) > 1) return 3;
        printf("%d", i);
        for (size_t k = 0; k < n_get; k++) {
            if (get(c, &get_vr[k], 1, got, get_n[k]) > 1) return 3;
            for (size_t j = 0; j < get_n[k]; j++) printf(" %.17g", got[j]);
        }
        printf("\n");
        if (i == steps) break;
        bool event, term, early;
        double last;
        if (do_step(c, t, h, true, &event, &term, &early, &last) > 1) return 3;
        t += h;
    }
    if (terminate(c) > 1) return 3;
    free_instance(c);
    return 0;
}
