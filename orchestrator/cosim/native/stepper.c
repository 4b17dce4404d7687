/* stepper.c - the master's stepping loop in C, for blocks of communication steps.
 *
 * Part of auvsync (orchestrator/cosim/native/__init__.py builds and loads it).
 * The master in Python prepares, once per run, the calls of one step - the
 * fmi2DoStep of every instance in order, the fmi2SetReal of inputs driven by
 * functions of time (values evaluated in Python for the block), the
 * fmi2GetReal/fmi2SetReal of the exchange (each source read, each input
 * set, in dependency order or all reads first), and the fmi2GetReal of the
 * recorded outputs into one row -
 * as tables of FMI function pointers (those fmpy loaded) with their
 * arguments.  auvsync_run_steps() makes those calls for steps k0 .. k1-1,
 * copies each recorded row into a block, and returns at the first failed
 * call or a full block.  Nothing here knows a model: these are plain FMI
 * 2.0 calls, the same as the Python loop's, in the same order.
 */
#include <stddef.h>
#include <string.h>
#include <time.h>

typedef int (*GetFn)(void *, const unsigned int *, size_t, double *);
typedef int (*SetFn)(void *, const unsigned int *, size_t, const double *);
typedef int (*StepFn)(void *, double, double, int);

typedef struct {
    void *fn;                 /* fmi2GetReal or fmi2SetReal of the instance's FMU */
    void *comp;               /* the instance */
    const unsigned int *vrs;
    size_t n;
    double *buf;
    int set;                  /* 0: get into buf, 1: set from buf */
    int pad;
    long stride;              /* step j of the block uses buf + j * stride (0: always buf) */
    const unsigned char *mask;/* NULL, or per step j of the block: 0 skips the call (an input that keeps its value) */
} Op;

typedef struct {
    void *fn;                 /* fmi2DoStep */
    void *comp;
} Step;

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
