/* The instance of the shared FMI layer: what fmi2Functions.c and fmi3Functions.c have in common.
 *
 * Each FMI function of either version checks its instance and mode, then calls one function here: the values
 * move through the generated variable table (variables.h) with every check made before anything is written,
 * the hooks of model.h are called where model.h says, and every message goes through the host's logger.
 */
#ifndef AUVSYNC_INSTANCE_H
#define AUVSYNC_INSTANCE_H

#include "model.h"

/* the value types a host passes (FMI 2: Real, Integer, Boolean (int), String; FMI 3: Float64, Int32, Int64,
 * UInt64, Boolean (bool), String) */
typedef enum {
    HOST_FLOAT64, HOST_INT32, HOST_INT64, HOST_UINT64, HOST_INT_BOOLEAN, HOST_BOOLEAN, HOST_STRING
} HostType;

/* the instance of a new FMU or NULL (the reason logged); starts applied, model_instantiate called */
ModelInstance *instance_new(const char *function, const char *instance_name, const char *token,
                            const char *resource_location, ModelLogFunction log, void *log_env, int logging_on);
void instance_free(ModelInstance *m);
/* the instance as after instance_new (model_terminate first when it is due) */
ModelStatus instance_reset(ModelInstance *m);

/* an error when the instance is not in one of the modes of the mask (1 << mode): "<function>: not allowed in <mode>" */
int instance_refuses(ModelInstance *m, const char *function, unsigned allowed_modes);
#define MODE(m) (1u << (m))

ModelStatus instance_get(ModelInstance *m, const char *function, const uint32_t vrs[], size_t n_vrs,
                         HostType type, void *values, size_t n_values);
ModelStatus instance_set(ModelInstance *m, const char *function, const uint32_t vrs[], size_t n_vrs,
                         HostType type, const void *values, size_t n_values);

ModelStatus instance_setup(ModelInstance *m, double start_time);
ModelStatus instance_enter_initialization(ModelInstance *m);
ModelStatus instance_exit_initialization(ModelInstance *m);
ModelStatus instance_do_step(ModelInstance *m, const char *function, double t, double h);
ModelStatus instance_terminate(ModelInstance *m);

/* the FMU state: a byte copy of what model.h names and the texts of the Strings (allocated here, not in a step) */
/* (the FMI functions' own checks too: `fn` names the function in a message; `slot` is the host's pointer to a state,
 * reused, replaced or freed here) */
ModelStatus instance_get_state(ModelInstance *m, const char *fn, void **slot);
ModelStatus instance_set_state(ModelInstance *m, const void *state);
void instance_free_state(void **slot);
ModelStatus instance_serialized_size(ModelInstance *m, const char *fn, const void *state, size_t *size);
ModelStatus instance_serialize(ModelInstance *m, const void *state, unsigned char *bytes, size_t size);
ModelStatus instance_deserialize(ModelInstance *m, const char *fn, const unsigned char *bytes, size_t size,
                                 void **slot);

/* a message through the host's logger: status 0 OK .. 3 Error, with its category */
void instance_message(ModelInstance *m, int status, const char *category, const char *message);

#endif
