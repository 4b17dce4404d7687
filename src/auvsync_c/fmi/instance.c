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

static void start(ModelInstance *m) {
    m->v = MODEL_STARTS;
    memset(&m->s, 0, sizeof m->s);
    memset(&m->h, 0, sizeof m->h);
    m->time = 0.0;
    m->mode = MODEL_INSTANTIATED;
    m->dirty = 0;
    m->stale = 0;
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
    start(m);
    if (model_instantiate(m) > MODEL_WARNING) {
        model_terminate(m);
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
    free(m);
}

ModelStatus instance_reset(ModelInstance *m) {
    ModelStatus status;
    terminate_once(m);
    start(m);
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
        ((const char **)values)[at] = base;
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

/* 1 when the value is accepted; else 0, the reason logged in the words of fmu_support.declare.out_of_bounds */
static int check_value(ModelInstance *m, const char *function, const ModelVariableInfo *var, size_t k,
                       HostType type, const void *values, size_t at) {
    char name[300], value[PY_REPR_SIZE + 8], bound[PY_REPR_SIZE + 8];
    double x;
    if (var->count > 1) snprintf(name, sizeof name, "%s[%lu]", var->name, (unsigned long)k);
    else snprintf(name, sizeof name, "%s", var->name);
    if (type == HOST_STRING) {
        const char *text = ((const char *const *)values)[at];
        if (text == NULL) return model_error(m, "%s: %s = NULL: a String needs a text", function, name), 0;
        if (strlen(text) >= MODEL_STRING_CAPACITY) {
            return model_error(m, "%s: %s: a text of %lu characters, longer than the %d this FMU holds", function,
                               name, (unsigned long)strlen(text), MODEL_STRING_CAPACITY - 1), 0;
        }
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

static void write_element(ModelInstance *m, const ModelVariableInfo *var, size_t k, HostType type,
                          const void *values, size_t at) {
    char *base = (char *)&m->v + var->offset;
    if (var->type == MODEL_STRING) {
        copy_text(base, MODEL_STRING_CAPACITY, ((const char *const *)values)[at]);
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
        for (k = 0; k < var->count; k++) write_element(m, var, k, type, values, at++);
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
typedef struct {
    uint64_t magic;        /* STATE_MAGIC: a state of this layer */
    uint64_t size;         /* sizeof(Snapshot): of this build's layout */
    char token[64];        /* MODEL_TOKEN: of this FMU */
    double time;
    int32_t mode, dirty, stale, padding;
    ModelVariables v;
    ModelState s;
} Snapshot;

#define STATE_MAGIC 0x6175767379666d75ull  /* "auvsyfmu" */

void *instance_get_state(ModelInstance *m, void *reuse) {
    Snapshot *snap = reuse != NULL ? (Snapshot *)reuse : (Snapshot *)calloc(1, sizeof *snap);
    if (snap == NULL) {
        model_error(m, "out of memory for an FMU state");
        return NULL;
    }
    memset(snap, 0, sizeof *snap);
    snap->magic = STATE_MAGIC;
    snap->size = sizeof *snap;
    copy_text(snap->token, sizeof snap->token, MODEL_TOKEN);
    snap->time = m->time;
    snap->mode = (int32_t)m->mode;
    snap->dirty = m->dirty;
    snap->stale = m->stale;
    snap->v = m->v;
    snap->s = m->s;
    return snap;
}

static int valid_snapshot(ModelInstance *m, const Snapshot *snap, const char *what) {
    if (snap == NULL) return model_error(m, "%s: no FMU state (NULL)", what), 0;
    if (snap->magic != STATE_MAGIC || snap->size != sizeof *snap || strncmp(snap->token, MODEL_TOKEN, sizeof snap->token) != 0) {
        return model_error(m, "%s: not an FMU state of this FMU (%s, token %s)", what, MODEL_IDENTIFIER_STRING, MODEL_TOKEN), 0;
    }
    if (snap->mode < MODEL_INSTANTIATED || snap->mode > MODEL_FAILED) {
        return model_error(m, "%s: the FMU state's mode %d is none of this FMU", what, (int)snap->mode), 0;
    }
    return 1;
}

ModelStatus instance_set_state(ModelInstance *m, const void *state) {
    const Snapshot *snap = (const Snapshot *)state;
    if (!valid_snapshot(m, snap, "setting the FMU state")) return MODEL_ERROR;
    m->time = snap->time;
    m->mode = (ModelMode)snap->mode;
    m->dirty = snap->dirty;
    m->stale = snap->stale;
    m->v = snap->v;
    m->s = snap->s;
    return MODEL_OK;
}

void instance_free_state(void *state) { free(state); }

size_t instance_serialized_size(void) { return sizeof(Snapshot); }

ModelStatus instance_serialize(ModelInstance *m, const void *state, unsigned char *bytes, size_t size) {
    if (!valid_snapshot(m, (const Snapshot *)state, "serialising the FMU state")) return MODEL_ERROR;
    if (bytes == NULL || size < sizeof(Snapshot)) {
        return model_error(m, "serialising the FMU state: %lu bytes given, %lu needed", (unsigned long)size,
                           (unsigned long)sizeof(Snapshot));
    }
    memcpy(bytes, state, sizeof(Snapshot));
    return MODEL_OK;
}

void *instance_deserialize(ModelInstance *m, const unsigned char *bytes, size_t size) {
    Snapshot *snap;
    if (bytes == NULL || size != sizeof(Snapshot)) {
        model_error(m, "deserialising an FMU state: %lu bytes, but a state of this FMU has %lu", (unsigned long)size,
                    (unsigned long)sizeof(Snapshot));
        return NULL;
    }
    snap = (Snapshot *)malloc(sizeof *snap);
    if (snap == NULL) {
        model_error(m, "out of memory for an FMU state");
        return NULL;
    }
    memcpy(snap, bytes, sizeof *snap);
    if (!valid_snapshot(m, snap, "deserialising an FMU state")) {
        free(snap);
        return NULL;
    }
    return snap;
}
