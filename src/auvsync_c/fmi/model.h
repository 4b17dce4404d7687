/* The interface between the shared FMI layer (fmi2Functions.c, fmi3Functions.c, instance.c) and one model.
 *
 * One FMU = this layer + one model folder (src/auvsync_c/vehicle, controller, sync), after the Modelica
 * Association's Reference-FMUs: the layer does everything FMI (instances, the state machine, get/set by value
 * reference, FMU state, logging, checks at the boundary); a model only computes.
 *
 * What a model folder holds
 *   model_state.h  its private state: `typedef struct { ... } ModelState;` and `typedef struct { ... } ModelHandles;`
 *   model.c        the hooks below (and nothing FMI)
 * and it includes "model.h" only.  The model's variables header "variables.h" is GENERATED at build time from
 * the slave's declarations (orchestrator/fmus/cfmu/header.py); it is never typed by hand.
 *
 * The generated "variables.h" (example, abridged, for the vehicle; the sync FMU's arrays have N elements):
 *
 *     #define MODEL_IDENTIFIER_STRING "AuvsyncVehicle"
 *     #define MODEL_TOKEN "{6c1f...}"                 // FMI 2 guid / FMI 3 instantiationToken of this build
 *     #define MODEL_N_VEHICLES 4                      // the sync FMU only: its fleet size
 *     #define MODEL_LEN_rho 4                         // one per FMI 3 array: its number of elements
 *     typedef struct {
 *         double x0;               // parameter [m] initial x position ... (start 0)
 *         int32_t current_model;   // parameter [1] ... (start 0, min 0, max 2)
 *         double F;                // input [N] ...
 *         double x;                // output [m] ...
 *         double rho[4];           // an FMI 3 array: element i is the FMI 2 scalar rho_<i+1>
 *         const char *event_log;   // a String parameter: a NUL-terminated text of any length, owned by the layer
 *     } ModelVariables;
 *     #define VR_x0 0                                 // value references (FMI 2 / FMI 3: see MODEL_FMI_VERSION)
 *     ...
 *     #ifdef MODEL_VARIABLE_TABLE                     // defined by the layer only
 *     static const ModelVariables MODEL_STARTS = { .x0 = 0.0, ..., .rho = {1.0, 1.0, 1.0, 1.0}, .event_log = "" };
 *     static const ModelVariableInfo MODEL_VARIABLES[] = {
 *         {"x0", 0, MODEL_FLOAT64, MODEL_PARAMETER, offsetof(ModelVariables, x0), 1, 0, 0.0, 0, 0.0}, ... };
 *     #endif
 *
 * One member per declared variable, under the declaration's name; an FMI 3 array is a C array (its element i
 * is the FMI 2 FMU's scalar <name>_<i+1>, or link_<k>_i for the link arrays).  Value references are exactly those
 * of the Python FMU of the same FMI version (read from the description the shared writer produces for both).
 * The header is generated once per FMI version: MODEL_FMI_VERSION is 2 or 3 and the table and VR_ macros are that
 * version's.  Reals are double, Integers and Enumerations int32_t (an Integer that FMI 3 moves as Int64, such as
 * the packet counters, int64_t), Booleans int32_t (0/1), Strings `const char *`: the layer allocates a copy of
 * each text a host sets (in a set call, never in a step), frees it when another is set, at reset and at free, and
 * carries the texts in the FMU state; a model reads them and never writes or frees them.
 *
 * The instance (struct ModelInstance below) holds
 *   v   the variables (ModelVariables); the layer applies the start values at instantiate and reset,
 *       writes what a host sets (after checking type, causality, min/max, finiteness; a bad value is refused
 *       with an Error naming the variable, the value and the bound, and nothing is written), reads what it gets;
 *   s   the model's private state (ModelState): FLAT, no pointers, fixed capacities (e.g. MODEL_N_VEHICLES);
 *       the FMU state (get/set/serialise) is a byte copy of time, mode, dirty, stale, v and s (with the texts
 *       of v's Strings), so anything a model keeps elsewhere would silently not be restored;
 *   h   handles that are NOT part of the FMU state (ModelHandles: e.g. the sync FMU's open event log);
 *       zeroed at instantiate; the model owns and closes them in model_terminate.
 *
 * Rules
 *   - C99, -Wall -Wextra -Werror -ffp-contract=off, libm only.  No global mutable state (two instances of
 *     different parameters run in one process).  No allocation in model_do_step.
 *   - Mirror the Python slave hook for hook (model_enter_initialization is its enter_initialization_mode, ...),
 *     in the same order of operations.
 *   - Never print, never exit, never abort.  A failure is reported with model_error(m, fmt, ...) (through the
 *     host's logger; name the variable, its value and the bound) and the hook returns MODEL_ERROR.  There is no
 *     Fatal: a failing instance never harms another.
 *   - Lazy outputs, as the Python slaves: the layer sets m->dirty when an input or a parameter is set
 *     (m->stale too for a parameter) and calls model_refresh before it returns an output while m->dirty;
 *     model_refresh (and model_do_step) clear m->dirty when the outputs are those of the inputs, as the
 *     Python _refresh/do_step clear _dirty.  m->stale is the model's to clear (Python's _stale).
 *
 * Who calls what, when (FMI 2 / FMI 3 function -> hook):
 *   fmi2Instantiate / fmi3InstantiateCoSimulation -> model_instantiate      (Python __init__: after the starts)
 *   fmi2SetupExperiment / fmi3EnterInitializationMode -> model_setup_experiment(m, t0), then (FMI 3)
 *   fmi2EnterInitializationMode / fmi3EnterInitializationMode -> model_enter_initialization
 *   fmi2ExitInitializationMode / fmi3ExitInitializationMode   -> model_exit_initialization
 *   fmi2Get* / fmi3Get* of an output while m->dirty           -> model_refresh
 *   fmi2DoStep / fmi3DoStep                                   -> model_do_step(m, t, h); then the layer sets
 *                                                                 m->time = t + h (FMI 3's time variable)
 *   fmi2Terminate / fmi3Terminate, fmi2Reset / fmi3Reset, fmi2FreeInstance / fmi3FreeInstance (when not yet
 *   terminated)                                               -> model_terminate (close handles; idempotent)
 *   fmi2Reset / fmi3Reset: model_terminate, then the instance as after instantiate (starts, model_instantiate)
 *   fmi2SetFMUstate / fmi3SetFMUState: the byte copy back; no hook (everything the model needs is in v and s)
 */
#ifndef AUVSYNC_MODEL_H
#define AUVSYNC_MODEL_H

#include <stddef.h>
#include <stdint.h>

typedef enum { MODEL_OK = 0, MODEL_WARNING = 1, MODEL_DISCARD = 2, MODEL_ERROR = 3 } ModelStatus;

/* the types of the variable table (FMI 3 names; FMI 2 Real = FLOAT64, Integer = INT32) */
typedef enum {
    MODEL_FLOAT64, MODEL_INT32, MODEL_BOOLEAN, MODEL_STRING, MODEL_ENUMERATION, MODEL_TIME, MODEL_INT64
} ModelType;
typedef enum { MODEL_PARAMETER, MODEL_INPUT, MODEL_OUTPUT, MODEL_INDEPENDENT } ModelCausality;
typedef enum {
    MODEL_INSTANTIATED, MODEL_INITIALIZATION, MODEL_STEPPING, MODEL_TERMINATED, MODEL_FAILED
} ModelMode;

/* one row of the generated table: one FMI variable (an FMI 3 array is one row of `count` elements) */
typedef struct {
    const char *name;
    uint32_t vr;
    ModelType type;
    ModelCausality causality;
    size_t offset;         /* offsetof(ModelVariables, member) (+ element offset for an FMI 2 element) */
    size_t count;          /* elements: 1 for a scalar */
    int has_min;
    double min;
    int has_max;
    double max;
    const int32_t *items;  /* an enumeration's item values (NULL: none); a value that is none of them is refused */
    size_t n_items;
    const char *items_text; /* "0 (ideal), 1 (periodic), ..." for the message */
} ModelVariableInfo;

#include "variables.h"     /* generated: ModelVariables, MODEL_* sizes, VR_* (and the table, for the layer) */
#include "model_state.h"   /* the model's own: ModelState, ModelHandles */

/* the host's logger, as the FMI version's layer adapts it */
typedef void (*ModelLogFunction)(void *env, const char *instance_name, int status, const char *category,
                                 const char *message);

typedef struct ModelInstance {
    /* the FMU state (copied by get/set/serialise FMU state) */
    double time;           /* start time, then the end of the last step */
    ModelMode mode;
    int dirty;             /* an input or parameter was set since the outputs were computed */
    int stale;             /* a parameter was set since the model derived what it derives from the parameters */
    ModelVariables v;
    ModelState s;
    /* not part of the FMU state */
    ModelHandles h;
    char instance_name[256];
    char resource_location[1024];   /* FMI 2: resources URI; FMI 3: resources path ("" if none) */
    ModelLogFunction log;
    void *log_env;
    int logging_on;
    int needs_terminate;   /* model_terminate not yet called since model_instantiate */
} ModelInstance;

/* the hooks each model.c defines (see the top of this file for when each is called) */
ModelStatus model_instantiate(ModelInstance *m);
ModelStatus model_setup_experiment(ModelInstance *m, double start_time);
ModelStatus model_enter_initialization(ModelInstance *m);
ModelStatus model_exit_initialization(ModelInstance *m);
ModelStatus model_refresh(ModelInstance *m);
ModelStatus model_do_step(ModelInstance *m, double t, double h);
void model_terminate(ModelInstance *m);

/* what the layer offers a model: messages through the host's logger (printf formats) */
#if defined(__GNUC__)
#define MODEL_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define MODEL_PRINTF(a, b)
#endif
/* logs an Error (category logStatusError) and returns MODEL_ERROR: `return model_error(m, "...", ...);` */
ModelStatus model_error(ModelInstance *m, const char *format, ...) MODEL_PRINTF(2, 3);
/* logs a Warning (category logStatusWarning) and returns MODEL_WARNING */
ModelStatus model_warning(ModelInstance *m, const char *format, ...) MODEL_PRINTF(2, 3);
/* logs an informative message (category logEvents) when the host turned logging on */
void model_log(ModelInstance *m, const char *format, ...) MODEL_PRINTF(2, 3);

#endif
