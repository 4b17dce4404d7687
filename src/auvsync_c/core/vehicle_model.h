/* The horizontal-plane AUV plant in C99: the twin of src/auvsync_core/vehicle_model.py (Xiang, Liu, Lapierre,
 * Jouvencel 2012, eqs. (1) and (3); the current as in Fossen 2011, Sec. 10.3; saturated, lagged actuators).
 * Frames, signs and equations are stated once, in that module's docstring and comments; this file mirrors it
 * function for function, in the same order of operations.  Pure functions and plain structs, no FMI. */
#ifndef AUVSYNC_VEHICLE_MODEL_H
#define AUVSYNC_VEHICLE_MODEL_H

#include <stddef.h>

/* VehicleParameters: rigid-body and hydrodynamic coefficients (SI units; see vehicle_model.py for each) */
typedef struct {
    double m, I_z, X_udot, Y_vdot, N_rdot, X_uabsu, X_vv, Y_uv, Y_vabsv, Y_ur, N_uv, N_vabsv, N_ur, N_rabsr, length;
} VehicleParameters;

/* what the derivative and the integrators return where the Python raises (0: done):
 * math.cos of an infinite yaw ("ValueError: math domain error"), math.ceil of an infinite sub-step count
 * ("OverflowError: cannot convert float infinity to integer") or of a NaN one ("ValueError: cannot convert
 * float NaN to integer"); vehicle_error_text gives the Python's "<Type>: <message>". */
enum { VEHICLE_DOMAIN_ERROR = -1, VEHICLE_OVERFLOW = -2, VEHICLE_NAN_COUNT = -3 };
const char *vehicle_error_text(int code);

/* the fields of VehicleParameters in declaration order, as in the Python dataclass */
#define VEHICLE_N_COEFFICIENTS 15
extern const char *const VEHICLE_COEFFICIENT_NAMES[VEHICLE_N_COEFFICIENTS];

/* VehicleParameters.__post_init__: 0 if valid, else -1 with the Python message in msg. */
int vehicle_parameters_check(const VehicleParameters *p, char *msg, size_t size);

/* the derived masses: m - X_udot, m - Y_vdot, I_z - N_rdot, m - Y_ur */
double vehicle_m_u(const VehicleParameters *p);
double vehicle_m_v(const VehicleParameters *p);
double vehicle_m_r(const VehicleParameters *p);
double vehicle_m_ur(const VehicleParameters *p);

/* d_u, d_v, d_r of eq. (3) */
double surge_damping(double u, double v, const VehicleParameters *p);
double sway_damping(double u, double v, const VehicleParameters *p);
double yaw_damping(double u, double v, double r, const VehicleParameters *p);

/* (u', v', r') of eq. (3) into acc[3] */
void accelerations(double u, double v, double r, double F, double Gamma, const VehicleParameters *p, double acc[3]);

/* d/dt of (x, y, psi, u, v, r) into d[6].  Returns 0, or VEHICLE_DOMAIN_ERROR (d untouched) where Python's
 * math.cos raises: psi infinite (a diverged state). */
int state_derivative(const double state[6], double F, double Gamma, const VehicleParameters *p, double d[6]);

/* advance state[6] in place over h: ceil(h / max_substep) RK4 sub-steps, inputs held or ramped.  Return 0, or a
 * VEHICLE_* code where the Python raises (the state then partly advanced). */
int integrate_held_inputs(double state[6], double F, double Gamma, const VehicleParameters *p, double h,
                           double max_substep);
int integrate_linear_inputs(double state[6], double F, double F_dot, double Gamma, double Gamma_dot,
                             const VehicleParameters *p, double h, double max_substep);

/* ActuatorLimits: saturation and first-order lags.  ideal = 1 is the Python NO_LIMITS object (the commands act
 * as they are, whatever the other fields say), tested there by identity. */
typedef struct {
    double F_min, F_max, Gamma_max, tau_F, tau_Gamma;
    int ideal;
} ActuatorLimits;

/* NO_LIMITS */
ActuatorLimits no_limits(void);

/* ActuatorLimits.__post_init__: 0 if valid, else -1 with the Python message in msg. */
int actuator_limits_check(const ActuatorLimits *limits, char *msg, size_t size);

/* ActuatorLimits.saturate: (sat(F), sat(Gamma)) into out[2] */
void saturate(const ActuatorLimits *limits, double F, double Gamma, double out[2]);

/* applied_forces: the lag state, or the saturated command where there is no lag, into out[2] */
void applied_forces(double F_a, double Gamma_a, double F_cmd, double Gamma_cmd, const ActuatorLimits *limits,
                    double out[2]);

/* relative_state_derivative: d/dt of the water-relative state (x, y, psi, u_r, v_r, r) in a current; 0, or
 * VEHICLE_DOMAIN_ERROR as state_derivative */
int relative_state_derivative(const double state[6], double F, double Gamma, const VehicleParameters *p, double V_cx,
                               double V_cy, double d[6]);

/* lag_response: x(s) of tau_c x' = c0 + c1 s - x, x(0) = x0, exactly */
double lag_response(double x0, double c0, double c1, double tau_c, double s);

/* substep_forces: what acts on the hull at time s of a sub-step (S0, S1, S: saturated commands), into out[2] */
void substep_forces(double F_a, double Gamma_a, const double S0[2], const double S1[2], const double S[2], double s,
                    double dt, const ActuatorLimits *limits, double out[2]);

/* the current of integrate_plant: (V_cx, V_cy) at (t, x, y); ctx is the caller's */
typedef void (*CurrentFunction)(void *ctx, double t, double x, double y, double *V_cx, double *V_cy);

/* integrate_plant: advance z = (x, y, psi, u_r, v_r, r, F_a, Gamma_a) in place over [t0, t0 + h];
 * current NULL: still water.  Returns 0, or a VEHICLE_* code as integrate_linear_inputs. */
int integrate_plant(double z[8], double t0, double F, double F_dot, double Gamma, double Gamma_dot,
                     const VehicleParameters *p, double h, double max_substep, const ActuatorLimits *limits,
                     CurrentFunction current, void *ctx);

#endif
