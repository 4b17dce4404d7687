/* Individual path-following controller, eqs. (2), (4)-(18) of Xiang et al. (2012): the C twin of
 * src/auvsync_core/control.py (its docstring derives the law and says how r_d' is obtained).
 *
 * Pure functions on plain structs, the same operations in the same order as the Python, so the
 * outputs are equal bit for bit where libm is. */
#ifndef AUVSYNC_CONTROL_H
#define AUVSYNC_CONTROL_H

#include <stddef.h>

#include "paths.h"
#include "vehicle_model.h"

/* Controller gains (all > 0): k0 [m], k1 .. k4 [1/s]. */
typedef struct { double k0, k1, k2, k3, k4; } Gains;

/* Everything the law computes at one instant (ControlOutput of the Python). */
typedef struct {
    double F, Gamma, s_dot, lam_dot, xi_dot, ratio, ratio_dot, s_ddot, s_e, y_e, psi_e, delta, Delta, r_d, r_d_dot, beta, v_t;
} ControlOutput;

/* The part of the law that does not depend on the desired speed. */
typedef struct { double s_e, y_e, psi_e, delta, s_dot, xi_dot, ratio_dot; } Guidance;

/* The vehicle seen from the frame at a path point: what guidance and control_law both start from. */
typedef struct { double v_t, beta, s_e, y_e, psi_e, cos_e, sin_e; } Frame;

/* Gains.__post_init__: 0, or -1 with the Python's message (the vehicle's: vehicle_parameters_check). */
int gains_check(const Gains *g, char *msg, size_t size);

double virtual_target_speed(double x, double y, double psi, double u, double v, const PathPoint *point, const Gains *g);
Frame frame(double x, double y, double psi, double u, double v, const PathPoint *point);
/* frame_: frame() of the same arguments, or NULL to evaluate it */
Guidance guidance(double x, double y, double psi, double u, double v, const PathPoint *point, const VehicleParameters *p,
                  const Gains *g, const Frame *frame_);
/* current: NULL (still water) or the current (V_cx, V_cy) the law compensates; frame_ as for guidance */
ControlOutput control_law(double x, double y, double psi, double u, double v, double r, const PathPoint *point, double u_d,
                          double u_d_dot, double u_d_ddot, const VehicleParameters *p, const Gains *g, int track_total_speed,
                          const double *current, const Frame *frame_);

double lyapunov_V2(const ControlOutput *out, double r);
double lyapunov_V2_rate(const ControlOutput *out, double r, const Gains *g);

/* Rates (p_hat_x', p_hat_y', V_hat_x', V_hat_y') of the constant-current estimator. */
void current_estimator_rates(double x, double y, double psi, double u_r, double v_r, double p_hat_x, double p_hat_y,
                             double V_hat_x, double V_hat_y, double k_p, double k_c, double rates[4]);

#endif
