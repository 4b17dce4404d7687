/* replay_host.c - replays recorded inputs into one instance of a C FMU's binary and prints its outputs.
 *
 * The test suite's stand-in for a host on another platform: built for x86-64 Linux (cc), 64-bit ARM Linux
 * (aarch64-linux-gnu-gcc, run under qemu-aarch64) and 64-bit Windows (x86_64-w64-mingw32-gcc, run under wine),
 * for FMI 2.0 (default) or FMI 3.0 (-DREPLAY_FMI3).  It loads the binary with dlopen (LoadLibrary on Windows),
 * instantiates it and makes the calls of the replay file in order: the calls our master made to one instance in a
 * run (tests/replay.py records them).  Every number is read and written as the 16 hex digits of its IEEE 754 bits,
 * so that no decimal conversion of any C library stands between the platforms.
 *
 * usage: replay_host LIBRARY REPLAY_FILE [--check-maps]
 * REPLAY_FILE (whitespace separated), after "token T" (the FMU's GUID / instantiation token):
 *   set VR COUNT INDEX BITS  set element INDEX of the Float64 variable VR of COUNT elements (FMI 2: 1, 0)
 *   seti VR COUNT INDEX INT  the same for an Int32 variable
 *   sete VR 1 0 INT          an FMI 3 Enumeration or Int64 scalar, set through fmi3SetInt64 (FMI 2: as seti)
 *   enter                    (FMI 2: setup experiment at 0,) enter initialisation mode
 *   exit                     exit initialisation mode
 *   get VR COUNT INDEX       print element INDEX of the Float64 variable VR
 *   geti VR COUNT INDEX      print element INDEX of the Integer output VR (FMI 3: Int64), as a double
 *   step T H                 one step from T of size H
 * An element is set by getting the whole variable, changing the element and setting the variable.
 * Output: the bits of every get, a new line after each step.
 * --check-maps (Linux): exit 4 if a libpython is mapped into the process after instantiation (/proc/self/maps).
 * Exit codes: 0 ok, 2 usage or load error, 3 an FMI call failed, 4 libpython mapped.
 */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
static void *load(const char *path) { return (void *)LoadLibraryA(path); }
static void *symbol(void *lib, const char *name) { return (void *)(uintptr_t)GetProcAddress((HMODULE)lib, name); }
#else
#include <dlfcn.h>
static void *load(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(void *lib, const char *name) { return dlsym(lib, name); }
#endif

#define MAXV 8192

typedef void *Inst;
typedef int Status;

static void *sym(void *lib, const char *name) {
    void *s = symbol(lib, name);
    if (s == NULL) {
        fprintf(stderr, "no symbol %s\n", name);
        exit(2);
    }
    return s;
}

static void print_bits(double x) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    printf(" %016llx", (unsigned long long)bits);
}

static double from_bits(const char *text) {
    uint64_t bits = strtoull(text, NULL, 16);
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

#ifdef REPLAY_FMI3
#include <stdbool.h>
typedef void (*LogFn)(void *, Status, const char *, const char *);
static void log_message(void *env, Status status, const char *category, const char *message) {
    (void)env;
    fprintf(stderr, "[status %d %s] %s\n", status, category ? category : "", message);
}
typedef Inst (*InstantiateFn)(const char *, const char *, const char *, bool, bool, bool, bool, const unsigned *, size_t,
                              void *, LogFn, void *);
typedef Status (*EnterInitFn)(Inst, bool, double, double, bool, double);
typedef Status (*DoStepFn)(Inst, double, double, bool, bool *, bool *, bool *, double *);
typedef Status (*GetF64Fn)(Inst, const unsigned *, size_t, double *, size_t);
typedef Status (*SetF64Fn)(Inst, const unsigned *, size_t, const double *, size_t);
typedef Status (*GetI32Fn)(Inst, const unsigned *, size_t, int32_t *, size_t);
typedef Status (*SetI32Fn)(Inst, const unsigned *, size_t, const int32_t *, size_t);
typedef Status (*GetIntOutFn)(Inst, const unsigned *, size_t, int64_t *, size_t);
typedef int64_t IntOut;
#define GET_OUT "fmi3GetInt64"
#define PREFIX "fmi3"
#define GET_F "fmi3GetFloat64"
#define SET_F "fmi3SetFloat64"
#define GET_I "fmi3GetInt32"
#define SET_I "fmi3SetInt32"
#else
typedef void (*LoggerFn)(void *, const char *, Status, const char *, const char *, ...);
static void logger(void *env, const char *name, Status st, const char *cat, const char *msg, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s status %d %s] ", name ? name : "?", st, cat ? cat : "");
    va_start(ap, msg);
    vfprintf(stderr, msg, ap);
    va_end(ap);
    fputc('\n', stderr);
}
typedef struct {
    LoggerFn logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, Status);
    void *componentEnvironment;
} Callbacks;
typedef Inst (*InstantiateFn)(const char *, int, const char *, const char *, const Callbacks *, int, int);
typedef Status (*SetupFn)(Inst, int, double, double, int, double);
typedef Status (*DoStepFn)(Inst, double, double, int);
typedef Status (*GetF64Fn)(Inst, const unsigned *, size_t, double *);
typedef Status (*SetF64Fn)(Inst, const unsigned *, size_t, const double *);
typedef Status (*GetI32Fn)(Inst, const unsigned *, size_t, int32_t *);
typedef Status (*SetI32Fn)(Inst, const unsigned *, size_t, const int32_t *);
typedef Status (*GetIntOutFn)(Inst, const unsigned *, size_t, int32_t *);
typedef int32_t IntOut;
#define GET_OUT "fmi2GetInteger"
#define PREFIX "fmi2"
#define GET_F "fmi2GetReal"
#define SET_F "fmi2SetReal"
#define GET_I "fmi2GetInteger"
#define SET_I "fmi2SetInteger"
#endif
typedef Status (*InstFn)(Inst);
typedef void (*FreeFn)(Inst);

#define CHECK(call)                                                       \
    do {                                                                  \
        Status s_ = (call);                                               \
        if (s_ > 1) {                                                     \
            fprintf(stderr, "%s returned status %d\n", #call, s_);        \
            return 3;                                                     \
        }                                                                 \
    } while (0)

#ifdef REPLAY_FMI3
#define VALUES(n) , (n)
#else
#define VALUES(n)
#endif

#ifndef _WIN32
static int libpython_mapped(void) {
    char line[4096];
    int found = 0;
    FILE *maps = fopen("/proc/self/maps", "r");
    if (maps == NULL) return 0;
    while (fgets(line, sizeof line, maps)) {
        if (strstr(line, "libpython") != NULL) {
            fprintf(stderr, "mapped: %s", line);
            found = 1;
        }
    }
    fclose(maps);
    return found;
}
#endif

int main(int argc, char **argv) {
    static double reals[MAXV];
    static int32_t ints[MAXV];
    char word[64], token[256], text[64];
    int check_maps = argc > 3 && strcmp(argv[3], "--check-maps") == 0;
    FILE *spec;
    void *lib;
    Inst c;
    GetF64Fn get_f;
    SetF64Fn set_f;
    GetI32Fn get_i;
    SetI32Fn set_i;
    DoStepFn step;
    if (argc < 3) {
        fprintf(stderr, "usage: %s LIBRARY REPLAY_FILE [--check-maps]\n", argv[0]);
        return 2;
    }
    if ((lib = load(argv[1])) == NULL) {
        fprintf(stderr, "cannot load %s\n", argv[1]);
        return 2;
    }
    if ((spec = fopen(argv[2], "r")) == NULL || fscanf(spec, "%63s %255s", word, token) != 2 || strcmp(word, "token")) {
        fprintf(stderr, "%s: no token first\n", argv[2]);
        return 2;
    }
    get_f = (GetF64Fn)sym(lib, GET_F);
    set_f = (SetF64Fn)sym(lib, SET_F);
    get_i = (GetI32Fn)sym(lib, GET_I);
    set_i = (SetI32Fn)sym(lib, SET_I);
    step = (DoStepFn)sym(lib, PREFIX "DoStep");
#ifdef REPLAY_FMI3
    c = ((InstantiateFn)sym(lib, "fmi3InstantiateCoSimulation"))("replay", token, "", false, false, false, false, NULL, 0,
                                                                   NULL, log_message, NULL);
#else
    {
        static Callbacks callbacks = {logger, calloc, free, NULL, NULL};
        c = ((InstantiateFn)sym(lib, "fmi2Instantiate"))("replay", 1, token, "", &callbacks, 0, 0);
    }
#endif
    if (c == NULL) {
        fprintf(stderr, "instantiation failed\n");
        return 3;
    }
#ifndef _WIN32
    if (check_maps && libpython_mapped()) return 4;
#else
    (void)check_maps;
#endif
    while (fscanf(spec, "%63s", word) == 1) {
        unsigned vr;
        unsigned long count, index;
        if (!strcmp(word, "enter")) {
#ifdef REPLAY_FMI3
            CHECK(((EnterInitFn)sym(lib, "fmi3EnterInitializationMode"))(c, false, 0.0, 0.0, false, 0.0));
#else
            CHECK(((SetupFn)sym(lib, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0));
            CHECK(((InstFn)sym(lib, "fmi2EnterInitializationMode"))(c));
#endif
            continue;
        }
        if (!strcmp(word, "exit")) {
            CHECK(((InstFn)sym(lib, PREFIX "ExitInitializationMode"))(c));
            continue;
        }
        if (!strcmp(word, "step")) {
            double t, h;
            if (fscanf(spec, "%63s", text) != 1) return 2;
            t = from_bits(text);
            if (fscanf(spec, "%63s", text) != 1) return 2;
            h = from_bits(text);
#ifdef REPLAY_FMI3
            {
                bool event, terminate, early;
                double last;
                CHECK(step(c, t, h, true, &event, &terminate, &early, &last));
            }
#else
            CHECK(step(c, t, h, 1));
#endif
            printf("\n");
            continue;
        }
        if (fscanf(spec, "%u %lu %lu", &vr, &count, &index) != 3 || count > MAXV || index >= count) {
            fprintf(stderr, "%s: bad value reference, count or index\n", word);
            return 2;
        }
        if (!strcmp(word, "get")) {
            CHECK(get_f(c, &vr, 1, reals VALUES(count)));
            print_bits(reals[index]);
        } else if (!strcmp(word, "geti")) {
            static IntOut outs[MAXV];
            CHECK(((GetIntOutFn)sym(lib, GET_OUT))(c, &vr, 1, outs VALUES(count)));
            print_bits((double)outs[index]);
        } else if (!strcmp(word, "set")) {
            if (fscanf(spec, "%63s", text) != 1) return 2;
            if (count > 1) CHECK(get_f(c, &vr, 1, reals VALUES(count)));
            reals[index] = from_bits(text);
            CHECK(set_f(c, &vr, 1, reals VALUES(count)));
        } else if (!strcmp(word, "sete")) {
            long long value;
            if (fscanf(spec, "%lld", &value) != 1) return 2;
#ifdef REPLAY_FMI3
            {
                int64_t wide = (int64_t)value;
                CHECK(((Status(*)(Inst, const unsigned *, size_t, const int64_t *, size_t))sym(lib, "fmi3SetInt64"))(c, &vr, 1, &wide, 1));
            }
#else
            {
                int32_t narrow = (int32_t)value;
                CHECK(set_i(c, &vr, 1, &narrow));
            }
#endif
        } else if (!strcmp(word, "seti")) {
            long value;
            if (fscanf(spec, "%ld", &value) != 1) return 2;
            if (count > 1) CHECK(get_i(c, &vr, 1, ints VALUES(count)));
            ints[index] = (int32_t)value;
            CHECK(set_i(c, &vr, 1, ints VALUES(count)));
        } else {
            fprintf(stderr, "unknown word %s\n", word);
            return 2;
        }
    }
    fclose(spec);
    CHECK(((InstFn)sym(lib, PREFIX "Terminate"))(c));
    ((FreeFn)sym(lib, PREFIX "FreeInstance"))(c);
    return 0;
}
