/* fmi2_host.c - a small FMI 2.0 co-simulation host in C, for the auvsync test suite.
 *
 * It stands in for tools that are not Python (Simulink, Dymola, OMSimulator):
 * it dlopen()s an unzipped FMU's binary with RTLD_NOW | RTLD_LOCAL, as most
 * FMI importers do, and runs the co-simulation call sequence
 * instantiate, setupExperiment, enter/exitInitializationMode, then per step
 * setReal(inputs), getReal(outputs), doStep, and finally terminate and
 * freeInstance, for several instances side by side.
 *
 * usage: fmi2_host FMU_DIR SPEC_FILE
 * SPEC_FILE (whitespace separated):
 *   instances N          number of instances, stepped in turn
 *   step H               communication step [s]
 *   delta D              instance k adds k * D to every input value
 *   real VR VALUE        a Real parameter (any number of lines)
 *   integer VR VALUE     an Integer parameter
 *   inputs N VR...       the Real inputs set before each step
 *   outputs M VR...      the Real outputs printed before each step and at the end
 *   row V1 ... VN        the input values of one step (one line per step)
 * Output: one line "k i y1 ... yM" per instance k and step i (%.17g).
 * Exit codes: 0 ok, 2 usage or load error, 3 an FMI call failed.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Comp;
typedef int Status;
typedef void (*LoggerFn)(void *, const char *, Status, const char *, const char *, ...);
typedef struct {
    LoggerFn logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, Status);
    void *componentEnvironment;
} Callbacks;
typedef Comp (*InstantiateFn)(const char *, int, const char *, const char *, const Callbacks *, int, int);
typedef Status (*SetupFn)(Comp, int, double, double, int, double);
typedef Status (*CompFn)(Comp);
typedef Status (*GetRealFn)(Comp, const unsigned *, size_t, double *);
typedef Status (*SetRealFn)(Comp, const unsigned *, size_t, const double *);
typedef Status (*SetIntFn)(Comp, const unsigned *, size_t, const int *);
typedef Status (*DoStepFn)(Comp, double, double, int);
typedef void (*FreeFn)(Comp);

#define MAXV 4096

static void logger(void *env, const char *name, Status st, const char *cat, const char *msg, ...)
{
    va_list ap;
    (void)env;
    fprintf(stderr, "[fmu %s status %d %s] ", name ? name : "?", st, cat ? cat : "");
    va_start(ap, msg);
    vfprintf(stderr, msg, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static int attr(const char *xml, const char *element, const char *name, char *out, size_t n)
{
    char key[64];
    const char *p = strstr(xml, element), *e;
    if (!p) return -1;
    snprintf(key, sizeof key, " %s=\"", name);
    if (!(p = strstr(p, key))) return -1;
    p += strlen(key);
    if (!(e = strchr(p, '"')) || (size_t)(e - p) >= n) return -1;
    memcpy(out, p, (size_t)(e - p));
    out[e - p] = 0;
    return 0;
}

static void *sym(void *lib, const char *name)
{
    void *s = dlsym(lib, name);
    if (!s) {
        fprintf(stderr, "dlsym(%s): %s\n", name, dlerror());
        exit(2);
    }
    return s;
}

#define CHECK(call)                                                           \
    do {                                                                      \
        Status s_ = (call);                                                   \
        if (s_ > 1) {                                                         \
            fprintf(stderr, "%s returned status %d\n", #call, s_);            \
            return 3;                                                         \
        }                                                                     \
    } while (0)

int main(int argc, char **argv)
{
    static char xml[1 << 22];
    static unsigned in_vr[MAXV], out_vr[MAXV], rp_vr[MAXV], ip_vr[MAXV];
    static double rp_val[MAXV], in_val[MAXV], out_val[MAXV];
    static int ip_val[MAXV];
    char real[PATH_MAX], path[PATH_MAX + 64], uri[PATH_MAX + 32], guid[256], id[256], word[64];
    int n_inst = 1, n_in = 0, n_out = 0, n_rp = 0, n_ip = 0, n_rows = 0, cap = 0;
    double h = 0.01, delta = 0.0, *rows = NULL;

    if (argc != 3) {
        fprintf(stderr, "usage: %s FMU_DIR SPEC_FILE\n", argv[0]);
        return 2;
    }
    FILE *spec = fopen(argv[2], "r");
    if (!spec) {
        perror(argv[2]);
        return 2;
    }
    while (fscanf(spec, "%63s", word) == 1) {
        if (!strcmp(word, "instances")) { if (fscanf(spec, "%d", &n_inst) != 1) return 2; }
        else if (!strcmp(word, "step")) { if (fscanf(spec, "%lf", &h) != 1) return 2; }
        else if (!strcmp(word, "delta")) { if (fscanf(spec, "%lf", &delta) != 1) return 2; }
        else if (!strcmp(word, "real")) { if (fscanf(spec, "%u %lf", &rp_vr[n_rp], &rp_val[n_rp]) != 2) return 2; n_rp++; }
        else if (!strcmp(word, "integer")) { if (fscanf(spec, "%u %d", &ip_vr[n_ip], &ip_val[n_ip]) != 2) return 2; n_ip++; }
        else if (!strcmp(word, "inputs")) {
            if (fscanf(spec, "%d", &n_in) != 1 || n_in > MAXV) return 2;
            for (int i = 0; i < n_in; i++) if (fscanf(spec, "%u", &in_vr[i]) != 1) return 2;
        } else if (!strcmp(word, "outputs")) {
            if (fscanf(spec, "%d", &n_out) != 1 || n_out > MAXV) return 2;
            for (int i = 0; i < n_out; i++) if (fscanf(spec, "%u", &out_vr[i]) != 1) return 2;
        } else if (!strcmp(word, "row")) {
            if (n_rows == cap) {
                cap = cap ? 2 * cap : 64;
                rows = realloc(rows, (size_t)cap * (size_t)(n_in ? n_in : 1) * sizeof *rows);
            }
            for (int i = 0; i < n_in; i++) if (fscanf(spec, "%lf", &rows[n_rows * n_in + i]) != 1) return 2;
            n_rows++;
        } else {
            fprintf(stderr, "unknown spec word %s\n", word);
            return 2;
        }
    }
    fclose(spec);

    if (!realpath(argv[1], real)) { perror(argv[1]); return 2; }
    snprintf(path, sizeof path, "%s/modelDescription.xml", real);
    FILE *fp = fopen(path, "rb");
    if (!fp) { perror(path); return 2; }
    size_t nread = fread(xml, 1, sizeof xml - 1, fp);
    xml[nread] = 0;
    fclose(fp);
    if (attr(xml, "<fmiModelDescription", "guid", guid, sizeof guid) || attr(xml, "<CoSimulation", "modelIdentifier", id, sizeof id)) {
        fprintf(stderr, "cannot read guid/modelIdentifier from %s\n", path);
        return 2;
    }
    snprintf(uri, sizeof uri, "file://%s/resources", real);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", real, id);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen failed: %s\n", dlerror()); return 2; }

    InstantiateFn instantiate = (InstantiateFn)sym(lib, "fmi2Instantiate");
    SetupFn setup = (SetupFn)sym(lib, "fmi2SetupExperiment");
    CompFn enter = (CompFn)sym(lib, "fmi2EnterInitializationMode");
    CompFn exit_init = (CompFn)sym(lib, "fmi2ExitInitializationMode");
    CompFn terminate = (CompFn)sym(lib, "fmi2Terminate");
    SetRealFn set_real = (SetRealFn)sym(lib, "fmi2SetReal");
    SetIntFn set_int = (SetIntFn)sym(lib, "fmi2SetInteger");
    GetRealFn get_real = (GetRealFn)sym(lib, "fmi2GetReal");
    DoStepFn do_step = (DoStepFn)sym(lib, "fmi2DoStep");
    FreeFn free_instance = (FreeFn)sym(lib, "fmi2FreeInstance");

    Callbacks cb = { logger, calloc, free, NULL, NULL };
    Comp *c = calloc((size_t)n_inst, sizeof *c);
    for (int k = 0; k < n_inst; k++) {
        char name[64];
        snprintf(name, sizeof name, "%s_%d", id, k);
        c[k] = instantiate(name, 1 /* fmi2CoSimulation */, guid, uri, &cb, 0, 1);
        if (!c[k]) { fprintf(stderr, "fmi2Instantiate(%s) returned NULL\n", name); return 3; }
        if (n_rp) CHECK(set_real(c[k], rp_vr, (size_t)n_rp, rp_val));
        if (n_ip) CHECK(set_int(c[k], ip_vr, (size_t)n_ip, ip_val));
        CHECK(setup(c[k], 0, 0.0, 0.0, 0, 0.0));
        CHECK(enter(c[k]));
        CHECK(exit_init(c[k]));
    }
    for (int i = 0; i <= n_rows; i++)
        for (int k = 0; k < n_inst; k++) {
            if (i < n_rows && n_in) {
                for (int j = 0; j < n_in; j++) in_val[j] = rows[i * n_in + j] + k * delta;
                CHECK(set_real(c[k], in_vr, (size_t)n_in, in_val));
            }
            CHECK(get_real(c[k], out_vr, (size_t)n_out, out_val));
            printf("%d %d", k, i);
            for (int j = 0; j < n_out; j++) printf(" %.17g", out_val[j]);
            printf("\n");
            if (i < n_rows) CHECK(do_step(c[k], i * h, h, 1));
        }
    for (int k = 0; k < n_inst; k++) {
        CHECK(terminate(c[k]));
        free_instance(c[k]);
    }
    free(c);
    free(rows);
    fflush(stdout);
    return 0;
}
