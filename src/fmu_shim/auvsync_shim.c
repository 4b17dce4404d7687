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
 *       prefix) or given by AUVSYNC_FMU_LIBPYTHON.  Set to a file that does
 *       not exist (either of them), it is an error: the instantiation fails
 *       with a message naming it, rather than running another Python;
 *   <id>.shim.cfg next to the shim ("executable=", "libpython="), when the
 *       build was asked to record one (auvsync build --python PATH); by
 *       default the FMU records none, so that it holds no path of the build
 *       machine;
 *   the user's file $XDG_CONFIG_HOME/auvsync/fmu-python3.X.cfg (an absolute
 *       XDG_CONFIG_HOME, else $HOME/.config/...), the same two keys, written
 *       by every default auvsync build on this machine
 *       (orchestrator/fmus/user_python.py);
 *   the libpython soname on the normal library search path, with the program
 *       name <prefix>/bin/python3.X of the libpython actually loaded.
 * A file hits when its executable or its libpython exists here; one whose
 * paths are all gone (a copied FMU, a removed venv) is passed over.
 * The first fmi2Instantiate in a process is serialised across all shim copies
 * (flock on the libpython file), because pythonfmu guards Py_Initialize per
 * binary only; the SIGINT/SIGPIPE/SIGXFSZ dispositions that Py_Initialize
 * changes are given back to the host (AUVSYNC_FMU_KEEP_SIGNALS=1 keeps them).
 * The inner binary is never unloaded (pythonfmu finalises Python when it is).
 * AUVSYNC_SHIM_DEBUG=1 prints every decision to stderr.
 *
 * Identity.  <id>.shim.cfg also holds "token=", the FMU's GUID (FMI 2) or instantiation token
 * (FMI 3) as its modelDescription.xml states it; an instantiation with another one is refused
 * (NULL, and an error through the host's logger naming both), as FMI 2.0 (2.1.5) and FMI 3.0
 * (2.3.1) ask of an FMU: the host's model description is then not this binary's.
 *
 * Errors.  pythonfmu returns fmi2OK from a Python callback that returned, and fmi2Fatal from one
 * that raised, and Fatal poisons every instance of the FMU in the process.  The slaves catch their
 * own errors (a parameter past its bound, a model computation that failed: auvsync_fmu_support/declare.py)
 * and log them with status Error.  The shim hands the host a logger of its own that passes every
 * message on and notes an Error one; the FMI call during which one came returns fmi2Error (fmi3Error),
 * unless it returned worse.  So a bad value makes its own instance's call fail with Error and a
 * message naming the variable, the value and the bound, and the other instances go on.
 *
 * Fast path.  Each instance the shim returns wraps pythonfmu's component.  A
 * slave built on auvsync_fmu_support.declare offers a table of its Real inputs and
 * outputs (auvsync_fmu_support/shared.py: the layout, the handshake and the rules);
 * with it fmi2SetReal of inputs and fmi2GetReal of current values are
 * served here in C, and fmi2DoStep and the evaluation of stale outputs call
 * two Python methods directly instead of going through pythonfmu.  Anything
 * else, or anything the Python side hands back, is forwarded to pythonfmu.
 *
 * FMI 3 (built with -DAUVSYNC_SHIM_FMI3, for pythonfmu3's binary binaries/x86_64-linux/<id>_pythonfmu.so):
 * the same loading on the first fmi3Instantiate*, and Python initialised by the shim (init_python_here); pythonfmu3's instances are handed to the host as they
 * are, and every fmi3 function is forwarded by a jump, but fmi3GetFloat64, fmi3SetFloat64 and fmi3DoStep,
 * which take the fast path as above for a slave that offered itself (auvsync_fmu_support/fmi3.py: its tables
 * have one slot per array element, and _fast_first the first slot of each value reference).
 *
 * Build: cc -shared -fPIC -O2 -fvisibility=hidden -DAUVSYNC_SHIM_SONAME='"libpython3.11.so.1.0"'
 *        [-DAUVSYNC_SHIM_FMI3] -o <id>.so auvsync_shim.c -ldl -lpthread
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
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
static char g_token[256];        /* the FMU's GUID / instantiation token (.shim.cfg "token="), "" when none */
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

/* why `given` is not this FMU's identity (into msg), or 0 when it is, or the FMU states none */
static int wrong_token(const char *what, const char *given, char *msg, size_t n)
{
    if (!g_token[0] || (given && strcmp(given, g_token) == 0)) return 0;
    snprintf(msg, n, "auvsync-shim: %s %s given at instantiation, but this FMU's is %s "
             "(the model description read is not this FMU's)", what, given ? given : "(null)", g_token);
    return 1;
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
        int k = snprintf(out, n, "%s/%s/%s", prefix, subdirs[i], AUVSYNC_SHIM_SONAME);
        if (k > 0 && (size_t)k < n && is_file(out)) return 1; /* (a path too long for out is no answer) */
    }
    return 0;
}

#ifndef AUVSYNC_SHIM_FMI3 /* the FMI 2 shim resolves these in load_once and exports them below */
/* ---- fmi2 functions returning fmi2Status: name, parameters, arguments ---- */
#define FMI2_FAST_FUNCS(X) \
    X(fmi2Reset, (Comp c), (c)) \
    X(fmi2GetReal, (Comp c, const VR vr[], size_t n, double v[]), (c, vr, n, v)) \
    X(fmi2SetReal, (Comp c, const VR vr[], size_t n, const double v[]), (c, vr, n, v)) \
    X(fmi2DoStep, (Comp c, double t, double h, FmiBool noPrior), (c, t, h, noPrior))

#define FMI2_STATUS_FUNCS(X) \
    X(fmi2SetDebugLogging, (Comp c, FmiBool on, size_t n, const FmiStr cat[]), (c, on, n, cat)) \
    X(fmi2SetupExperiment, (Comp c, FmiBool tolDef, double tol, double t0, FmiBool stopDef, double t1), (c, tolDef, tol, t0, stopDef, t1)) \
    X(fmi2EnterInitializationMode, (Comp c), (c)) \
    X(fmi2ExitInitializationMode, (Comp c), (c)) \
    X(fmi2Terminate, (Comp c), (c)) \
    X(fmi2GetInteger, (Comp c, const VR vr[], size_t n, int v[]), (c, vr, n, v)) \
    X(fmi2GetBoolean, (Comp c, const VR vr[], size_t n, FmiBool v[]), (c, vr, n, v)) \
    X(fmi2GetString, (Comp c, const VR vr[], size_t n, FmiStr v[]), (c, vr, n, v)) \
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
    X(fmi2CancelStep, (Comp c), (c)) \
    X(fmi2GetStatus, (Comp c, const StatusKind k, Status *v), (c, k, v)) \
    X(fmi2GetRealStatus, (Comp c, const StatusKind k, double *v), (c, k, v)) \
    X(fmi2GetIntegerStatus, (Comp c, const StatusKind k, int *v), (c, k, v)) \
    X(fmi2GetBooleanStatus, (Comp c, const StatusKind k, FmiBool *v), (c, k, v)) \
    X(fmi2GetStringStatus, (Comp c, const StatusKind k, FmiStr *v), (c, k, v))

#define DECL_PTR(name, params, args) typedef Status(*name##_t) params; static name##_t p_##name;
FMI2_STATUS_FUNCS(DECL_PTR)
FMI2_FAST_FUNCS(DECL_PTR)
typedef Comp (*fmi2Instantiate_t)(FmiStr, FmiType, FmiStr, FmiStr, const Callbacks *, FmiBool, FmiBool);
typedef void (*fmi2FreeInstance_t)(Comp);
static fmi2Instantiate_t p_fmi2Instantiate;
static fmi2FreeInstance_t p_fmi2FreeInstance;
#endif

/* "python3.11" of the compiled soname "libpython3.11.so.1.0" (0 when it is not of that form) */
static int soname_version(char *ver, size_t n)
{
    const char *so = AUVSYNC_SHIM_SONAME, *dot;
    if (strncmp(so, "lib", 3) || !(dot = strstr(so, ".so"))) return 0;
    snprintf(ver, n, "%.*s", (int)(dot - so - 3), so + 3);
    return 1;
}

/* the user's file of this CPython version (orchestrator/fmus/user_python.py), or 0 when the environment names none */
static int user_file(char *out, size_t n)
{
    const char *xdg = getenv("XDG_CONFIG_HOME"), *home = getenv("HOME");
    char ver[32];
    if (!soname_version(ver, sizeof ver)) return 0;
    if (xdg && xdg[0] == '/') snprintf(out, n, "%s/auvsync/fmu-%s.cfg", xdg, ver);
    else if (home && *home) snprintf(out, n, "%s/.config/auvsync/fmu-%s.cfg", home, ver);
    else return 0;
    return 1;
}

/* executable= and libpython= of `file` into g_exe and libpy, each kept only when it exists here;
 * 1 when one does (the file hits), 0 when the file is missing or names nothing on this machine */
static int python_from(const char *file, char *libpy, size_t n)
{
    char exe[PATH_MAX] = "", lib[PATH_MAX] = "";
    int has_exe = cfg_get(file, "executable", exe, sizeof exe), has_lib = cfg_get(file, "libpython", lib, sizeof lib);
    if (!has_exe && !has_lib) {
        dbg("%s: no interpreter named (or no such file)", file);
        return 0;
    }
    if (!is_file(exe) && !is_file(lib)) {
        dbg("%s: executable=%s libpython=%s, neither on this machine: passed over", file, exe, lib);
        return 0;
    }
    snprintf(g_exe, sizeof g_exe, "%s", is_file(exe) ? exe : "");
    snprintf(libpy, n, "%s", is_file(lib) ? lib : "");
    return 1;
}

/* no executable configured: use <prefix>/bin/python3.X of the libpython actually
 * loaded, so that stdlib and libpython always belong to the same installation */
static void exe_from_loaded_libpython(void)
{
    Dl_info li;
    char dir[PATH_MAX], ver[32], cand[PATH_MAX + 64];
    void *sym = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    char *s;
    if (!sym || !dladdr(sym, &li) || !li.dli_fname || !realpath(li.dli_fname, dir)) return;
    if (!soname_version(ver, sizeof ver)) return;                         /* "python3.11" */
    if ((s = strrchr(dir, '/'))) *s = 0;                                 /* .../lib[/multiarch] */
    for (int up = 0; up < 2; up++) {
        if ((s = strrchr(dir, '/'))) *s = 0; else return;               /* prefix */
        snprintf(cand, sizeof cand, "%s/bin/%s", dir, ver);
        if (is_file(cand) && strlen(cand) < sizeof g_exe) {
            memcpy(g_exe, cand, strlen(cand) + 1);
            dbg("no python configured; using %s (matches loaded %s)", g_exe, li.dli_fname);
            return;
        }
    }
}

/* ---- the fast path: what a Python slave offers (auvsync_fmu_support/shared.py) ---- */
enum { K_SLOW = 0, K_INPUT = 1, K_LIGHT = 3, K_OUTPUT = 4 };
enum { R_DONE = 0, R_DRAIN = 1, R_SLOW = 2 };

typedef void *PyObj;

typedef struct {
    PyObj slave;              /* borrowed: pythonfmu's instance keeps it alive */
    PyObj dict;               /* its __dict__ (borrowed): the variables are plain instance attributes */
    const unsigned char *kind;/* per value reference (the slave's _fast_kinds bytes) */
    PyObj *names;             /* per value reference: attribute name (items of _fast_names) */
    size_t n_vr;
    PyObj refresh, refresh_light, step; /* items of _fast_calls */
    PyObj queue;              /* the slave's log_queue list */
} Fast;

typedef struct {
    Comp inner;               /* pythonfmu's component */
    Fast fast;
    int has_fast;             /* 0: every call goes to pythonfmu */
    char *name;
    Callbacks host;           /* the host's callbacks */
    Callbacks cb;             /* what pythonfmu is given: the host's, with the logger below */
    int failed;               /* an Error message came during the current call */
} Wrap;

#define INNER(c) ((c) ? ((Wrap *)(c))->inner : NULL)

/* the Python C API functions the fast path calls (libpython is global by then) */
static int (*py_is_init)(void);
static int (*py_gil_ensure)(void);
static void (*py_gil_release)(int);
static PyObj (*py_sys_get)(const char *);
static int (*py_sys_set)(const char *, PyObj);
static PyObj (*py_dict_get)(PyObj, PyObj);
static int (*py_dict_set)(PyObj, PyObj, PyObj);
static PyObj (*py_intern)(const char *);
static PyObj (*py_getattr_s)(PyObj, const char *);
static double (*py_float_as)(PyObj);
static PyObj (*py_float_from)(double);
static long (*py_long_as_long)(PyObj);
static unsigned long long (*py_long_as_ull)(PyObj);
static PyObj (*py_call0)(PyObj);
static PyObj (*py_call_args)(PyObj, ...);
static int (*py_is_true)(PyObj);
static long (*py_size)(PyObj);
static char *(*py_bytes_str)(PyObj);
static long (*py_bytes_size)(PyObj);
static PyObj (*py_tuple_item)(PyObj, long);
static long (*py_tuple_size)(PyObj);
static const char *(*py_utf8)(PyObj);
static void (*py_decref)(PyObj);
static PyObj (*py_err_occurred)(void);
static void (*py_err_clear)(void);
static PyObj py_true;
static PyObj s_dirty; /* "_dirty", interned once (a reference kept for the process) */
static int g_fast_ok;

static void resolve_python_api(void)
{
    const char *env = getenv("AUVSYNC_FMU_FAST");
    if (env && (!strcmp(env, "0") || !strcasecmp(env, "no") || !strcasecmp(env, "off") || !strcasecmp(env, "false"))) {
        dbg("AUVSYNC_FMU_FAST=%s: fast path off", env);
        return;
    }
#define PYSYM(var, sym) *(void **)(&var) = dlsym(RTLD_DEFAULT, sym); if (!var) { dbg("no %s: fast path off", sym); return; }
    PYSYM(py_is_init, "Py_IsInitialized")
    PYSYM(py_gil_ensure, "PyGILState_Ensure")
    PYSYM(py_gil_release, "PyGILState_Release")
    PYSYM(py_sys_get, "PySys_GetObject")
    PYSYM(py_sys_set, "PySys_SetObject")
    PYSYM(py_dict_get, "PyDict_GetItem")
    PYSYM(py_dict_set, "PyDict_SetItem")
    PYSYM(py_intern, "PyUnicode_InternFromString")
    PYSYM(py_getattr_s, "PyObject_GetAttrString")
    PYSYM(py_float_as, "PyFloat_AsDouble")
    PYSYM(py_float_from, "PyFloat_FromDouble")
    PYSYM(py_long_as_long, "PyLong_AsLong")
    PYSYM(py_long_as_ull, "PyLong_AsUnsignedLongLong")
    PYSYM(py_call0, "PyObject_CallNoArgs")
    PYSYM(py_call_args, "PyObject_CallFunctionObjArgs")
    PYSYM(py_is_true, "PyObject_IsTrue")
    PYSYM(py_size, "PyObject_Size")
    PYSYM(py_bytes_str, "PyBytes_AsString")
    PYSYM(py_bytes_size, "PyBytes_Size")
    PYSYM(py_tuple_item, "PyTuple_GetItem")
    PYSYM(py_tuple_size, "PyTuple_Size")
    PYSYM(py_utf8, "PyUnicode_AsUTF8")
    PYSYM(py_decref, "Py_DecRef")
    PYSYM(py_err_occurred, "PyErr_Occurred")
    PYSYM(py_err_clear, "PyErr_Clear")
    PYSYM(py_true, "_Py_TrueStruct")
#undef PYSYM
    g_fast_ok = 1;
}

static const char OFFER[] = "_auvsync_fast_offer";

/* forget an offer no shim took (a slave built in-process, or under another host) */
static void clear_offer(void)
{
    int g;
    if (!g_fast_ok || !py_is_init()) return;
    g = py_gil_ensure();
    if (py_sys_get(OFFER)) py_sys_set(OFFER, NULL);
    py_err_clear();
    py_gil_release(g);
}

/* a borrowed attribute of the slave (the slave keeps it: a new reference is dropped at once) */
static PyObj borrowed_attr(PyObj o, const char *name)
{
    PyObj a = py_getattr_s(o, name);
    if (a) py_decref(a);
    return a;
}

/* take the slave pythonfmu just constructed for `name`, if it offered itself (GIL held) */
static int take_offer_locked(Fast *f, const char *name)
{
    PyObj o = py_sys_get(OFFER), kinds, names, calls, iname, owner; /* o: borrowed from sys */
    const char *s;
    long n, i;
    if (!o) return 0;
    iname = borrowed_attr(o, "instance_name");
    s = iname ? py_utf8(iname) : NULL;
    if (!s || !name || strcmp(s, name) != 0) return 0;
    owner = borrowed_attr(o, "_fast_owner");
    if (!owner || py_long_as_ull(owner) != (unsigned long long)pthread_self()) return 0;
    kinds = borrowed_attr(o, "_fast_kinds");
    names = borrowed_attr(o, "_fast_names");
    calls = borrowed_attr(o, "_fast_calls");
    f->queue = borrowed_attr(o, "log_queue");
    if (!kinds || !names || !calls || !f->queue || py_err_occurred()) return 0;
    n = py_bytes_size(kinds);
    if (n < 0 || py_tuple_size(names) != n || py_tuple_size(calls) != 3) return 0;
    f->kind = (const unsigned char *)py_bytes_str(kinds);
    f->names = calloc(n ? (size_t)n : 1, sizeof *f->names);
    if (!f->kind || !f->names) return 0;
    for (i = 0; i < n; i++) {
        f->names[i] = py_tuple_item(names, i);
        if (f->kind[i] != K_SLOW && (!f->names[i] || !py_utf8(f->names[i]))) return 0;
    }
    f->n_vr = (size_t)n;
    f->dict = borrowed_attr(o, "__dict__");
    if (!s_dirty) s_dirty = py_intern("_dirty");
    if (!f->dict || !s_dirty) return 0;
    f->refresh = py_tuple_item(calls, 0);
    f->refresh_light = py_tuple_item(calls, 1);
    f->step = py_tuple_item(calls, 2);
    if (!f->refresh || !f->refresh_light || !f->step) return 0;
    f->slave = o;
    return 1;
}

static int take_offer(Fast *f, const char *name)
{
    int g, ok;
    memset(f, 0, sizeof *f);
    if (!g_fast_ok || !py_is_init()) return 0;
    g = py_gil_ensure();
    ok = take_offer_locked(f, name);
    if (py_sys_get(OFFER)) py_sys_set(OFFER, NULL);
    py_err_clear();
    py_gil_release(g);
    if (!ok) {
        free(f->names);
        memset(f, 0, sizeof *f);
    }
    dbg("instance %s: fast path %s", name ? name : "?", ok ? "on" : "off");
    return ok;
}

static int is_dirty(Fast *f)
{
    PyObj d = py_dict_get(f->dict, s_dirty); /* borrowed */
    if (!d) return -1;
    return d == py_true ? 1 : py_is_true(d);
}

/* 1: served; 0: take pythonfmu's path (nothing was changed that it would not change too); *drained: log messages
 * came while serving (the caller hands them on with an empty call through pythonfmu) */
static int fast_get_f(Fast *f, const VR vr[], size_t n, double v[], int *drained_out)
{
    int full = 0, light = 0, ok = 1, drained = 0, g;
    size_t i;
    if (n && (!vr || !v)) return 0;
    for (i = 0; i < n; i++) {
        unsigned char k;
        if (vr[i] >= f->n_vr || (k = f->kind[vr[i]]) == K_SLOW) return 0;
        full |= k == K_OUTPUT;
        light |= k == K_LIGHT;
    }
    g = py_gil_ensure();
    if (py_size(f->queue) != 0) ok = 0; /* messages waiting: pythonfmu delivers them */
    if (ok && (full || light)) {
        int d = is_dirty(f);
        if (d < 0) ok = 0;
        else if (d) { /* as the slave's lazy getters: evaluate the outputs once */
            PyObj r = py_call0(full ? f->refresh : f->refresh_light);
            if (!r || py_long_as_long(r) != R_DONE) ok = 0; /* it raised: pythonfmu's get raises it again and reports it */
            if (r) py_decref(r);
            if (ok && py_size(f->queue) != 0) drained = 1;
        }
    }
    for (i = 0; ok && i < n; i++) {
        PyObj a = py_dict_get(f->dict, f->names[vr[i]]); /* borrowed; NULL if not an instance attribute */
        if (!a) { ok = 0; break; }
        v[i] = py_float_as(a);
    }
    if (py_err_occurred()) { py_err_clear(); ok = 0; }
    py_gil_release(g);
    *drained_out = ok && drained;
    return ok;
}

static int fast_set_f(Fast *f, const VR vr[], size_t n, const double v[])
{
    int ok = 1, g;
    size_t i;
    if (n && (!vr || !v)) return 0;
    for (i = 0; i < n; i++)
        if (vr[i] >= f->n_vr || f->kind[vr[i]] != K_INPUT) return 0;
    g = py_gil_ensure();
    for (i = 0; i < n && ok; i++) {
        PyObj x = py_float_from(v[i]);
        if (!x || py_dict_set(f->dict, f->names[vr[i]], x) != 0) ok = 0;
        if (x) py_decref(x);
    }
    /* as the slave's own setters: a set input makes the outputs stale */
    if (ok && py_dict_set(f->dict, s_dirty, py_true) != 0) ok = 0;
    if (py_err_occurred()) { py_err_clear(); ok = 0; }
    py_gil_release(g);
    return ok; /* on failure pythonfmu's set writes every value again */
}

/* R_* of the slave's _fast_step, or -1 when the call itself failed */
static int fast_step(Fast *f, double t, double h)
{
    int g = py_gil_ensure(), r = -1;
    PyObj a = py_float_from(t), b = py_float_from(h), res = NULL;
    if (a && b) res = py_call_args(f->step, a, b, NULL);
    if (a) py_decref(a);
    if (b) py_decref(b);
    if (res) {
        r = (int)py_long_as_long(res);
        py_decref(res);
    }
    if (py_err_occurred()) { py_err_clear(); r = -1; }
    py_gil_release(g);
    return r;
}

#ifdef AUVSYNC_SHIM_FMI3
static void resolve_fmi3(const char *inner);
#endif

/* g_exe and libpy from the first source that hits: AUVSYNC_FMU_PYTHON, the FMU's cfg, the user's file (else both
 * empty: the soname on the search path); 0 with g_err set when AUVSYNC_FMU_PYTHON or AUVSYNC_FMU_LIBPYTHON names nothing */
static int choose_python(const char *cfg, char *libpy, size_t n)
{
    char user[PATH_MAX + 64];
    const char *env = getenv("AUVSYNC_FMU_PYTHON"), *lib = getenv("AUVSYNC_FMU_LIBPYTHON");
    if (env && *env) {
        if (!is_file(env)) {
            snprintf(g_err, sizeof g_err, "auvsync-shim: AUVSYNC_FMU_PYTHON=%s is not a file: point it at a python3 "
                     "executable (a venv's bin/python is fine), or unset it", env);
            return 0;
        }
        if (lib && *lib && !is_file(lib)) {
            snprintf(g_err, sizeof g_err, "auvsync-shim: AUVSYNC_FMU_LIBPYTHON=%s is not a file: point it at %s, "
                     "or unset it", lib, AUVSYNC_SHIM_SONAME);
            return 0;
        }
        snprintf(g_exe, sizeof g_exe, "%s", env);
        if (lib && *lib) snprintf(libpy, n, "%s", lib);
        else if (!libpython_from_exe(g_exe, libpy, n)) libpy[0] = 0;
        dbg("python from AUVSYNC_FMU_PYTHON: executable=%s libpython=%s", g_exe, *libpy ? libpy : "(not found)");
    } else if (python_from(cfg, libpy, n)) {
        dbg("python from the FMU's %s: executable=%s libpython=%s", cfg, g_exe, libpy);
    } else if (user_file(user, sizeof user) && python_from(user, libpy, n)) {
        dbg("python from the user file %s: executable=%s libpython=%s", user, g_exe, libpy);
    } else {
        g_exe[0] = libpy[0] = 0;
        dbg("python from the library search path: %s (no AUVSYNC_FMU_PYTHON, none in the FMU, no user file)",
            AUVSYNC_SHIM_SONAME);
    }
    return 1;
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
    if (snprintf(cfg, sizeof cfg, "%s/%s.shim.cfg", bindir, stem) >= (int)sizeof cfg
        || snprintf(inner, sizeof inner, "%s/%s_pythonfmu.so", bindir, stem) >= (int)sizeof inner) {
        snprintf(g_err, sizeof g_err, "auvsync-shim: the path of the FMU's binaries is too long: %s", bindir);
        return;
    }
    dbg("shim=%s inner=%s", self, inner);
    if (cfg_get(cfg, "token", g_token, sizeof g_token)) dbg("token %s", g_token);

    /* --- choose python executable + libpython: the first source that names one here (see the top) --- */
    if (!choose_python(cfg, libpy, sizeof libpy)) return;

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
            char user[PATH_MAX + 64] = "";
            if (!user_file(user, sizeof user)) snprintf(user, sizeof user, "(neither XDG_CONFIG_HOME nor HOME set)");
            snprintf(g_err, sizeof g_err, "auvsync-shim: cannot load %s: %s (no AUVSYNC_FMU_PYTHON, no interpreter "
                     "recorded in the FMU, none usable in %s: run auvsync build on this machine, or set "
                     "AUVSYNC_FMU_PYTHON=/path/to/python3)", AUVSYNC_SHIM_SONAME, dlerror(), user);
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
#ifdef AUVSYNC_SHIM_FMI3
    resolve_fmi3(inner);
#else
#define RESOLVE(name, params, args) p_##name = (name##_t)dlsym(g_inner, #name);
    FMI2_STATUS_FUNCS(RESOLVE)
    FMI2_FAST_FUNCS(RESOLVE)
    resolve_python_api();
    p_fmi2Instantiate = (fmi2Instantiate_t)dlsym(g_inner, "fmi2Instantiate");
    p_fmi2FreeInstance = (fmi2FreeInstance_t)dlsym(g_inner, "fmi2FreeInstance");
    if (!p_fmi2Instantiate) snprintf(g_err, sizeof g_err, "auvsync-shim: no fmi2Instantiate in %s", inner);
#endif
}

static void ensure_loaded(void) { pthread_once(&g_once, load_once); }


/* ---- the first instantiation in a process ---------------------------------- */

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

/* Around the inner instantiation: when it is the first in the process (pythonfmu will run
 * Py_Initialize), the process-wide lock, and the host's signal dispositions kept.
 * Py_Initialize installs a SIGINT handler and ignores SIGPIPE/SIGXFSZ; the host gets its own
 * dispositions back (opt out: AUVSYNC_FMU_KEEP_SIGNALS=1). */
typedef struct { int first, fd, restore; struct sigaction saved[3]; } Guard;

#ifdef AUVSYNC_SHIM_FMI3
/* pythonfmu3 names the interpreter "./PythonFMU" (its own Py_SetProgramName right before its Py_Initialize),
 * which would undo the program name chosen in load_once: its home would be the libpython's build prefix, never
 * the chosen venv.  So for FMI 3 the shim initialises Python itself, here (under the guard), and releases the
 * GIL; pythonfmu3 then finds Python initialised and leaves it as it is (every call of its takes the GIL). */
static void init_python_here(void)
{
    void (*init)(void) = (void (*)(void))dlsym(RTLD_DEFAULT, "Py_Initialize");
    void *(*save)(void) = (void *(*)(void))dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
    if (!init || !save) return;
    init();
    save();
    dbg("Py_Initialize by the shim (program name %s)", *g_exe ? g_exe : "(default)");
}
#endif
static const int g_sigs[] = { SIGINT, SIGPIPE, SIGXFSZ };

static void guard_begin(Guard *g)
{
    IntVoidFn is_init = (IntVoidFn)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    g->first = 0;
    if (!is_init || is_init()) return;
    g->fd = global_lock();
    if (is_init()) { /* another FMU initialised Python while we waited */
        global_unlock(g->fd);
        return;
    }
    g->first = 1;
    g->restore = !getenv("AUVSYNC_FMU_KEEP_SIGNALS");
    if (g->restore)
        for (int i = 0; i < 3; i++) sigaction(g_sigs[i], NULL, &g->saved[i]);
#ifdef AUVSYNC_SHIM_FMI3
    init_python_here();
#endif
}

static void guard_end(Guard *g)
{
    if (!g->first) return;
    if (g->restore)
        for (int i = 0; i < 3; i++) sigaction(g_sigs[i], &g->saved[i], NULL);
    global_unlock(g->fd);
}

#ifndef AUVSYNC_SHIM_FMI3
/* ---- the fast path of the fmi2 functions ---- */
static void drop_fast(Wrap *w)
{
    w->has_fast = 0;
    free(w->fast.names);
    memset(&w->fast, 0, sizeof w->fast);
}

/* an empty fmi2GetReal through pythonfmu: it hands the slave's log messages to the host */
static void drain(Wrap *w)
{
    VR vr = 0;
    double v = 0.0;
    if (p_fmi2GetReal) p_fmi2GetReal(w->inner, &vr, 0, &v);
}

static int fast_get(Wrap *w, const VR vr[], size_t n, double v[])
{
    int drained = 0, ok;
    if (!w->has_fast) return 0;
    ok = fast_get_f(&w->fast, vr, n, v, &drained);
    if (drained) drain(w);
    return ok;
}

static int fast_set(Wrap *w, const VR vr[], size_t n, const double v[])
{
    return w->has_fast && fast_set_f(&w->fast, vr, n, v);
}

/* ---- exported fmi2 functions ------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static Comp instantiate(FmiStr name, FmiType type, FmiStr guid, FmiStr res,
                        const Callbacks *cb, FmiBool visible, FmiBool logging)
{
    Guard g;
    Comp c;
    guard_begin(&g);
    c = p_fmi2Instantiate(name, type, guid, res, cb, visible, logging);
    guard_end(&g);
    return c;
}

/* the logger pythonfmu is given: the message to the host's logger as pythonfmu gives it (its text, already
 * formatted, with no arguments: a Python host's logger does not format), an Error one noted (see Errors above) */
static void shim_logger(CompEnv env, FmiStr name, Status st, FmiStr cat, FmiStr msg, ...)
{
    Wrap *w = env;
    if (!w) return;
    if (st == ST_ERROR) w->failed = 1;
    if (w->host.logger) w->host.logger(w->host.componentEnvironment, name, st, cat, msg);
}

/* the status of a call: Error when an Error message came during it (unless it returned worse) */
static Status settle(Wrap *w, Status st)
{
    if (w && w->failed) {
        w->failed = 0;
        if (st < ST_ERROR) st = ST_ERROR;
    }
    return st;
}

EXPORT Comp fmi2Instantiate(FmiStr name, FmiType type, FmiStr guid, FmiStr res,
                            const Callbacks *cb, FmiBool visible, FmiBool logging)
{
    Wrap *w;
    Comp c;
    char msg[640];

    ensure_loaded();
    if (!p_fmi2Instantiate) {
        fprintf(stderr, "%s\n", g_err);
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, ST_FATAL, "logStatusFatal", "%s", g_err);
        return NULL;
    }
    if (wrong_token("GUID", guid, msg, sizeof msg)) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, ST_ERROR, "logStatusError", "%s", msg);
        return NULL;
    }
    w = calloc(1, sizeof *w);
    if (!w) return NULL;
    w->name = strdup(name ? name : "");
    if (cb) {
        w->host = *cb;
        w->cb = *cb;
        w->cb.logger = shim_logger;
        w->cb.componentEnvironment = w;
        w->cb.stepFinished = NULL; /* (no asynchronous doStep) */
    }
    clear_offer();
    c = instantiate(name, type, guid, res, cb ? &w->cb : NULL, visible, logging);
    w->failed = 0;
    if (!c) {
        free(w->name);
        free(w);
        return NULL;
    }
    w->inner = c;
    w->has_fast = take_offer(&w->fast, name);
    return w;
}

EXPORT void fmi2FreeInstance(Comp c)
{
    Wrap *w = c;
    ensure_loaded();
    if (!w) return;
    drop_fast(w);
    if (p_fmi2FreeInstance) p_fmi2FreeInstance(w->inner);
    free(w->name);
    free(w);
}

EXPORT Status fmi2Reset(Comp c)
{
    Wrap *w = c;
    Status st;
    ensure_loaded();
    if (!p_fmi2Reset) return ST_ERROR;
    if (!w) return p_fmi2Reset(NULL);
    drop_fast(w); /* pythonfmu replaces the slave object: what it offered goes with the old one */
    clear_offer();
    st = p_fmi2Reset(w->inner);
    w->has_fast = take_offer(&w->fast, w->name);
    return settle(w, st);
}

EXPORT Status fmi2GetReal(Comp c, const VR vr[], size_t n, double v[])
{
    ensure_loaded();
    if (!p_fmi2GetReal) return ST_ERROR;
    if (c && fast_get((Wrap *)c, vr, n, v)) return settle(c, 0);
    return settle(c, p_fmi2GetReal(INNER(c), vr, n, v));
}

EXPORT Status fmi2SetReal(Comp c, const VR vr[], size_t n, const double v[])
{
    ensure_loaded();
    if (!p_fmi2SetReal) return ST_ERROR;
    if (c && fast_set((Wrap *)c, vr, n, v)) return settle(c, 0);
    return settle(c, p_fmi2SetReal(INNER(c), vr, n, v));
}

EXPORT Status fmi2DoStep(Comp c, double t, double h, FmiBool noPrior)
{
    Wrap *w = c;
    ensure_loaded();
    if (!p_fmi2DoStep) return ST_ERROR;
    if (w && w->has_fast) {
        int r = fast_step(&w->fast, t, h);
        if (r == R_DONE) return settle(w, 0);
        if (r == R_DRAIN) { drain(w); return settle(w, 0); }
        if (r < 0) return ST_ERROR; /* cannot happen: step() catches everything; never step twice */
        /* R_SLOW: pythonfmu's doStep takes it (a pending exception is raised there) */
    }
    return settle(w, p_fmi2DoStep(INNER(c), t, h, noPrior));
}

#define DEFINE_FWD(name, params, args)                                       \
    EXPORT Status name params                                                \
    {                                                                        \
        Wrap *w_ = c;                                                        \
        ensure_loaded();                                                     \
        c = INNER(c);                                                        \
        return p_##name ? settle(w_, p_##name args) : ST_ERROR;              \
    }
FMI2_STATUS_FUNCS(DEFINE_FWD)

#else /* AUVSYNC_SHIM_FMI3: the shim of a pythonfmu3 (FMI 3.0) FMU */

/* The same loading as for FMI 2 (load_once, the first-instantiation guard): the instantiation
 * functions are C wrappers that load the inner binary first; fmi3GetFloat64, fmi3SetFloat64 and
 * fmi3DoStep take the fast path (below); fmi3FreeInstance and fmi3Reset drop it; every other fmi3
 * function is a jump through a pointer to pythonfmu3's function of that name (the arguments stay
 * in their registers and stack slots, whatever the signature), a function answering fmi3Error
 * until the inner binary is loaded (and for one it lacks). */
#if !defined(__x86_64__)
#error "the FMI 3 shim forwards with x86-64 jumps"
#endif
#include <stdbool.h>

#define FMI3_FORWARDED(X) \
    X(fmi3SetDebugLogging) \
    X(fmi3EnterEventMode) \
    X(fmi3GetFloat32) X(fmi3GetInt8) X(fmi3GetUInt8) X(fmi3GetInt16) X(fmi3GetUInt16) \
    X(fmi3GetUInt32) X(fmi3GetUInt64) X(fmi3GetBoolean) \
    X(fmi3GetBinary) X(fmi3GetClock) \
    X(fmi3SetFloat32) X(fmi3SetInt8) X(fmi3SetUInt8) X(fmi3SetInt16) X(fmi3SetUInt16) \
    X(fmi3SetUInt32) X(fmi3SetUInt64) X(fmi3SetBoolean) \
    X(fmi3SetBinary) X(fmi3SetClock) \
    X(fmi3GetNumberOfVariableDependencies) X(fmi3GetVariableDependencies) \
    X(fmi3GetFMUState) X(fmi3SetFMUState) X(fmi3FreeFMUState) X(fmi3SerializedFMUStateSize) \
    X(fmi3SerializeFMUState) X(fmi3DeserializeFMUState) \
    X(fmi3GetDirectionalDerivative) X(fmi3GetAdjointDerivative) \
    X(fmi3EnterConfigurationMode) X(fmi3ExitConfigurationMode) \
    X(fmi3GetIntervalDecimal) X(fmi3GetIntervalFraction) X(fmi3GetShiftDecimal) X(fmi3GetShiftFraction) \
    X(fmi3SetIntervalDecimal) X(fmi3SetIntervalFraction) X(fmi3SetShiftDecimal) X(fmi3SetShiftFraction) \
    X(fmi3EvaluateDiscreteStates) X(fmi3UpdateDiscreteStates) \
    X(fmi3EnterContinuousTimeMode) X(fmi3CompletedIntegratorStep) X(fmi3SetTime) X(fmi3SetContinuousStates) \
    X(fmi3GetContinuousStateDerivatives) X(fmi3GetEventIndicators) X(fmi3GetContinuousStates) \
    X(fmi3GetNominalsOfContinuousStates) X(fmi3GetNumberOfEventIndicators) X(fmi3GetNumberOfContinuousStates) \
    X(fmi3EnterStepMode) X(fmi3GetOutputDerivatives) X(fmi3ActivateModelPartition)

static int fmi3_error(void) { return 3; /* fmi3Error */ }

/* the functions through which the slave's errors reach the host (see Errors above): C wrappers */
#define FMI3_SETTLED(X) \
    X(fmi3EnterInitializationMode, (Inst3 c), (c)) \
    X(fmi3ExitInitializationMode, (Inst3 c), (c)) \
    X(fmi3Terminate, (Inst3 c), (c)) \
    X(fmi3GetInt32, (Inst3 c, const VR vr[], size_t nvr, int32_t v[], size_t n), (c, vr, nvr, v, n)) \
    X(fmi3GetInt64, (Inst3 c, const VR vr[], size_t nvr, int64_t v[], size_t n), (c, vr, nvr, v, n)) \
    X(fmi3GetString, (Inst3 c, const VR vr[], size_t nvr, const char *v[], size_t n), (c, vr, nvr, v, n)) \
    X(fmi3SetInt32, (Inst3 c, const VR vr[], size_t nvr, const int32_t v[], size_t n), (c, vr, nvr, v, n)) \
    X(fmi3SetInt64, (Inst3 c, const VR vr[], size_t nvr, const int64_t v[], size_t n), (c, vr, nvr, v, n)) \
    X(fmi3SetString, (Inst3 c, const VR vr[], size_t nvr, const char *const v[], size_t n), (c, vr, nvr, v, n))

#define DEFINE_JUMP(name)                                                                   \
    __attribute__((visibility("hidden"), used)) void *p3_##name = (void *)fmi3_error;       \
    __asm__(".text\n.globl " #name "\n.type " #name ", @function\n" #name ":\n"             \
            "\tjmp *p3_" #name "(%rip)\n.size " #name ", .-" #name "\n");
FMI3_FORWARDED(DEFINE_JUMP)

typedef void *Inst3;
typedef void (*Log3)(void *env, int status, const char *category, const char *message);

/* what pythonfmu3 is given as an instance's environment: the host's, with its logger; and an Error noted */
typedef struct Env3 {
    void *env;
    Log3 log;
    Inst3 inner;
    int failed;
    struct Env3 *next;
} Env3;
static Env3 *g_env3[1024];
static pthread_mutex_t g_env3_lock = PTHREAD_MUTEX_INITIALIZER;

static void shim_log3(void *env, int status, const char *category, const char *message)
{
    Env3 *e = env;
    if (!e) return;
    if (status == 3 /* fmi3Error */) e->failed = 1;
    if (e->log) e->log(e->env, status, category, message);
}

static Env3 *env3_find(Inst3 c)
{
    Env3 *e;
    if (!c) return NULL;
    pthread_mutex_lock(&g_env3_lock);
    for (e = g_env3[((uintptr_t)c >> 4) % 1024]; e && e->inner != c; e = e->next) ;
    pthread_mutex_unlock(&g_env3_lock);
    return e;
}

static void env3_keep(Env3 *e, Inst3 c)
{
    size_t b = ((uintptr_t)c >> 4) % 1024;
    e->inner = c;
    pthread_mutex_lock(&g_env3_lock);
    e->next = g_env3[b];
    g_env3[b] = e;
    pthread_mutex_unlock(&g_env3_lock);
}

static void env3_drop(Inst3 c)
{
    Env3 **p, *e = NULL;
    pthread_mutex_lock(&g_env3_lock);
    for (p = &g_env3[((uintptr_t)c >> 4) % 1024]; *p; p = &(*p)->next)
        if ((*p)->inner == c) { e = *p; *p = e->next; break; }
    pthread_mutex_unlock(&g_env3_lock);
    free(e);
}

/* the status of a call of instance c: fmi3Error when an Error message came during it (unless it returned worse) */
static int settle3(Inst3 c, int st)
{
    Env3 *e = env3_find(c);
    if (e && e->failed) {
        e->failed = 0;
        if (st < 3) st = 3;
    }
    return st;
}

#define DECL_SETTLED(name, params, args) typedef int (*name##_t) params; static name##_t p3s_##name;
FMI3_SETTLED(DECL_SETTLED)
#define DEFINE_SETTLED(name, params, args) \
    EXPORT int name params { return p3s_##name ? settle3(c, p3s_##name args) : 3; }
FMI3_SETTLED(DEFINE_SETTLED)
typedef Inst3 (*InstCS_t)(const char *, const char *, const char *, bool, bool, bool, bool,
                          const unsigned int *, size_t, void *, Log3, void *);
typedef Inst3 (*InstME_t)(const char *, const char *, const char *, bool, bool, void *, Log3);
static InstCS_t p3_cs;
static InstME_t p3_me;

/* ---- FMI 3 fast path: the calls of the fmi2 shim's fast path, per element -------------------- */
typedef void (*Free3_t)(Inst3);
typedef int (*Reset3_t)(Inst3);
typedef int (*Get3_t)(Inst3, const VR *, size_t, double *, size_t);
typedef int (*Set3_t)(Inst3, const VR *, size_t, const double *, size_t);
typedef int (*Step3_t)(Inst3, double, double, bool, bool *, bool *, bool *, double *);
static Free3_t p3_free;
static Reset3_t p3_reset;
static Get3_t p3_get;
static Set3_t p3_set;
static Step3_t p3_step;

/* The instances whose slave offered its tables: pythonfmu3's instance pointers are passed to the
 * host as they are (every other function is a plain jump), so the shim finds them here. */
typedef struct Reg {
    Inst3 inner;
    Fast fast;
    size_t *first;            /* per value reference: its first element slot; first[n] = number of slots */
    size_t n_vr3;
    struct Reg *next;
} Reg;
#define REG_BUCKETS 1024
static Reg *g_reg[REG_BUCKETS];
static pthread_mutex_t g_reg_lock = PTHREAD_MUTEX_INITIALIZER;
static size_t reg_bucket(Inst3 c) { return ((uintptr_t)c >> 4) % REG_BUCKETS; }

static Reg *reg_find(Inst3 c)
{
    Reg *r;
    if (!c) return NULL;
    pthread_mutex_lock(&g_reg_lock);
    for (r = g_reg[reg_bucket(c)]; r && r->inner != c; r = r->next) ;
    pthread_mutex_unlock(&g_reg_lock);
    return r;
}

static void reg_drop(Inst3 c)
{
    Reg **p, *r = NULL;
    pthread_mutex_lock(&g_reg_lock);
    for (p = &g_reg[reg_bucket(c)]; *p; p = &(*p)->next)
        if ((*p)->inner == c) { r = *p; *p = r->next; break; }
    pthread_mutex_unlock(&g_reg_lock);
    if (r) { free(r->fast.names); free(r->first); free(r); }
}

/* the offer of the slave pythonfmu3 just constructed for `name`, with its element slots (_fast_first) */
static void reg_take(Inst3 c, const char *name)
{
    Reg *r = calloc(1, sizeof *r);
    PyObj first;
    long n, i;
    int g, ok;
    if (!r) return;
    r->inner = c;
    if (!take_offer(&r->fast, name)) { free(r); return; }
    g = py_gil_ensure();
    first = borrowed_attr(r->fast.slave, "_fast_first");
    n = first ? py_tuple_size(first) : -1;
    ok = n >= 1 && (r->first = calloc((size_t)n, sizeof *r->first)) != NULL;
    for (i = 0; ok && i < n; i++) {
        long v = py_long_as_long(py_tuple_item(first, i));
        if (v < 0 || (size_t)v > r->fast.n_vr) ok = 0;
        else r->first[i] = (size_t)v;
    }
    if (ok && r->first[n - 1] != r->fast.n_vr) ok = 0;
    if (py_err_occurred()) { py_err_clear(); ok = 0; }
    py_gil_release(g);
    if (!ok) {
        dbg("instance %s: no element table, fast path off", name ? name : "?");
        free(r->fast.names); free(r->first); free(r);
        return;
    }
    r->n_vr3 = (size_t)n - 1;
    pthread_mutex_lock(&g_reg_lock);
    r->next = g_reg[reg_bucket(c)];
    g_reg[reg_bucket(c)] = r;
    pthread_mutex_unlock(&g_reg_lock);
}

/* the element slots of a call (vrs -> their elements, in order); 0 when one is unknown or the count differs */
static int slots_of(Reg *r, const VR vr[], size_t nvr, size_t n_values, VR *slots)
{
    size_t i, k = 0, j;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= r->n_vr3) return 0;
        for (j = r->first[vr[i]]; j < r->first[vr[i] + 1]; j++) {
            if (k == n_values) return 0;
            slots[k++] = (VR)j;
        }
    }
    return k == n_values;
}

#define SLOTS_ON_STACK 4096

EXPORT int fmi3GetFloat64(Inst3 c, const VR vr[], size_t nvr, double v[], size_t n_values)
{
    Reg *r = reg_find(c);
    if (r && n_values <= SLOTS_ON_STACK) {
        VR slots[SLOTS_ON_STACK];
        int drained = 0;
        if (slots_of(r, vr, nvr, n_values, slots) && fast_get_f(&r->fast, slots, n_values, v, &drained)) {
            if (drained) { VR none = 0; double x = 0.0; p3_get(c, &none, 0, &x, 0); } /* pythonfmu3 hands the messages on */
            return settle3(c, 0);
        }
    }
    return p3_get ? settle3(c, p3_get(c, vr, nvr, v, n_values)) : 3;
}

EXPORT int fmi3SetFloat64(Inst3 c, const VR vr[], size_t nvr, const double v[], size_t n_values)
{
    Reg *r = reg_find(c);
    if (r && n_values <= SLOTS_ON_STACK) {
        VR slots[SLOTS_ON_STACK];
        if (slots_of(r, vr, nvr, n_values, slots) && fast_set_f(&r->fast, slots, n_values, v)) return 0;
    }
    return p3_set ? settle3(c, p3_set(c, vr, nvr, v, n_values)) : 3;
}

EXPORT int fmi3DoStep(Inst3 c, double t, double h, bool no_prior, bool *event, bool *terminate, bool *early, double *last)
{
    Reg *r = reg_find(c);
    if (!p3_step) return 3;
    if (r) {
        int res = fast_step(&r->fast, t, h);
        if (res == R_DONE || res == R_DRAIN) {
            if (res == R_DRAIN) { VR none = 0; double x = 0.0; p3_get(c, &none, 0, &x, 0); }
            if (event) *event = false;
            if (terminate) *terminate = false;
            if (early) *early = false;
            if (last) *last = t + h;
            return settle3(c, 0);
        }
        if (res < 0) return 3; /* cannot happen: the step catches everything; never step twice */
        /* R_SLOW: pythonfmu3's doStep takes it (a pending exception is raised there) */
    }
    return settle3(c, p3_step(c, t, h, no_prior, event, terminate, early, last));
}

EXPORT void fmi3FreeInstance(Inst3 c)
{
    if (c) reg_drop(c);
    if (p3_free) p3_free(c);
    if (c) env3_drop(c); /* (pythonfmu3 may log while it frees) */
}

EXPORT int fmi3Reset(Inst3 c)
{
    if (c) reg_drop(c); /* pythonfmu3 constructs the slave anew: what the old one offered goes with it */
    return p3_reset ? settle3(c, p3_reset(c)) : 3;
}

static void resolve_fmi3(const char *inner)
{
    void *f;
#define RESOLVE3(name) if ((f = dlsym(g_inner, #name))) p3_##name = f;
    FMI3_FORWARDED(RESOLVE3)
#define RESOLVE_SETTLED(name, params, args) p3s_##name = (name##_t)dlsym(g_inner, #name);
    FMI3_SETTLED(RESOLVE_SETTLED)
    p3_cs = (InstCS_t)dlsym(g_inner, "fmi3InstantiateCoSimulation");
    p3_me = (InstME_t)dlsym(g_inner, "fmi3InstantiateModelExchange");
    p3_free = (Free3_t)dlsym(g_inner, "fmi3FreeInstance");
    p3_reset = (Reset3_t)dlsym(g_inner, "fmi3Reset");
    p3_get = (Get3_t)dlsym(g_inner, "fmi3GetFloat64");
    p3_set = (Set3_t)dlsym(g_inner, "fmi3SetFloat64");
    p3_step = (Step3_t)dlsym(g_inner, "fmi3DoStep");
    resolve_python_api();
    if (!p3_cs) snprintf(g_err, sizeof g_err, "auvsync-shim: no fmi3InstantiateCoSimulation in %s", inner);
}

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

static int loaded3(void *env, Log3 log)
{
    ensure_loaded();
    if (p3_cs) return 1;
    fprintf(stderr, "%s\n", g_err);
    if (log) log(env, 4 /* fmi3Fatal */, "logStatusFatal", g_err);
    return 0;
}

EXPORT Inst3 fmi3InstantiateCoSimulation(const char *name, const char *token, const char *res, bool visible,
                                         bool logging, bool event_mode, bool early_return,
                                         const unsigned int required[], size_t n_required, void *env,
                                         Log3 log, void *intermediate)
{
    Guard g;
    Inst3 c;
    Env3 *e;
    char msg[640];
    if (!loaded3(env, log)) return NULL;
    if (wrong_token("instantiation token", token, msg, sizeof msg)) {
        if (log) log(env, 3 /* fmi3Error */, "logStatusError", msg);
        return NULL;
    }
    e = calloc(1, sizeof *e);
    if (!e) return NULL;
    e->env = env;
    e->log = log;
    clear_offer();
    guard_begin(&g);
    c = p3_cs(name, token, res, visible, logging, event_mode, early_return, required, n_required, e, shim_log3, intermediate);
    guard_end(&g);
    if (!c) { free(e); return NULL; }
    e->failed = 0;
    env3_keep(e, c);
    reg_take(c, name);
    return c;
}

EXPORT Inst3 fmi3InstantiateModelExchange(const char *name, const char *token, const char *res, bool visible,
                                          bool logging, void *env, Log3 log)
{
    Guard g;
    Inst3 c;
    Env3 *e;
    char msg[640];
    if (!loaded3(env, log) || !p3_me) return NULL;
    if (wrong_token("instantiation token", token, msg, sizeof msg)) {
        if (log) log(env, 3 /* fmi3Error */, "logStatusError", msg);
        return NULL;
    }
    e = calloc(1, sizeof *e);
    if (!e) return NULL;
    e->env = env;
    e->log = log;
    guard_begin(&g);
    c = p3_me(name, token, res, visible, logging, e, shim_log3);
    guard_end(&g);
    if (!c) { free(e); return NULL; }
    env3_keep(e, c);
    return c;
}

EXPORT Inst3 fmi3InstantiateScheduledExecution(void) { return NULL; /* pythonfmu3 has none */ }

#endif /* AUVSYNC_SHIM_FMI3 */
