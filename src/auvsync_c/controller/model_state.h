/* The controller's private state (flat: the FMU state is a byte copy of it) and its handles.
 *
 * ModelState holds everything that changes while stepping: the virtual target (lambda, s, xi),
 * the rates and commands of the last sample for the Adams-Bashforth advance and the command hold,
 * the current estimator's states, and the vehicle coefficients and gains checked at
 * initialisation.  The path is rebuilt from the parameters, so it lives in ModelHandles (its
 * tables are allocated at initialisation from the path_points text, which has no fixed number of
 * points), with the parameters it was built from: after an FMU state of other parameters is
 * restored the path is rebuilt from the restored parameters. */
#ifndef AUVSYNC_CONTROLLER_MODEL_STATE_H
#define AUVSYNC_CONTROLLER_MODEL_STATE_H

#include "control.h"
#include "path_parameters.h"

typedef struct {
    int in_init;            /* between enter and exit initialisation mode */
    int configured;         /* the parameters were checked and the path built at least once (Python: _path is not None) */
    double lam, s, xi;      /* the virtual target */
    double lam_dot;         /* lambda' of the last sample */
    double F_prev, Gamma_prev, h_prev;
    double rates_prev[7];   /* (lambda', s', xi') and the estimator's four rates of the previous step */
    double est[4];          /* p_hat_x, p_hat_y, V_hat_x, V_hat_y */
    double est_rates[4];
    int est_started;
    double t;               /* time of the current sample [s] (for messages) */
    VehicleParameters params;  /* the vehicle coefficients, checked */
    Gains gains;
} ModelState;

typedef struct {
    int built;              /* path holds the path of built_from */
    PathParameters built_from;  /* its path_points is built_points */
    char *built_points;     /* a copy of the path_points text the path was built from (allocated, as the path) */
    ControllerPath path;
} ModelHandles;

#endif
