/* The vehicle plant's private state (flat: the FMU state is a byte copy of it) and its handles.
 *
 * ModelState holds what the Python slave (src/vehicle_fmu/slave.py) keeps besides its variables: the time of
 * the state (_t), the actuator lag states (_F_a, _G_a), and what it derives from the parameters (the vehicle
 * coefficients, the limits and the current field with its grid cache), so that a restored FMU state needs
 * nothing rebuilt. */
#ifndef AUVSYNC_VEHICLE_MODEL_STATE_H
#define AUVSYNC_VEHICLE_MODEL_STATE_H

#include "current.h"
#include "vehicle_model.h"

typedef struct {
    int in_init;               /* between enter and exit initialisation mode */
    double t;                  /* the time of the state [s] */
    double F_a, G_a;           /* the lag states of the thrust [N] and the torque [N m] */
    VehicleParameters params;  /* checked at the last start */
    ActuatorLimits limits;     /* no_limits() unless actuator_limits = 1 */
    int has_field;             /* current_model != 0 */
    CurrentField field;
} ModelState;

typedef struct {
    int unused;
} ModelHandles;

#endif
