/* auvsync_shim.c - loader shim that makes a pythonfmu FMU loadable by any C host (Linux).
 *
 * Part of auvsync.  pythonfmu's binary does not link libpython: a host that
 * dlopen()s it fails with "undefined symbol: _Py_NoneStruct", and even with
 * libpython added as a dependency a host that opens the FMU with RTLD_LOCAL
 * (most FMI importers) breaks the interpreter's own extension modules.
 *
 * The build (orchestrator/build.py) installs this shim as
 * binaries/linux64/<modelIdentifier>.so and renames pythonfmu's binary to
 * binaries/linux64/<modelIdentifier>_pythonfmu.so.  On the first fmi2Instantiate the shim
 *   1. makes libpython's symbols global: reuses an interpreter already in the
 *      global scope (a Python host, another FMU), otherwise
 *      dlopen(libpython, RTLD_NOW|RTLD_GLOBAL|RTLD_NODELETE);
 *   2. if Python is not initialised yet, calls Py_SetProgramName(<python>)
 *      so that Python finds its home (and venv) from that executable instead
 *      of searching `python3` on PATH;
 *   3. dlopen(<id>_pythonfmu.so, RTLD_NOW|RTLD_LOCAL|RTLD_NODELETE) and
 *      forwards every fmi2 call to it.
 *
 * Which Python (first hit wins):
 *   AUVSYNC_FMU_PYTHON=/path/to/python3 (a venv's python is fine); libpython
 *       is derived from it (pyvenv.cfg "home", else the executable's real
 *       prefix) or given by AUVSYNC_FMU_LIBPYTHON;
 *   <id>.shim.cfg next to the shim ("executable=", "libpython="), written at
 *       build time;
 *   the libpython soname on the normal library search path, with the program
 *       name <prefix>/bin/python3.X of the libpython actually loaded.
 * The first fmi2Instantiate in a process is serialised across all shim copies
 * (flock on the libpython file), because pythonfmu guards Py_Initialize per
 * binary only; the SIGINT/SIGPIPE/SIGXFSZ dispositions that Py_Initialize
 * changes are given back to the host (AUVSYNC_FMU_KEEP_SIGNALS=1 keeps them).
 * The inner binary is never unloaded (pythonfmu finalises Python when it is).
 * AUVSYNC_SHIM_DEBUG=1 prints every decision to stderr.
 *
 * Build: cc -shared -fPIC -O2 -fvisibility=hidden -DAUVSYNC_SHIM_SONAME='"libpython3.11.so.1.0"'
 *        -o <id>.so auvsync_shim.c -ldl -lpthread
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#include <wchar.h>

#ifndef AUVSYNC_SHIM_SONAME
#define AUVSYNC_SHIM_SONAME "libpython3.11.so.1.0"
#endif
#define EXPORT __attribute__((visibility("default")))

/* ---- FMI 2.0 types (ABI-compatible declarations) ----------------------- */
typedef void *Comp;
typedef void *CompEnv;
typedef void *FmuState;
typedef unsigned int VR;
typedef int Status; /* fmi2OK=0 .. fmi2Fatal=4 */
enum { ST_ERROR = 3, ST_FATAL = 4 };
typedef int FmiBool;
typedef const char *FmiStr;
typedef int StatusKind;
typedef int FmiType;
typedef struct {
    void (*logger)(CompEnv, FmiStr, Status, FmiStr, FmiStr, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(CompEnv, Status);
    CompEnv componentEnvironment;
} Callbacks;

/* ---- state -------------------------------------------------------------- */
static pthread_once_t g_once = PTHREAD_ONCE_INIT;
static void *g_inner;            /* handle of <id>_pythonfmu.so */
static char g_err[2 * PATH_MAX]; /* load error message */
static int g_debug;
static char g_exe[PATH_MAX];     /* python executable used as program name */
static wchar_t g_wexe[PATH_MAX];

static void dbg(const char *fmt, ...)
{
    va_list ap;
    if (!g_debug) return;
    fputs("[auvsync-shim] ", stderr);
    va_start(ap, fmt); vfprintf(stderr, fmt, ap); va_end(ap);
    fputc('\n', stderr);
}

static int is_file(const char *p)
{
    struct stat st;
    return p && *p && stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

static void trim(char *s)
{
    size_t n = strlen(s);
    while (n && (s[n - 1] == '\n' || s[n - 1] == '\r' || s[n - 1] == ' ' || s[n - 1] == '\t')) s[--n] = 0;
}

/* read "key=value" from a small config file */
static int cfg_get(const char *file, const char *key, char *out, size_t n)
{
    char line[PATH_MAX + 64];
    size_t kl = strlen(key);
    int found = 0;
    FILE *fp = fopen(file, "r");
    if (!fp) return 0;
    while (fgets(line, sizeof line, fp)) {
        char *v = line;
        while (*v == ' ' || *v == '\t') v++;
        if (strncmp(v, key, kl) != 0) continue;
        v += kl;
        while (*v == ' ' || *v == '\t') v++;
        if (*v != '=') continue;
        v++;
        while (*v == ' ' || *v == '\t') v++;
        trim(v);
        snprintf(out, n, "%s", v);
        found = 1;
        break;
    }
    fclose(fp);
    return found;
}

/* derive libpython from a python executable: venv home or real install prefix */
static int libpython_from_exe(const char *exe, char *out, size_t n)
{
    char dir[PATH_MAX], cfg[PATH_MAX + 16], home[PATH_MAX], real[PATH_MAX], prefix[PATH_MAX];
    static const char *subdirs[] = { "lib", "lib64", "lib/x86_64-linux-gnu", NULL };
    int have_prefix = 0;
    char *s;

    snprintf(dir, sizeof dir, "%s", exe);
    if ((s = strrchr(dir, '/'))) *s = 0; /* .../bin */
    /* venv: pyvenv.cfg next to the exe or one level up, key "home" = base bin dir */
    for (int up = 0; up < 2 && !have_prefix; up++) {
        snprintf(cfg, sizeof cfg, "%s%s/pyvenv.cfg", dir, up ? "/.." : "");
        if (cfg_get(cfg, "home", home, sizeof home)) {
            snprintf(prefix, sizeof prefix, "%s", home);
            have_prefix = 1;
        }
    }
    if (!have_prefix && realpath(exe, real)) {
        snprintf(prefix, sizeof prefix, "%s", real);
        if ((s = strrchr(prefix, '/'))) *s = 0; /* strip exe name */
        have_prefix = 1;
    }
    if (!have_prefix) return 0;
    if ((s = strrchr(prefix, '/'))) *s = 0;     /* strip /bin */
    for (int i = 0; subdirs[i]; i++) {
        snprintf(out, n, "%s/%s/%s", prefix, subdirs[i], AUVSYNC_SHIM_SONAME);
        if (is_file(out)) return 1;
    }
    return 0;
}

/* ---- fmi2 functions returning fmi2Status: name, parameters, arguments ---- */
#define FMI2_STATUS_FUNCS(X) \
    X(fmi2SetDebugLogging, (Comp c, FmiBool on, size_t n, const FmiStr cat[]), (c, on, n, cat)) \
    X(fmi2SetupExperiment, (Comp c, FmiBool tolDef, double tol, double t0, FmiBool stopDef, double t1), (c, tolDef, tol, t0, stopDef, t1)) \
    X(fmi2EnterInitializationMode, (Comp c), (c)) \
    X(fmi2ExitInitializationMode, (Comp c), (c)) \
    X(fmi2Terminate, (Comp c), (c)) \
    X(fmi2Reset, (Comp c), (c)) \
    X(fmi2GetReal, (Comp c, const VR vr[], size_t n, double v[]), (c, vr, n, v)) \
    X(fmi2GetInteger, (Comp c, const VR vr[], size_t n, int v[]), (c, vr, n, v)) \
    X(fmi2GetBoolean, (Comp c, const VR vr[], size_t n, FmiBool v[]), (c, vr, n, v)) \
    X(fmi2GetString, (Comp c, const VR vr[], size_t n, FmiStr v[]), (c, vr, n, v)) \
    X(fmi2SetReal, (Comp c, const VR vr[], size_t n, const double v[]), (c, vr, n, v)) \
    X(fmi2SetInteger, (Comp c, const VR vr[], size_t n, const int v[]), (c, vr, n, v)) \
    X(fmi2SetBoolean, (Comp c, const VR vr[], size_t n, const FmiBool v[]), (c, vr, n, v)) \
    X(fmi2SetString, (Comp c, const VR vr[], size_t n, const FmiStr v[]), (c, vr, n, v)) \
    X(fmi2GetFMUstate, (Comp c, FmuState *s), (c, s)) \
    X(fmi2SetFMUstate, (Comp c, FmuState s), (c, s)) \
    X(fmi2FreeFMUstate, (Comp c, FmuState *s), (c, s)) \
    X(fmi2SerializedFMUstateSize, (Comp c, FmuState s, size_t *n), (c, s, n)) \
    X(fmi2SerializeFMUstate, (Comp c, FmuState s, char b[], size_t n), (c, s, b, n)) \
    X(fmi2DeSerializeFMUstate, (Comp c, const char b[], size_t n, FmuState *s), (c, b, n, s)) \
    X(fmi2GetDirectionalDerivative, (Comp c, const VR u[], size_t nu, const VR k[], size_t nk, const double dk[], double du[]), (c, u, nu, k, nk, dk, du)) \
    X(fmi2SetRealInputDerivatives, (Comp c, const VR vr[], size_t n, const int order[], const double v[]), (c, vr, n, order, v)) \
    X(fmi2GetRealOutputDerivatives, (Comp c, const VR vr[], size_t n, const int order[], double v[]), (c, vr, n, order, v)) \
    X(fmi2DoStep, (Comp c, double t, double h, FmiBool noPrior), (c, t, h, noPrior)) \
    X(fmi2CancelStep, (Comp c), (c)) \
    X(fmi2GetStatus, (Comp c, const StatusKind k, Status *v), (c, k, v)) \
    X(fmi2GetRealStatus, (Comp c, const StatusKind k, double *v), (c, k, v)) \
    X(fmi2GetIntegerStatus, (Comp c, const StatusKind k, int *v), (c, k, v)) \
    X(fmi2GetBooleanStatus, (Comp c, const StatusKind k, FmiBool *v), (c, k, v)) \
    X(fmi2GetStringStatus, (Comp c, const StatusKind k, FmiStr *v), (c, k, v))

#define DECL_PTR(name, params, args) typedef Status(*name##_t) params; static name##_t p_##name;
FMI2_STATUS_FUNCS(DECL_PTR)
typedef Comp (*fmi2Instantiate_t)(FmiStr, FmiType, FmiStr, FmiStr, const Callbacks *, FmiBool, FmiBool);
typedef void (*fmi2FreeInstance_t)(Comp);
static fmi2Instantiate_t p_fmi2Instantiate;
static fmi2FreeInstance_t p_fmi2FreeInstance;

/* no executable configured: use <prefix>/bin/python3.X of the libpython actually
 * loaded, so that stdlib and libpython always belong to the same installation */
static void exe_from_loaded_libpython(void)
{
    Dl_info li;
    char dir[PATH_MAX], ver[32], cand[PATH_MAX + 64];
    const char *so = AUVSYNC_SHIM_SONAME, *dot;
    void *sym = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    char *s;
    if (!sym || !dladdr(sym, &li) || !li.dli_fname || !realpath(li.dli_fname, dir)) return;
    if (strncmp(so, "lib", 3) || !(dot = strstr(so, ".so"))) return;
    snprintf(ver, sizeof ver, "%.*s", (int)(dot - so - 3), so + 3);      /* "python3.11" */
    if ((s = strrchr(dir, '/'))) *s = 0;                                 /* .../lib[/multiarch] */
    for (int up = 0; up < 2; up++) {
        if ((s = strrchr(dir, '/'))) *s = 0; else return;               /* prefix */
        snprintf(cand, sizeof cand, "%s/bin/%s", dir, ver);
        if (is_file(cand)) {
            snprintf(g_exe, sizeof g_exe, "%s", cand);
            dbg("no python configured; using %s (matches loaded %s)", g_exe, li.dli_fname);
            return;
        }
    }
}

typedef int (*IntVoidFn)(void);
typedef void (*SetProgNameFn)(const wchar_t *);
typedef wchar_t *(*DecodeFn)(const char *, size_t *);

static void load_once(void)
{
    Dl_info info;
    char self[PATH_MAX], bindir[PATH_MAX], stem[PATH_MAX], cfg[PATH_MAX + 32], inner[PATH_MAX + 32];
    char libpy[PATH_MAX] = "";
    const char *env;
    char *s;

    g_debug = (env = getenv("AUVSYNC_SHIM_DEBUG")) && *env && strcmp(env, "0");

    if (!dladdr((void *)&load_once, &info) || !info.dli_fname || !realpath(info.dli_fname, self)) {
        snprintf(g_err, sizeof g_err, "auvsync-shim: cannot locate own shared object");
        return;
    }
    snprintf(bindir, sizeof bindir, "%s", self);
    s = strrchr(bindir, '/'); *s = 0;
    snprintf(stem, sizeof stem, "%s", s + 1);
    if ((s = strrchr(stem, '.')) && !strcmp(s, ".so")) *s = 0;
    snprintf(cfg, sizeof cfg, "%s/%s.shim.cfg", bindir, stem);
    snprintf(inner, sizeof inner, "%s/%s_pythonfmu.so", bindir, stem);
    dbg("shim=%s inner=%s", self, inner);

    /* --- choose python executable + libpython --- */
    if ((env = getenv("AUVSYNC_FMU_PYTHON")) && *env) {
        snprintf(g_exe, sizeof g_exe, "%s", env);
        if ((env = getenv("AUVSYNC_FMU_LIBPYTHON")) && *env) snprintf(libpy, sizeof libpy, "%s", env);
        else if (!libpython_from_exe(g_exe, libpy, sizeof libpy)) libpy[0] = 0;
        dbg("AUVSYNC_FMU_PYTHON=%s -> libpython=%s", g_exe, *libpy ? libpy : "(not found)");
    } else {
        cfg_get(cfg, "executable", g_exe, sizeof g_exe);
        cfg_get(cfg, "libpython", libpy, sizeof libpy);
        dbg("cfg %s: executable=%s libpython=%s", cfg, g_exe, libpy);
    }
    if (*g_exe && !is_file(g_exe)) {
        dbg("python executable %s does not exist, ignored", g_exe);
        g_exe[0] = 0;
    }

    /* --- make libpython globally visible --- */
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        dbg("libpython already in global scope, reusing it");
    } else {
        void *h = NULL;
        if (is_file(libpy)) {
            h = dlopen(libpy, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
            if (!h) dbg("dlopen(%s): %s", libpy, dlerror());
        }
        if (!h && *g_exe && libpython_from_exe(g_exe, libpy, sizeof libpy)) {
            h = dlopen(libpy, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
            if (!h) dbg("dlopen(%s): %s", libpy, dlerror());
        }
        if (!h) {
            snprintf(libpy, sizeof libpy, "%s", AUVSYNC_SHIM_SONAME);
            h = dlopen(libpy, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
        }
        if (!h) {
            snprintf(g_err, sizeof g_err, "auvsync-shim: cannot load %s: %s "
                     "(set AUVSYNC_FMU_PYTHON=/path/to/python3)", AUVSYNC_SHIM_SONAME, dlerror());
            return;
        }
        dbg("loaded %s RTLD_GLOBAL", libpy);
    }

    /* --- steer the interpreter's home before pythonfmu calls Py_Initialize --- */
    IntVoidFn is_init = (IntVoidFn)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_init && !is_init() && !*g_exe) exe_from_loaded_libpython();
    if (is_init && !is_init() && *g_exe) {
        SetProgNameFn set_name = (SetProgNameFn)dlsym(RTLD_DEFAULT, "Py_SetProgramName");
        DecodeFn decode = (DecodeFn)dlsym(RTLD_DEFAULT, "Py_DecodeLocale");
        wchar_t *w = decode ? decode(g_exe, NULL) : NULL; /* never freed: Python may keep it */
        if (!w && mbstowcs(g_wexe, g_exe, PATH_MAX) != (size_t)-1) { g_wexe[PATH_MAX - 1] = 0; w = g_wexe; }
        if (set_name && w) {
            set_name(w); /* removed in Python 3.13: there the PATH search applies */
            dbg("Py_SetProgramName(%s)", g_exe);
        }
    }

    /* --- the real pythonfmu binary --- */
    g_inner = dlopen(inner, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (!g_inner) {
        snprintf(g_err, sizeof g_err, "auvsync-shim: dlopen(%s): %s", inner, dlerror());
        return;
    }
#define RESOLVE(name, params, args) p_##name = (name##_t)dlsym(g_inner, #name);
    FMI2_STATUS_FUNCS(RESOLVE)
    p_fmi2Instantiate = (fmi2Instantiate_t)dlsym(g_inner, "fmi2Instantiate");
    p_fmi2FreeInstance = (fmi2FreeInstance_t)dlsym(g_inner, "fmi2FreeInstance");
    if (!p_fmi2Instantiate) snprintf(g_err, sizeof g_err, "auvsync-shim: no fmi2Instantiate in %s", inner);
}

static void ensure_loaded(void) { pthread_once(&g_once, load_once); }


/* ---- exported fmi2 functions ------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

/* Process-wide lock shared by all shim copies (each FMU has its own copy, loaded
 * RTLD_LOCAL, so a static mutex is not enough): flock() on the file that provides
 * the Python symbols. flock locks belong to the open file description, so two
 * open()s in one process exclude each other. Needed because pythonfmu guards its
 * Py_Initialize with a per-binary mutex only: two different FMUs instantiated
 * concurrently would run Py_Initialize twice at the same time (segfault). */
static int global_lock(void)
{
    Dl_info li;
    void *sym = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    int fd;
    if (!sym || !dladdr(sym, &li) || !li.dli_fname) return -1;
    fd = open(li.dli_fname, O_RDONLY | O_CLOEXEC);
    if (fd < 0) return -1;
    while (flock(fd, LOCK_EX) != 0)
        if (errno != EINTR) { close(fd); return -1; }
    return fd;
}

static void global_unlock(int fd)
{
    if (fd >= 0) { flock(fd, LOCK_UN); close(fd); }
}

EXPORT Comp fmi2Instantiate(FmiStr name, FmiType type, FmiStr guid, FmiStr res,
                            const Callbacks *cb, FmiBool visible, FmiBool logging)
{
    static const int sigs[] = { SIGINT, SIGPIPE, SIGXFSZ };
    struct sigaction saved[3];
    IntVoidFn is_init;
    Comp c;
    int fd;

    ensure_loaded();
    if (!p_fmi2Instantiate) {
        fprintf(stderr, "%s\n", g_err);
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, ST_FATAL, "logStatusFatal", "%s", g_err);
        return NULL;
    }
    is_init = (IntVoidFn)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (!is_init || is_init()) return p_fmi2Instantiate(name, type, guid, res, cb, visible, logging);

    /* first instantiation in the process: pythonfmu will run Py_Initialize */
    fd = global_lock();
    if (is_init()) { /* another FMU initialised Python while we waited */
        global_unlock(fd);
        return p_fmi2Instantiate(name, type, guid, res, cb, visible, logging);
    }
    /* Py_Initialize installs a SIGINT handler and ignores SIGPIPE/SIGXFSZ;
     * give the host its own dispositions back (opt out: AUVSYNC_FMU_KEEP_SIGNALS=1). */
    int restore = !getenv("AUVSYNC_FMU_KEEP_SIGNALS");
    if (restore)
        for (int i = 0; i < 3; i++) sigaction(sigs[i], NULL, &saved[i]);
    c = p_fmi2Instantiate(name, type, guid, res, cb, visible, logging);
    if (restore)
        for (int i = 0; i < 3; i++) sigaction(sigs[i], &saved[i], NULL);
    global_unlock(fd);
    return c;
}

EXPORT void fmi2FreeInstance(Comp c)
{
    ensure_loaded();
    if (p_fmi2FreeInstance) p_fmi2FreeInstance(c);
}

#define DEFINE_FWD(name, params, args)                                       \
    EXPORT Status name params                                                \
    {                                                                        \
        ensure_loaded();                                                     \
        return p_##name ? p_##name args : ST_ERROR;                          \
    }
FMI2_STATUS_FUNCS(DEFINE_FWD)
