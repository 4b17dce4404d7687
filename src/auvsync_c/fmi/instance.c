/* The instance of the shared FMI layer (see instance.h and model.h). */
#define MODEL_VARIABLE_TABLE
#include "instance.h"

#include "pyfloat.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *MODE_NAMES[] = {"the instantiated mode", "initialization mode", "step mode", "the terminated state",
                                   "the failed state (after an error in a step)"};
static const char *TYPE_NAMES[] = {"Float64", "Int32", "Boolean", "String", "Enumeration", "Float64", "Int64"};
static const char *CATEGORIES[] = {"logEvents", "logStatusWarning", "logStatusDiscard", "logStatusError"};

void instance_message(ModelInstance *m, int status, const char *category, const char *message) {
    if (m->log != NULL && (status != MODEL_OK || m->logging_on)) {
        m->log(m->log_env, m->instance_name, status, category, message);
    }
}

static void vlog(ModelInstance *m, int status, const char *format, va_list args) {
    char message[2048];
    vsnprintf(message, sizeof message, format, args);
    instance_message(m, status, CATEGORIES[status], message);
}

ModelStatus model_error(ModelInstance *m, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(m, MODEL_ERROR, format, args);
    va_end(args);
    return MODEL_ERROR;
}

ModelStatus model_warning(ModelInstance *m, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(m, MODEL_WARNING, format, args);
    va_end(args);
    return MODEL_WARNING;
}

void model_log(ModelInstance *m, const char *format, ...) {
    va_list args;
    if (!m->logging_on) return;
    va_start(args, format);
    vlog(m, MODEL_OK, format, args);
    va_end(args);
}

static void copy_text(char *target, size_t capacity, const char *text) {
    size_t n = text == NULL ? 0 : strlen(text);
    if (n >= capacity) n = capacity - 1;
    if (n > 0) memcpy(target, text, n);
    target[n] = '\0';
}

/* --- the String variables: texts of any length, each allocated by the layer (never in a step) ---------------- */
static const char **string_slot(ModelInstance *m, const ModelVariableInfo *var) {
    return (const char **)(void *)((char *)&m->v + var->offset);
}

/* a copy of text on the heap, or NULL when out of memory */
static char *copy_of(const char *text) {
    size_t n = strlen(text) + 1;
    char *copy = (char *)malloc(n);
    if (copy != NULL) memcpy(copy, text, n);
    return copy;
}

/* frees the texts the instance holds (NULL after calloc: nothing) */
static void free_strings(ModelInstance *m) {
    size_t i;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].type == MODEL_STRING) {
            const char **slot = string_slot(m, &MODEL_VARIABLES[i]);
            free((void *)*slot);
            *slot = NULL;
        }
    }
}

/* the start values, each String a copy of its start text; 0 when out of memory */
static int start(ModelInstance *m) {
    size_t i;
    int ok = 1;
    free_strings(m);
    m->v = MODEL_STARTS;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].type == MODEL_STRING) {
            const char **slot = string_slot(m, &MODEL_VARIABLES[i]);
            *slot = copy_of(*slot);
            if (*slot == NULL) ok = 0;
        }
    }
    memset(&m->s, 0, sizeof m->s);
    memset(&m->h, 0, sizeof m->h);
    m->time = 0.0;
    m->mode = MODEL_INSTANTIATED;
    m->dirty = 0;
    m->stale = 0;
    return ok;
}

ModelInstance *instance_new(const char *function, const char *instance_name, const char *token,
                            const char *resource_location, ModelLogFunction log, void *log_env, int logging_on) {
    ModelInstance probe;
    ModelInstance *m;
    memset(&probe, 0, sizeof probe);
    probe.log = log;
    probe.log_env = log_env;
    copy_text(probe.instance_name, sizeof probe.instance_name, instance_name == NULL ? "" : instance_name);
    if (instance_name == NULL || instance_name[0] == '\0') {
        model_error(&probe, "%s: the instance name is missing (NULL or empty)", function);
        return NULL;
    }
    if (token == NULL || strcmp(token, MODEL_TOKEN) != 0) {
        model_error(&probe, "%s: the token %s given does not match this FMU's %s (%s): the binary and the model "
                    "description are of different builds", function, token == NULL ? "(NULL)" : token, MODEL_TOKEN,
                    MODEL_IDENTIFIER_STRING);
        return NULL;
    }
    m = (ModelInstance *)calloc(1, sizeof *m);
    if (m == NULL) {
        model_error(&probe, "%s: out of memory for an instance of %s", function, MODEL_IDENTIFIER_STRING);
        return NULL;
    }
    m->log = log;
    m->log_env = log_env;
    m->logging_on = logging_on;
    copy_text(m->instance_name, sizeof m->instance_name, instance_name);
    copy_text(m->resource_location, sizeof m->resource_location, resource_location);
    if (!start(m)) {
        model_error(&probe, "%s: out of memory for the String start values of %s", function, MODEL_IDENTIFIER_STRING);
        free_strings(m);
        free(m);
        return NULL;
    }
    if (model_instantiate(m) > MODEL_WARNING) {
        model_terminate(m);
        free_strings(m);
        free(m);
        return NULL;
    }
    m->needs_terminate = 1;
    return m;
}

static void terminate_once(ModelInstance *m) {
    if (m->needs_terminate) {
        model_terminate(m);
        m->needs_terminate = 0;
    }
}

void instance_free(ModelInstance *m) {
    if (m == NULL) return;
    terminate_once(m);
    free_strings(m);
    free(m);
}

ModelStatus instance_reset(ModelInstance *m) {
    ModelStatus status;
    terminate_once(m);
    if (!start(m)) return model_error(m, "reset: out of memory for the String start values");
    status = model_instantiate(m);
    m->needs_terminate = 1;
    return status;
}

int instance_refuses(ModelInstance *m, const char *function, unsigned allowed_modes) {
    if (allowed_modes & MODE(m->mode)) return 0;
    model_error(m, "%s: not allowed in %s", function, MODE_NAMES[m->mode]);
    return 1;
}

/* --- the variable table ----------------------------------------------------------------------------------- */
static const ModelVariableInfo *find(ModelInstance *m, const char *function, uint32_t vr) {
    size_t i;
    if (vr < MODEL_N_VARIABLES && MODEL_VARIABLES[vr].vr == vr) return &MODEL_VARIABLES[vr];
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].vr == vr) return &MODEL_VARIABLES[i];
    }
    model_error(m, "%s: no variable has the value reference %u", function, (unsigned)vr);
    return NULL;
}

/* may a host of this type read or write a variable of that type */
static int compatible(ModelType have, HostType want) {
    switch (want) {
    case HOST_FLOAT64: return have == MODEL_FLOAT64 || have == MODEL_TIME;
#if MODEL_FMI_VERSION == 2
    case HOST_INT32: return have == MODEL_INT32 || have == MODEL_ENUMERATION || have == MODEL_INT64;
#else
    case HOST_INT32: return have == MODEL_INT32;
    case HOST_INT64: return have == MODEL_ENUMERATION || have == MODEL_INT64;
#endif
    case HOST_INT_BOOLEAN: case HOST_BOOLEAN: return have == MODEL_BOOLEAN;
    case HOST_STRING: return have == MODEL_STRING;
    default: return 0;
    }
}

static const char *HOST_NAMES[] = {"Float64 (Real)", "Int32 (Integer)", "Int64", "UInt64", "Boolean", "Boolean", "String"};

/* the variables of vrs, checked for type and count; NULL after an error */
static int lookup(ModelInstance *m, const char *function, const uint32_t vrs[], size_t n_vrs, HostType type,
                  size_t n_values, int *reads_output) {
    size_t i, total = 0;
    for (i = 0; i < n_vrs; i++) {
        const ModelVariableInfo *var = find(m, function, vrs[i]);
        if (var == NULL) return 0;
        if (!compatible(var->type, type)) {
            model_error(m, "%s: %s (value reference %u) is a %s variable, not %s", function, var->name,
                        (unsigned)var->vr, TYPE_NAMES[var->type], HOST_NAMES[type]);
            return 0;
        }
        if (var->causality == MODEL_OUTPUT) *reads_output = 1;
        total += var->count;
    }
    if (total != n_values) {
        model_error(m, "%s: %lu values for the %lu elements of the %lu variables given", function,
                    (unsigned long)n_values, (unsigned long)total, (unsigned long)n_vrs);
        return 0;
    }
    return 1;
}

static void read_element(ModelInstance *m, const ModelVariableInfo *var, size_t k, HostType type, void *values,
                         size_t at) {
    const char *base = (const char *)&m->v + var->offset;
    double x;
    int64_t n;
    if (var->type == MODEL_TIME) {
        ((double *)values)[at] = m->time;
        return;
    }
    if (var->type == MODEL_STRING) {
        ((const char **)values)[at] = *(const char *const *)(const void *)base;
        return;
    }
    if (var->type == MODEL_FLOAT64) {
        memcpy(&x, base + k * sizeof x, sizeof x);
        ((double *)values)[at] = x;
        return;
    }
    if (var->type == MODEL_INT64) {
        memcpy(&n, base + k * sizeof n, sizeof n);
    } else {
        int32_t n32;
        memcpy(&n32, base + k * sizeof n32, sizeof n32);
        n = n32;
    }
    switch (type) {  /* (an Int64 counter read by FMI 2 is an Integer: a count below 2^31) */
    case HOST_INT32: case HOST_INT_BOOLEAN: ((int32_t *)values)[at] = (int32_t)n; break;
    case HOST_INT64: ((int64_t *)values)[at] = n; break;
    case HOST_UINT64: ((uint64_t *)values)[at] = (uint64_t)n; break;
    case HOST_BOOLEAN: ((unsigned char *)values)[at] = (unsigned char)(n != 0); break;
    default: break;
    }
}

ModelStatus instance_get(ModelInstance *m, const char *function, const uint32_t vrs[], size_t n_vrs,
                         HostType type, void *values, size_t n_values) {
    size_t i, k, at = 0;
    int reads_output = 0;
    if (n_vrs > 0 && (vrs == NULL || values == NULL)) return model_error(m, "%s: NULL arrays", function);
    if (!lookup(m, function, vrs, n_vrs, type, n_values, &reads_output)) return MODEL_ERROR;
    if (reads_output && m->dirty && m->mode != MODEL_FAILED) {
        ModelStatus status = model_refresh(m);
        if (status > MODEL_WARNING) return status;
    }
    for (i = 0; i < n_vrs; i++) {
        const ModelVariableInfo *var = find(m, function, vrs[i]);
        for (k = 0; k < var->count; k++) read_element(m, var, k, type, values, at++);
    }
    return MODEL_OK;
}

/* --- set: everything checked first, then written ------------------------------------------------------------ */
static double numeric(HostType type, const void *values, size_t at) {
    switch (type) {
    case HOST_FLOAT64: return ((const double *)values)[at];
    case HOST_INT32: case HOST_INT_BOOLEAN: return (double)((const int32_t *)values)[at];
    case HOST_INT64: return (double)((const int64_t *)values)[at];
    case HOST_UINT64: return (double)((const uint64_t *)values)[at];
    case HOST_BOOLEAN: return ((const unsigned char *)values)[at] ? 1.0 : 0.0;
    default: return 0.0;
    }
}

/* the text of a bound or value as Python's repr writes it (a float's shortest repr, an int's digits) */
static void repr_of(const ModelVariableInfo *var, double x, char *out, size_t size) {
    if (var->type == MODEL_FLOAT64) py_repr(x, out, size);
    else snprintf(out, size, "%lld", (long long)x);
}

/* the checks of check_value below, without their messages */
static int accepted(const ModelVariableInfo *var, double x) {
    if (var->type == MODEL_FLOAT64 && !isfinite(x)) return 0;
    if (var->items != NULL) {
        size_t i;
        for (i = 0; i < var->n_items && (double)var->items[i] != x; i++) {
        }
        if (i == var->n_items) return 0;
    }
    return !(var->has_min && x < var->min) && !(var->has_max && x > var->max);
}

/* 1 when the value is accepted; else 0, the reason logged in the words of auvsync_fmu_support.declare.out_of_bounds */
static int check_value(ModelInstance *m, const char *function, const ModelVariableInfo *var, size_t k,
                       HostType type, const void *values, size_t at) {
    char name[300], value[PY_REPR_SIZE + 8], bound[PY_REPR_SIZE + 8];
    double x;
    if (type == HOST_FLOAT64 && accepted(var, ((const double *)values)[at])) return 1;  /* the hot path: nothing written */
    if (var->count > 1) snprintf(name, sizeof name, "%s[%lu]", var->name, (unsigned long)k);
    else snprintf(name, sizeof name, "%s", var->name);
    if (type == HOST_STRING) {
        const char *text = ((const char *const *)values)[at];
        if (text == NULL) return model_error(m, "%s: %s = NULL: a String needs a text", function, name), 0;
        return 1;
    }
    if (type == HOST_INT64) {
        int64_t n = ((const int64_t *)values)[at];
        if (var->type != MODEL_INT64 && (n < INT32_MIN || n > INT32_MAX)) {
            return model_error(m, "%s: %s = %lld: outside Int32", function, name, (long long)n), 0;
        }
    }
    if (type == HOST_UINT64 && ((const uint64_t *)values)[at] > INT32_MAX) {
        return model_error(m, "%s: %s = %llu: outside Int32", function, name,
                           (unsigned long long)((const uint64_t *)values)[at]), 0;
    }
    x = numeric(type, values, at);
    if (accepted(var, x)) return 1;  /* the common case: nothing is formatted */
    repr_of(var, x, value, sizeof value);
    if (var->type == MODEL_FLOAT64 && !isfinite(x)) {
        return model_error(m, "%s: %s = %s is not finite", function, name, value), 0;
    }
    if (var->items != NULL) {
        size_t i;
        for (i = 0; i < var->n_items && (double)var->items[i] != x; i++) {
        }
        if (i == var->n_items) {
            return model_error(m, "%s: %s = %s is none of its values: %s", function, name, value, var->items_text), 0;
        }
    }
    if (var->has_min && x < var->min) {
        if (var->min > 0.0 && var->min < DBL_MIN) snprintf(bound, sizeof bound, "> 0");  /* POSITIVE: FMI has no > */
        else {
            memcpy(bound, ">= ", 4);
            repr_of(var, var->min, bound + 3, sizeof bound - 3);
        }
        return model_error(m, "%s: %s = %s is below its bound: %s must be %s", function, name, value, name, bound), 0;
    }
    if (var->has_max && x > var->max) {
        repr_of(var, var->max, bound, sizeof bound);
        return model_error(m, "%s: %s = %s is above its bound: %s must be <= %s", function, name, value, name, bound), 0;
    }
    return 1;
}

static int check_causality(ModelInstance *m, const char *function, const ModelVariableInfo *var) {
    if (var->causality == MODEL_OUTPUT || var->causality == MODEL_INDEPENDENT) {
        return model_error(m, "%s: %s is an %s: it cannot be set", function, var->name,
                           var->causality == MODEL_OUTPUT ? "output" : "independent variable"), 0;
    }
    if (var->causality == MODEL_PARAMETER && m->mode != MODEL_INSTANTIATED && m->mode != MODEL_INITIALIZATION) {
        return model_error(m, "%s: %s is a fixed parameter: it can be set before initialisation ends, not in %s",
                           function, var->name, MODE_NAMES[m->mode]), 0;
    }
    return 1;
}

/* 1 when written; 0 when a String's copy could not be allocated (the variable keeps its text) */
static int write_element(ModelInstance *m, const ModelVariableInfo *var, size_t k, HostType type,
                         const void *values, size_t at) {
    char *base = (char *)&m->v + var->offset;
    if (var->type == MODEL_STRING) {
        /* the copy is made before the old text is freed, so a new text never reuses the old one's address */
        const char **slot = string_slot(m, var);
        char *copy = copy_of(((const char *const *)values)[at]);
        if (copy == NULL) return 0;
        free((void *)*slot);
        *slot = copy;
    } else if (var->type == MODEL_FLOAT64) {
        double x = ((const double *)values)[at];
        memcpy(base + k * sizeof x, &x, sizeof x);
    } else if (var->type == MODEL_INT64) {
        int64_t n = type == HOST_INT64 ? ((const int64_t *)values)[at] : (int64_t)numeric(type, values, at);
        memcpy(base + k * sizeof n, &n, sizeof n);
    } else {
        int32_t n = (int32_t)numeric(type, values, at);
        memcpy(base + k * sizeof n, &n, sizeof n);
    }
    return 1;
}

ModelStatus instance_set(ModelInstance *m, const char *function, const uint32_t vrs[], size_t n_vrs,
                         HostType type, const void *values, size_t n_values) {
    size_t i, k, at = 0;
    int reads_output = 0, dirty = 0, stale = 0;
    if (n_vrs > 0 && (vrs == NULL || values == NULL)) return model_error(m, "%s: NULL arrays", function);
    if (!lookup(m, function, vrs, n_vrs, type, n_values, &reads_output)) return MODEL_ERROR;
    for (i = 0; i < n_vrs; i++) {
        const ModelVariableInfo *var = find(m, function, vrs[i]);
        if (!check_causality(m, function, var)) return MODEL_ERROR;
        for (k = 0; k < var->count; k++, at++) {
            if (!check_value(m, function, var, k, type, values, at)) return MODEL_ERROR;
        }
    }
    at = 0;
    for (i = 0; i < n_vrs; i++) {
        const ModelVariableInfo *var = find(m, function, vrs[i]);
        for (k = 0; k < var->count; k++, at++) {
            if (!write_element(m, var, k, type, values, at)) {
                if (dirty) m->dirty = 1;
                if (stale) m->stale = 1;
                return model_error(m, "%s: out of memory for the text of %s", function, var->name);
            }
        }
        dirty = 1;
        if (var->causality == MODEL_PARAMETER) stale = 1;
    }
    if (dirty) m->dirty = 1;
    if (stale) m->stale = 1;
    return MODEL_OK;
}

/* --- the life cycle ------------------------------------------------------------------------------------------ */
ModelStatus instance_setup(ModelInstance *m, double start_time) {
    if (!isfinite(start_time)) return model_error(m, "the start time %g is not finite", start_time);
    m->time = start_time;
    return model_setup_experiment(m, start_time);
}

ModelStatus instance_enter_initialization(ModelInstance *m) {
    ModelStatus status = model_enter_initialization(m);
    if (status <= MODEL_WARNING) m->mode = MODEL_INITIALIZATION;
    return status;
}

ModelStatus instance_exit_initialization(ModelInstance *m) {
    ModelStatus status = model_exit_initialization(m);
    if (status <= MODEL_WARNING) m->mode = MODEL_STEPPING;
    return status;
}

ModelStatus instance_do_step(ModelInstance *m, const char *function, double t, double h) {
    ModelStatus status;
    if (!(h > 0.0) || !isfinite(h)) return model_error(m, "%s: the step size %g is not > 0 and finite", function, h);
    if (!isfinite(t)) return model_error(m, "%s: the step's start time %g is not finite", function, t);
    status = model_do_step(m, t, h);
    if (status > MODEL_WARNING) {
        m->mode = MODEL_FAILED;
        return status;
    }
    m->time = t + h;
    return status;
}

ModelStatus instance_terminate(ModelInstance *m) {
    terminate_once(m);
    m->mode = MODEL_TERMINATED;
    return MODEL_OK;
}

/* --- the FMU state ------------------------------------------------------------------------------------------- */
/* A state is one block: the Snapshot (a byte copy of what model.h names, its String pointers NULL), then the texts
 * of the String variables in the order of the table, each NUL-terminated.  `total` is the size of the block. */
typedef struct {
    uint64_t magic;        /* STATE_MAGIC: a state of this layer */
    uint64_t size;         /* sizeof(Snapshot): of this build's layout */
    uint64_t total;        /* sizeof(Snapshot) + the texts */
    char token[64];        /* MODEL_TOKEN: of this FMU */
    double time;
    int32_t mode, dirty, stale, padding;
    ModelVariables v;
    ModelState s;
} Snapshot;

#define STATE_MAGIC 0x6175767379666d75ull  /* "auvsyfmu" */

static void *snapshot(ModelInstance *m, void *reuse) {
    size_t i, total = sizeof(Snapshot);
    Snapshot *snap;
    char *texts;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].type == MODEL_STRING) total += strlen(*string_slot(m, &MODEL_VARIABLES[i])) + 1;
    }
    snap = (Snapshot *)realloc(reuse, total);   /* (a state of other texts may be too small: it grows here) */
    if (snap == NULL) {
        free(reuse);
        model_error(m, "out of memory for an FMU state of %lu bytes", (unsigned long)total);
        return NULL;
    }
    memset(snap, 0, sizeof *snap);
    snap->magic = STATE_MAGIC;
    snap->size = sizeof *snap;
    snap->total = total;
    copy_text(snap->token, sizeof snap->token, MODEL_TOKEN);
    snap->time = m->time;
    snap->mode = (int32_t)m->mode;
    snap->dirty = m->dirty;
    snap->stale = m->stale;
    snap->v = m->v;
    snap->s = m->s;
    texts = (char *)(snap + 1);
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].type == MODEL_STRING) {
            const char *text = *string_slot(m, &MODEL_VARIABLES[i]);
            size_t n = strlen(text) + 1;
            memcpy(texts, text, n);
            texts += n;
            *(const char **)(void *)((char *)&snap->v + MODEL_VARIABLES[i].offset) = NULL;
        }
    }
    return snap;
}

/* 1 when the header is one of this FMU's and its texts fill `total` exactly */
static int valid_snapshot(ModelInstance *m, const Snapshot *snap, const char *what) {
    const char *text, *end;
    size_t i;
    if (snap == NULL) return model_error(m, "%s: no FMU state (NULL)", what), 0;
    if (snap->magic != STATE_MAGIC || snap->size != sizeof *snap || strncmp(snap->token, MODEL_TOKEN, sizeof snap->token) != 0
        || snap->total < sizeof *snap) {
        return model_error(m, "%s: not an FMU state of this FMU (%s, token %s)", what, MODEL_IDENTIFIER_STRING, MODEL_TOKEN), 0;
    }
    if (snap->mode < MODEL_INSTANTIATED || snap->mode > MODEL_FAILED) {
        return model_error(m, "%s: the FMU state's mode %d is none of this FMU", what, (int)snap->mode), 0;
    }
    text = (const char *)(snap + 1);
    end = (const char *)snap + snap->total;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].type == MODEL_STRING) {
            const char *nul = text < end ? (const char *)memchr(text, '\0', (size_t)(end - text)) : NULL;
            if (nul == NULL) {
                return model_error(m, "%s: the FMU state ends inside the text of %s", what, MODEL_VARIABLES[i].name), 0;
            }
            text = nul + 1;
        }
    }
    if (text != end) return model_error(m, "%s: the FMU state has %lu bytes after its texts", what,
                                        (unsigned long)(end - text)), 0;
    return 1;
}

ModelStatus instance_set_state(ModelInstance *m, const void *state) {
    const Snapshot *snap = (const Snapshot *)state;
    char *copies[MODEL_N_VARIABLES + 1];
    const char *text;
    size_t i, n = 0;
    if (!valid_snapshot(m, snap, "setting the FMU state")) return MODEL_ERROR;
    text = (const char *)(snap + 1);
    for (i = 0; i < MODEL_N_VARIABLES; i++) {   /* every copy first: a failure leaves the instance as it was */
        if (MODEL_VARIABLES[i].type == MODEL_STRING) {
            copies[n] = copy_of(text);
            if (copies[n] == NULL) {
                while (n > 0) free(copies[--n]);
                return model_error(m, "setting the FMU state: out of memory for the text of %s", MODEL_VARIABLES[i].name);
            }
            text += strlen(text) + 1;
            n++;
        }
    }
    free_strings(m);
    m->time = snap->time;
    m->mode = (ModelMode)snap->mode;
    m->dirty = snap->dirty;
    m->stale = snap->stale;
    m->v = snap->v;
    m->s = snap->s;
    for (i = 0, n = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].type == MODEL_STRING) *string_slot(m, &MODEL_VARIABLES[i]) = copies[n++];
    }
    return MODEL_OK;
}

ModelStatus instance_get_state(ModelInstance *m, const char *fn, void **slot) {
    if (slot == NULL) return model_error(m, "%s: NULL pointer for the state", fn);
    *slot = snapshot(m, *slot);
    return *slot == NULL ? MODEL_ERROR : MODEL_OK;
}

void instance_free_state(void **slot) {
    if (slot != NULL) {
        free(*slot);
        *slot = NULL;
    }
}

ModelStatus instance_serialized_size(ModelInstance *m, const char *fn, const void *state, size_t *size) {
    if (size == NULL) return model_error(m, "%s: NULL pointer for the size", fn);
    if (!valid_snapshot(m, (const Snapshot *)state, "the size of a serialised FMU state")) return MODEL_ERROR;
    *size = (size_t)((const Snapshot *)state)->total;
    return MODEL_OK;
}

ModelStatus instance_serialize(ModelInstance *m, const void *state, unsigned char *bytes, size_t size) {
    const Snapshot *snap = (const Snapshot *)state;
    if (!valid_snapshot(m, snap, "serialising the FMU state")) return MODEL_ERROR;
    if (bytes == NULL || size < snap->total) {
        return model_error(m, "serialising the FMU state: %lu bytes given, %lu needed", (unsigned long)size,
                           (unsigned long)snap->total);
    }
    memcpy(bytes, state, (size_t)snap->total);
    return MODEL_OK;
}

static void *deserialized(ModelInstance *m, const unsigned char *bytes, size_t size) {
    Snapshot *snap;
    uint64_t total;
    if (bytes == NULL || size < sizeof(Snapshot)) {
        model_error(m, "deserialising an FMU state: %lu bytes, but a state of this FMU has at least %lu",
                    (unsigned long)size, (unsigned long)sizeof(Snapshot));
        return NULL;
    }
    memcpy(&total, bytes + offsetof(Snapshot, total), sizeof total);
    if (total != size) {
        model_error(m, "deserialising an FMU state: %lu bytes, but the state says it has %llu", (unsigned long)size,
                    (unsigned long long)total);
        return NULL;
    }
    snap = (Snapshot *)malloc(size);
    if (snap == NULL) {
        model_error(m, "out of memory for an FMU state");
        return NULL;
    }
    memcpy(snap, bytes, size);
    if (!valid_snapshot(m, snap, "deserialising an FMU state")) {
        free(snap);
        return NULL;
    }
    return snap;
}

ModelStatus instance_deserialize(ModelInstance *m, const char *fn, const unsigned char *bytes, size_t size, void **slot) {
    void *state;
    if (slot == NULL) return model_error(m, "%s: NULL pointer for the state", fn);
    state = deserialized(m, bytes, size);
    if (state == NULL) return MODEL_ERROR;
    free(*slot);
    *slot = state;
    return MODEL_OK;
}
