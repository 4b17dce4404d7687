/* The horizontal-plane AUV plant: see vehicle_model.h and src/auvsync_core/vehicle_model.py. */
#include "vehicle_model.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>

#include "pyfloat.h"

const char *const VEHICLE_COEFFICIENT_NAMES[VEHICLE_N_COEFFICIENTS] = {
    "m", "I_z", "X_udot", "Y_vdot", "N_rdot", "X_uabsu", "X_vv", "Y_uv", "Y_vabsv", "Y_ur", "N_uv", "N_vabsv",
    "N_ur", "N_rabsr", "length"};

static void coefficient_values(const VehicleParameters *p, double out[VEHICLE_N_COEFFICIENTS]) {
    out[0] = p->m;
    out[1] = p->I_z;
    out[2] = p->X_udot;
    out[3] = p->Y_vdot;
    out[4] = p->N_rdot;
    out[5] = p->X_uabsu;
    out[6] = p->X_vv;
    out[7] = p->Y_uv;
    out[8] = p->Y_vabsv;
    out[9] = p->Y_ur;
    out[10] = p->N_uv;
    out[11] = p->N_vabsv;
    out[12] = p->N_ur;
    out[13] = p->N_rabsr;
    out[14] = p->length;
}

int vehicle_parameters_check(const VehicleParameters *p, char *msg, size_t size) {
    double values[VEHICLE_N_COEFFICIENTS], masses[3];
    const char *mass_names[3] = {"m_u", "m_v", "m_r"};
    const int positive[3] = {0, 1, 14}; /* m, I_z, length */
    char r1[32], r2[32];
    int i;
    coefficient_values(p, values);
    for (i = 0; i < VEHICLE_N_COEFFICIENTS; i++) {
        if (!isfinite(values[i])) {
            py_repr(values[i], r1, sizeof r1);
            snprintf(msg, size, "vehicle parameter %s must be finite, got %s", VEHICLE_COEFFICIENT_NAMES[i], r1);
            return -1;
        }
    }
    for (i = 0; i < 3; i++) {
        if (values[positive[i]] <= 0.0) {
            py_repr(values[positive[i]], r1, sizeof r1);
            snprintf(msg, size, "vehicle parameter %s must be > 0, got %s", VEHICLE_COEFFICIENT_NAMES[positive[i]], r1);
            return -1;
        }
    }
    masses[0] = vehicle_m_u(p);
    masses[1] = vehicle_m_v(p);
    masses[2] = vehicle_m_r(p);
    for (i = 0; i < 3; i++) {
        if (masses[i] <= 0.0) {
            py_repr(masses[i], r1, sizeof r1);
            snprintf(msg, size, "vehicle parameters give %s = %s <= 0 (check m/I_z and the added mass)", mass_names[i], r1);
            return -1;
        }
    }
    if (!(vehicle_m_ur(p) < vehicle_m_v(p))) {
        py_repr(vehicle_m_ur(p), r1, sizeof r1);
        py_repr(vehicle_m_v(p), r2, sizeof r2);
        snprintf(msg, size,
                 "vehicle parameters give m_ur = m - Y_ur = %s >= m_v = m - Y_vdot = %s: "
                 "a bow-dominant vehicle is not supported by the torque law", r1, r2);
        return -1;
    }
    return 0;
}

const char *vehicle_error_text(int code) {
    switch (code) {
    case VEHICLE_DOMAIN_ERROR: return "ValueError: math domain error";
    case VEHICLE_OVERFLOW: return "OverflowError: cannot convert float infinity to integer";
    case VEHICLE_NAN_COUNT: return "ValueError: cannot convert float NaN to integer";
    default: return "";
    }
}

double vehicle_m_u(const VehicleParameters *p) { return p->m - p->X_udot; }
double vehicle_m_v(const VehicleParameters *p) { return p->m - p->Y_vdot; }
double vehicle_m_r(const VehicleParameters *p) { return p->I_z - p->N_rdot; }
double vehicle_m_ur(const VehicleParameters *p) { return p->m - p->Y_ur; }

double surge_damping(double u, double v, const VehicleParameters *p) {
    return -(p->X_uabsu * u * fabs(u) + p->X_vv * v * v);
}

double sway_damping(double u, double v, const VehicleParameters *p) {
    return -(p->Y_uv * u * v + p->Y_vabsv * v * fabs(v));
}

double yaw_damping(double u, double v, double r, const VehicleParameters *p) {
    return -(p->N_uv * u * v + p->N_vabsv * v * fabs(v) + p->N_ur * u * r + p->N_rabsr * r * fabs(r));
}

void accelerations(double u, double v, double r, double F, double Gamma, const VehicleParameters *p, double acc[3]) {
    acc[0] = (F - surge_damping(u, v, p)) / vehicle_m_u(p);
    acc[1] = -(vehicle_m_ur(p) * u * r + sway_damping(u, v, p)) / vehicle_m_v(p);
    acc[2] = (Gamma - yaw_damping(u, v, r, p)) / vehicle_m_r(p);
}

int state_derivative(const double state[6], double F, double Gamma, const VehicleParameters *p, double d[6]) {
    double psi = state[2], u = state[3], v = state[4], r = state[5];
    double c, s, acc[3];
    if (isinf(psi)) return VEHICLE_DOMAIN_ERROR;
    c = cos(psi);
    s = sin(psi);
    accelerations(u, v, r, F, Gamma, p, acc);
    d[0] = u * c - v * s;
    d[1] = u * s + v * c;
    d[2] = r;
    d[3] = acc[0];
    d[4] = acc[1];
    d[5] = acc[2];
    return 0;
}

int integrate_held_inputs(double state[6], double F, double Gamma, const VehicleParameters *p, double h,
                          double max_substep) {
    return integrate_linear_inputs(state, F, 0.0, Gamma, 0.0, p, h, max_substep);
}

/* the number of sub-steps, max(1, ceil(h / max_substep - 1e-9)); infinite or NaN where Python's math.ceil raises */
static double substeps(double h, double max_substep) {
    double n = ceil(h / max_substep - 1e-9);
    return 1.0 < n || isnan(n) ? n : 1.0;
}

/* where math.ceil of the sub-step count raises in the Python: an infinite (OverflowError) or NaN (ValueError) count */
static int substeps_fail(double n) {
    if (isinf(n)) return VEHICLE_OVERFLOW;
    if (isnan(n)) return VEHICLE_NAN_COUNT;
    return 0;
}

/* out = x + c k, element by element (the stage states of RK4) */
static void axpy(int size, const double *x, double c, const double *k, double *out) {
    int j;
    for (j = 0; j < size; j++) out[j] = x[j] + c * k[j];
}

/* x += h6 (a + 2 b + 2 c + d): the RK4 update */
static void rk4_update(int size, double *x, double h6, const double *a, const double *b, const double *c,
                       const double *d) {
    int j;
    for (j = 0; j < size; j++) x[j] = x[j] + h6 * (a[j] + 2.0 * b[j] + 2.0 * c[j] + d[j]);
}

int integrate_linear_inputs(double state[6], double F, double F_dot, double Gamma, double Gamma_dot,
                            const VehicleParameters *p, double h, double max_substep) {
    double n, dt, half, h6, tau, F0, G0, Fm, Gm, F1, G1;
    double k1[6], k2[6], k3[6], k4[6], tmp[6];
    int64_t i;
    if (h <= 0.0) return 0;
    n = substeps(h, max_substep);
    if (substeps_fail(n)) return substeps_fail(n);
    dt = h / n;
    half = 0.5 * dt;
    h6 = dt / 6.0;
    for (i = 0; (double)i < n; i++) {
        tau = (double)i * dt;
        F0 = F + F_dot * tau;
        G0 = Gamma + Gamma_dot * tau;
        Fm = F0 + F_dot * half;
        Gm = G0 + Gamma_dot * half;
        F1 = F0 + F_dot * dt;
        G1 = G0 + Gamma_dot * dt;
        if (state_derivative(state, F0, G0, p, k1)) return VEHICLE_DOMAIN_ERROR;
        axpy(6, state, half, k1, tmp);
        if (state_derivative(tmp, Fm, Gm, p, k2)) return VEHICLE_DOMAIN_ERROR;
        axpy(6, state, half, k2, tmp);
        if (state_derivative(tmp, Fm, Gm, p, k3)) return VEHICLE_DOMAIN_ERROR;
        axpy(6, state, dt, k3, tmp);
        if (state_derivative(tmp, F1, G1, p, k4)) return VEHICLE_DOMAIN_ERROR;
        rk4_update(6, state, h6, k1, k2, k3, k4);
    }
    return 0;
}

ActuatorLimits no_limits(void) {
    ActuatorLimits l;
    l.F_min = -INFINITY;
    l.F_max = INFINITY;
    l.Gamma_max = INFINITY;
    l.tau_F = 0.0;
    l.tau_Gamma = 0.0;
    l.ideal = 1;
    return l;
}

int actuator_limits_check(const ActuatorLimits *limits, char *msg, size_t size) {
    const char *names[5] = {"F_min", "F_max", "Gamma_max", "tau_F", "tau_Gamma"};
    double values[5];
    char r1[32], r2[32];
    int i;
    values[0] = limits->F_min;
    values[1] = limits->F_max;
    values[2] = limits->Gamma_max;
    values[3] = limits->tau_F;
    values[4] = limits->tau_Gamma;
    for (i = 0; i < 5; i++) {
        if (isnan(values[i])) {
            snprintf(msg, size, "limit %s must be a number, got nan", names[i]);
            return -1;
        }
    }
    py_repr(limits->F_min, r1, sizeof r1);
    py_repr(limits->F_max, r2, sizeof r2);
    if (!(limits->F_min < limits->F_max)) {
        snprintf(msg, size, "limits need F_min < F_max, got F_min = %s, F_max = %s", r1, r2);
        return -1;
    }
    if (!(limits->F_max > 0.0)) {
        snprintf(msg, size, "limit F_max must be > 0 (the vehicle must be able to move forward), got %s", r2);
        return -1;
    }
    if (!(limits->Gamma_max > 0.0)) {
        py_repr(limits->Gamma_max, r1, sizeof r1);
        snprintf(msg, size, "limit Gamma_max must be > 0, got %s", r1);
        return -1;
    }
    for (i = 3; i < 5; i++) {
        if (!(0.0 <= values[i] && values[i] < INFINITY)) {
            py_repr(values[i], r1, sizeof r1);
            snprintf(msg, size, "limit %s must be >= 0 and finite, got %s", names[i], r1);
            return -1;
        }
    }
    return 0;
}

void saturate(const ActuatorLimits *limits, double F, double Gamma, double out[2]) {
    out[0] = F < limits->F_min ? limits->F_min : (F > limits->F_max ? limits->F_max : F);
    out[1] = Gamma < -limits->Gamma_max ? -limits->Gamma_max : (Gamma > limits->Gamma_max ? limits->Gamma_max : Gamma);
}

void applied_forces(double F_a, double Gamma_a, double F_cmd, double Gamma_cmd, const ActuatorLimits *limits,
                    double out[2]) {
    double S[2];
    if (limits->ideal) {
        out[0] = F_cmd;
        out[1] = Gamma_cmd;
        return;
    }
    saturate(limits, F_cmd, Gamma_cmd, S);
    out[0] = limits->tau_F > 0.0 ? F_a : S[0];
    out[1] = limits->tau_Gamma > 0.0 ? Gamma_a : S[1];
}

int relative_state_derivative(const double state[6], double F, double Gamma, const VehicleParameters *p, double V_cx,
                              double V_cy, double d[6]) {
    double psi = state[2], u_r = state[3], v_r = state[4], r = state[5];
    double c, s, acc[3];
    if (isinf(psi)) return VEHICLE_DOMAIN_ERROR;
    c = cos(psi);
    s = sin(psi);
    accelerations(u_r, v_r, r, F, Gamma, p, acc);
    d[0] = u_r * c - v_r * s + V_cx;
    d[1] = u_r * s + v_r * c + V_cy;
    d[2] = r;
    d[3] = acc[0];
    d[4] = acc[1];
    d[5] = acc[2];
    return 0;
}

double lag_response(double x0, double c0, double c1, double tau_c, double s) {
    return x0 + (x0 - c0 + tau_c * c1) * expm1(-s / tau_c) + c1 * s;
}

void substep_forces(double F_a, double Gamma_a, const double S0[2], const double S1[2], const double S[2], double s,
                    double dt, const ActuatorLimits *limits, double out[2]) {
    if (limits->tau_F > 0.0) {
        out[0] = lag_response(F_a, S0[0], (S1[0] - S0[0]) / dt, limits->tau_F, s);
    } else {
        out[0] = S[0];
    }
    if (limits->tau_Gamma > 0.0) {
        out[1] = lag_response(Gamma_a, S0[1], (S1[1] - S0[1]) / dt, limits->tau_Gamma, s);
    } else {
        out[1] = S[1];
    }
}

/* the deriv of integrate_plant: the hull in the current at (t, z[0], z[1]) under the forces A */
static int plant_deriv(const double z[6], double t, const double A[2], const VehicleParameters *p,
                       CurrentFunction current, void *ctx, double d[6]) {
    double V_cx = 0.0, V_cy = 0.0;
    if (current != NULL) current(ctx, t, z[0], z[1], &V_cx, &V_cy);
    return relative_state_derivative(z, A[0], A[1], p, V_cx, V_cy, d);
}

int integrate_plant(double z[8], double t0, double F, double F_dot, double Gamma, double Gamma_dot,
                    const VehicleParameters *p, double h, double max_substep, const ActuatorLimits *limits,
                    CurrentFunction current, void *ctx) {
    double n, dt, half, h6, tau, t, F0, G0, Fm, Gm, F1, G1;
    double S0[2], Sm[2], S1[2], A0[2], Am[2], A1[2];
    double k1[6], k2[6], k3[6], k4[6], tmp[6];
    double F_a = z[6], G_a = z[7];
    int lags = limits->tau_F > 0.0 || limits->tau_Gamma > 0.0;
    int64_t i;
    if (h <= 0.0) return 0;
    n = substeps(h, max_substep);
    if (substeps_fail(n)) return substeps_fail(n);
    dt = h / n;
    half = 0.5 * dt;
    h6 = dt / 6.0;
    for (i = 0; (double)i < n; i++) {
        tau = (double)i * dt;
        t = t0 + tau;
        F0 = F + F_dot * tau;
        G0 = Gamma + Gamma_dot * tau;
        Fm = F0 + F_dot * half;
        Gm = G0 + Gamma_dot * half;
        F1 = F0 + F_dot * dt;
        G1 = G0 + Gamma_dot * dt;
        saturate(limits, F0, G0, S0);
        saturate(limits, Fm, Gm, Sm);
        saturate(limits, F1, G1, S1);
        substep_forces(F_a, G_a, S0, S1, S0, 0.0, dt, limits, A0);
        substep_forces(F_a, G_a, S0, S1, Sm, half, dt, limits, Am);
        substep_forces(F_a, G_a, S0, S1, S1, dt, dt, limits, A1);
        if (plant_deriv(z, t, A0, p, current, ctx, k1)) return VEHICLE_DOMAIN_ERROR;
        axpy(6, z, half, k1, tmp);
        if (plant_deriv(tmp, t + half, Am, p, current, ctx, k2)) return VEHICLE_DOMAIN_ERROR;
        axpy(6, z, half, k2, tmp);
        if (plant_deriv(tmp, t + half, Am, p, current, ctx, k3)) return VEHICLE_DOMAIN_ERROR;
        axpy(6, z, dt, k3, tmp);
        if (plant_deriv(tmp, t + dt, A1, p, current, ctx, k4)) return VEHICLE_DOMAIN_ERROR;
        rk4_update(6, z, h6, k1, k2, k3, k4);
        if (lags) {
            F_a = limits->tau_F > 0.0 ? A1[0] : F_a;
            G_a = limits->tau_Gamma > 0.0 ? A1[1] : G_a;
            /* min(max(F_a, F_min), F_max), min(max(G_a, -Gamma_max), Gamma_max) */
            F_a = limits->F_min > F_a ? limits->F_min : F_a;
            F_a = limits->F_max < F_a ? limits->F_max : F_a;
            G_a = -limits->Gamma_max > G_a ? -limits->Gamma_max : G_a;
            G_a = limits->Gamma_max < G_a ? limits->Gamma_max : G_a;
        }
    }
    z[6] = F_a;
    z[7] = G_a;
    return 0;
}
