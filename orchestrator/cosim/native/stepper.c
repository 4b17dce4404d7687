/* stepper.c - the master's stepping loop in C, for blocks of communication steps.
 *
 * Part of auvsync (orchestrator/cosim/native/__init__.py builds and loads it).
 * The master in Python prepares, once per run, the calls of one step - the
 * fmi2DoStep of every instance in order, the fmi2SetReal of inputs driven by
 * functions of time (values evaluated in Python for the block), the
 * fmi2GetReal/fmi2SetReal of the exchange (each source read, each input
 * set, in dependency order or all reads first), and the fmi2GetReal of the
 * recorded outputs into one row (the Integer ones with fmi2GetInteger,
 * converted to doubles) -
 * as tables of FMI function pointers (those fmpy loaded) with their
 * arguments.  auvsync_run_steps() makes those calls for steps k0 .. k1-1,
 * copies each recorded row into a block, and returns at the first failed
 * call or a full block.  Nothing here knows a model: these are plain FMI
 * 2.0 calls, the same as the Python loop's, in the same order.
 *
 * An FMI 3 instance's calls (orchestrator/cosim/fmi3.py) are made here too:
 * its array elements are moved between the master's buffer and the whole
 * arrays (fmi3GetFloat64/fmi3SetFloat64 with nValues) through a table of
 * positions, as the Python side does; a set sets whole arrays, the other
 * elements at the values they were last set to (kept per variable, shared
 * with the Python side); fmi3DoStep with its out arguments.
 */
#include <stdbool.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

typedef int (*GetFn)(void *, const unsigned int *, size_t, double *);
typedef int (*GetIntFn)(void *, const unsigned int *, size_t, int *);
typedef int (*SetFn)(void *, const unsigned int *, size_t, const double *);
typedef int (*StepFn)(void *, double, double, int);
typedef int (*Get3Fn)(void *, const unsigned int *, size_t, double *, size_t);
typedef int (*Set3Fn)(void *, const unsigned int *, size_t, const double *, size_t);
typedef int (*Step3Fn)(void *, double, double, bool, bool *, bool *, bool *, double *);

struct Span {
    double *shadow;           /* the values the variable was last set to (shared by every set of it) */
    size_t offset, size;
};

typedef struct {
    void *fn;                 /* fmi2GetReal or fmi2SetReal of the instance's FMU */
    void *comp;               /* the instance */
    const unsigned int *vrs;
    size_t n;
    double *buf;
    int set;                  /* 0: get into buf, 1: set from buf, 2: fmi2GetInteger into raw (ints), copied into buf as doubles */
    int pad;
    long stride;              /* step j of the block uses buf + j * stride (0: always buf) */
    const unsigned char *mask;/* NULL, or per step j of the block: 0 skips the call (an input that keeps its value) */
    long fmi3;                /* 1: fn is fmi3GetFloat64/fmi3SetFloat64 of the arrays below */
    const unsigned int *vrs3; /* FMI 3: the variables (whole arrays) */
    size_t nvr3;
    double *raw;              /* FMI 3: their values, n_values of them; set 2: n ints */
    size_t n_values;
    const size_t *picks;      /* FMI 3: element i of buf is raw[picks[i]] */
    const struct Span *spans; /* FMI 3 set: each variable's values as last set, and where they go in raw */
    size_t n_spans;
} Op;

typedef struct {
    void *fn;                 /* fmi2DoStep, or fmi3DoStep */
    void *comp;
    long fmi3;
} Step;

static int call3(const Op *o, double *buf)
{
    size_t i;
    int st;
    if (!o->set) {
        st = ((Get3Fn)o->fn)(o->comp, o->vrs3, o->nvr3, o->raw, o->n_values);
        if (st <= 1)
            for (i = 0; i < o->n; i++) buf[i] = o->raw[o->picks[i]];
        return st;
    }
    for (i = 0; i < o->n_spans; i++)
        memcpy(o->raw + o->spans[i].offset, o->spans[i].shadow, o->spans[i].size * sizeof(double));
    for (i = 0; i < o->n; i++) o->raw[o->picks[i]] = buf[i];
    st = ((Set3Fn)o->fn)(o->comp, o->vrs3, o->nvr3, o->raw, o->n_values);
    if (st <= 1)
        for (i = 0; i < o->n_spans; i++)
            memcpy(o->spans[i].shadow, o->raw + o->spans[i].offset, o->spans[i].size * sizeof(double));
    return st;
}

/* An FMI 2 instance's Integer (or Enumeration) outputs read as the recorded doubles: fmi2GetInteger, then each int
 * converted (exactly) into buf; buf is left as it was when the call fails. */
static int get_integers(const Op *o, double *buf)
{
    int *ints = (int *)o->raw;
    int st = ((GetIntFn)o->fn)(o->comp, o->vrs, o->n, ints);
    if (st <= 1)
        for (size_t i = 0; i < o->n; i++) buf[i] = (double)ints[i];
    return st;
}

enum { FAILED_NONE = 0, FAILED_STEP = 1, FAILED_EXCHANGE = 2, FAILED_RECORD = 3, FAILED_SIGNAL = 4 };

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int run_ops(const Op *ops, int n, long j, long *failed, int phase, volatile long *mark)
{
    for (int i = 0; i < n; i++) {
        const Op *o = &ops[i];
        double *buf = o->buf + j * o->stride;
        int st;
        if (o->mask && !o->mask[j]) continue;
        mark[1] = phase;
        mark[2] = i;
        if (o->fmi3)
            st = call3(o, buf);
        else if (o->set == 2)
            st = get_integers(o, buf);
        else
            st = o->set ? ((SetFn)o->fn)(o->comp, o->vrs, o->n, buf) : ((GetFn)o->fn)(o->comp, o->vrs, o->n, buf);
        if (st > 1) {
            failed[0] = phase;
            failed[1] = i;
            failed[2] = st;
            return 0;
        }
    }
    return 1;
}

/* Steps k0 .. k1-1 (communication points times[k] -> times[k] + h).  After
 * the doSteps of step k the signal inputs are set (row k - k0 of their
 * block), then the exchange runs; if record_at[k + 1], the record calls fill `row`
 * and it is copied to rows[n_rows] (with row_steps[n_rows] = k + 1).
 * Returns the number of the first step not completed: k1, or earlier when a
 * call failed (failed[0..2] = phase, index of the call, its status; step k's
 * doStep failed, or its exchange or row) or the block of rows_cap rows is full.
 * *n_rows: rows copied (counted on from its value at the call, and kept up to date after each row); spent[0..2] += seconds in the doSteps, the exchange, the record calls.
 * Before each call mark[0..2] = step, phase, index of the call: a watchdog thread reads them. */
__attribute__((visibility("default")))
long auvsync_run_steps(const Step *steps, int n_steps, const Op *signal, int n_signal, const Op *exchange, int n_exchange,
                       const Op *record, int n_record,
                       const double *times, const unsigned char *record_at, long k0, long k1, double h,
                       const double *row, long row_len, double *rows, long *row_steps, long rows_cap, volatile long *n_rows,
                       long *failed, double *spent, volatile long *mark)
{
    long k, r;
    double t0 = now(), t1, t2;
    failed[0] = FAILED_NONE;
    for (k = k0; k < k1; k++) {
        double t = times[k];
        mark[0] = k;
        for (int i = 0; i < n_steps; i++) {
            int st;
            mark[1] = FAILED_STEP;
            mark[2] = i;
            if (steps[i].fmi3) {
                bool event, terminate, early;
                double last;
                st = ((Step3Fn)steps[i].fn)(steps[i].comp, t, h, true, &event, &terminate, &early, &last);
            } else
                st = ((StepFn)steps[i].fn)(steps[i].comp, t, h, 1);
            if (st > 1) {
                failed[0] = FAILED_STEP;
                failed[1] = i;
                failed[2] = st;
                goto out;
            }
        }
        t1 = now();
        spent[0] += t1 - t0;
        if (!run_ops(signal, n_signal, k - k0, failed, FAILED_SIGNAL, mark)) goto out;
        if (!run_ops(exchange, n_exchange, 0, failed, FAILED_EXCHANGE, mark)) goto out;
        t2 = now();
        spent[1] += t2 - t1;
        t0 = t2;
        if (record_at[k + 1]) {
            if (!run_ops(record, n_record, 0, failed, FAILED_RECORD, mark)) goto out;
            r = *n_rows; /* (a watchdog thread may have taken the rows so far: see master._CallMark) */
            memcpy(rows + (size_t)r * (size_t)row_len, row, (size_t)row_len * sizeof(double));
            row_steps[r] = k + 1;
            *n_rows = r + 1;
            t0 = now();
            spent[2] += t0 - t2;
            if (r + 1 == rows_cap) {
                k++;
                break;
            }
        }
    }
out:
    return k;
}
