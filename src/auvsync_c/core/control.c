/* Path-following control law: the C twin of src/auvsync_core/control.py (see control.h). */
#include "control.h"

#include <math.h>
#include <stdio.h>

#include "current.h"
#include "pyfloat.h"

#define SMALL_ANGLE 1e-4

int gains_check(const Gains *g, char *msg, size_t size) {
    const char *names[5] = {"k0", "k1", "k2", "k3", "k4"};
    double values[5];
    char text[40];
    int i;
    values[0] = g->k0;
    values[1] = g->k1;
    values[2] = g->k2;
    values[3] = g->k3;
    values[4] = g->k4;
    for (i = 0; i < 5; i++) {
        py_repr(values[i], text, sizeof text);
        if (!isfinite(values[i])) {
            snprintf(msg, size, "gain %s must be a finite number, got %s", names[i], text);
            return -1;
        }
        if (values[i] <= 0.0) {
            snprintf(msg, size, "gain %s must be > 0, got %s", names[i], text);
            return -1;
        }
    }
    return 0;
}

/* sin(h)/h and its derivative (h cos h - sin h)/h^2, series near 0 */
static void sinc_and_derivative(double h, double *sinc, double *dsinc) {
    int small = fabs(h) < SMALL_ANGLE;
    double h_safe = small ? 1.0 : h;
    double h2 = h * h;
    *sinc = small ? 1.0 - h2 / 6.0 : sin(h_safe) / h_safe;
    *dsinc = small ? -h / 3.0 + h * h2 / 30.0 : (h_safe * cos(h_safe) - sin(h_safe)) / (h_safe * h_safe);
}

/* _frenet: (s_e, y_e, psi_e, cos psi_e, sin psi_e) into f */
static void frenet(double x, double y, double psi, double beta, const PathPoint *point, Frame *f) {
    frenet_errors(x, y, point, &f->s_e, &f->y_e);
    f->psi_e = wrap_angle(psi + beta - point->psi_F);
    f->cos_e = cos(f->psi_e);
    f->sin_e = sin(f->psi_e);
}

double virtual_target_speed(double x, double y, double psi, double u, double v, const PathPoint *point, const Gains *g) {
    Frame f;
    frenet(x, y, psi, atan2(v, u), point, &f);
    return g->k1 * f.s_e + sqrt(u * u + v * v) * f.cos_e;
}

Frame frame(double x, double y, double psi, double u, double v, const PathPoint *point) {
    Frame f;
    f.beta = atan2(v, u);
    f.v_t = sqrt(u * u + v * v);
    frenet(x, y, psi, f.beta, point, &f);
    return f;
}

static double clip(double value, double lower, double upper) {
    return value < lower ? lower : (value > upper ? upper : value);
}

static double sign(double value) {
    return value > 0.0 ? 1.0 : (value < 0.0 ? -1.0 : 0.0);
}

Guidance guidance(double x, double y, double psi, double u, double v, const PathPoint *point, const VehicleParameters *p,
                  const Gains *g, const Frame *frame_) {
    Frame f = frame_ == NULL ? frame(x, y, psi, u, v, point) : *frame_;
    double s_dot = g->k1 * f.s_e + f.v_t * f.cos_e;
    double l = p->length;
    double Delta = 2.0 * l - l * clip(g->k0 * fabs(point->c_c), 0.0, 1.0);
    Guidance out;
    out.s_e = f.s_e;
    out.y_e = f.y_e;
    out.psi_e = f.psi_e;
    out.delta = atan(-f.y_e / Delta);
    out.s_dot = s_dot;
    out.xi_dot = s_dot / point->ratio;
    out.ratio_dot = point->ratio_rate * s_dot / point->ratio;
    return out;
}

ControlOutput control_law(double x, double y, double psi, double u, double v, double r, const PathPoint *point, double u_d,
                          double u_d_dot, double u_d_ddot, const VehicleParameters *p, const Gains *g, int track_total_speed,
                          const double *current, const Frame *frame_) {
    double k0 = g->k0, k1 = g->k1, k2 = g->k2, k3 = g->k3, k4 = g->k4;
    double m_u = vehicle_m_u(p), m_v = vehicle_m_v(p), m_r = vehicle_m_r(p), m_ur = vehicle_m_ur(p);
    double l = p->length;
    double c_c = point->c_c, g_c = point->g_c, h_c = point->h_c;
    double v_t2, v_t, beta, s_e, y_e, psi_e, cos_e, sin_e, u_c, v_c, u_r, v_r, abs_u, abs_v, d_u, d_v, d_r;
    double v_r_dot, v_dot, u_ref, u_ref_dot, u_dot, u_r_dot, F, beta_dot, v_t_dot, s_dot;
    double psi_e_dot, s_e_dot, y_e_dot, s_ddot, c_dot, c_ddot, z, sat, Delta, sign_c, Delta_dot, Delta_ddot, delta;
    double num, den, delta_dot, e_psi, mid, half, sinc, dsinc, cos_mid, S, r_d;
    double y_e_ddot, num_dot, den_dot, delta_ddot, e_psi_dot, mid_dot, S_dot, d_v_dot, v_ddot_0, dv_ddot_dr;
    double u_ref_ddot_0, du_ddot_dr, u_ddot_0, beta_ddot_0, A, B, e_r, r_dot, r_d_dot, Gamma;
    int inside;
    Frame f;
    ControlOutput out;

    /* --- vehicle speeds and accelerations from the model ----------------- */
    v_t2 = u * u + v * v;
    f = frame_ == NULL ? frame(x, y, psi, u, v, point) : *frame_;
    v_t = f.v_t;
    beta = f.beta;
    s_e = f.s_e;
    y_e = f.y_e;
    psi_e = f.psi_e;
    cos_e = f.cos_e;
    sin_e = f.sin_e;
    if (current == NULL) {
        u_c = v_c = 0.0;
        u_r = u;
        v_r = v;
    } else {
        body_components(current[0], current[1], psi, &u_c, &v_c);
        u_r = u - u_c;
        v_r = v - v_c;
    }
    abs_u = fabs(u_r);
    abs_v = fabs(v_r);
    d_u = -(p->X_uabsu * u_r * abs_u + p->X_vv * v_r * v_r);
    d_v = -(p->Y_uv * u_r * v_r + p->Y_vabsv * v_r * abs_v);
    d_r = -(p->N_uv * u_r * v_r + p->N_vabsv * v_r * abs_v + p->N_ur * u_r * r + p->N_rabsr * r * fabs(r));
    /* over ground: v' = v_r' + v_c' with v_c' = -r u_c for a constant current */
    v_r_dot = -(m_ur * u_r * r + d_v) / m_v;
    v_dot = v_r_dot - r * u_c;
    if (track_total_speed) {
        /* surge reference that gives the total speed u_d with the current sway */
        double q = u_d * u_d - v * v;
        u_ref = sqrt(q > 0.25 * u_d * u_d ? q : 0.25 * u_d * u_d);
        u_ref_dot = (u_d * u_d_dot - v * v_dot) / u_ref;
    } else {
        u_ref = u_d;
        u_ref_dot = u_d_dot;
    }
    u_dot = u_ref_dot - k4 * (u - u_ref); /* imposed by eq. (18) */
    u_r_dot = u_dot - r * v_c;            /* u_c' = r v_c for a constant current */
    F = m_u * u_r_dot + d_u;
    beta_dot = (u * v_dot - v * u_dot) / v_t2;
    v_t_dot = (u * u_dot + v * v_dot) / v_t;

    /* --- Serret-Frenet errors and the virtual target, eq. (10) ------------ */
    s_dot = k1 * s_e + v_t * cos_e;

    /* --- error rates, eq. (2) --------------------------------------------- */
    psi_e_dot = r + beta_dot - c_c * s_dot;
    s_e_dot = -s_dot * (1.0 - c_c * y_e) + v_t * cos_e;
    y_e_dot = -c_c * s_dot * s_e + v_t * sin_e;
    s_ddot = k1 * s_e_dot + v_t_dot * cos_e - v_t * sin_e * psi_e_dot;
    c_dot = g_c * s_dot;
    c_ddot = h_c * s_dot * s_dot + g_c * s_ddot;

    /* --- guidance, eqs. (4)-(5) ------------------------------------------- */
    z = k0 * fabs(c_c);
    inside = (z > 0.0) * (z < 1.0);
    sat = clip(z, 0.0, 1.0);
    Delta = 2.0 * l - l * sat;
    sign_c = sign(c_c);
    Delta_dot = inside ? -l * k0 * sign_c * c_dot : 0.0;
    Delta_ddot = inside ? -l * k0 * sign_c * c_ddot : 0.0;
    delta = atan(-y_e / Delta);
    num = -y_e_dot * Delta + y_e * Delta_dot;
    den = Delta * Delta + y_e * y_e;
    delta_dot = num / den;
    e_psi = psi_e - delta; /* heading error to the guidance angle */

    /* --- S(psi_e, delta) = (sin psi_e - sin delta) / (psi_e - delta) ------ */
    mid = 0.5 * (psi_e + delta);
    half = 0.5 * e_psi;
    sinc_and_derivative(half, &sinc, &dsinc);
    cos_mid = cos(mid);
    S = cos_mid * sinc;

    /* --- yaw-rate reference, eq. (11) ------------------------------------- */
    r_d = delta_dot - y_e * v_t * S - k2 * e_psi - beta_dot + c_c * s_dot;

    /* --- its time derivative along the closed loop (r' = 0 part) ---------- */
    y_e_ddot = -(c_dot * s_dot * s_e + c_c * s_ddot * s_e + c_c * s_dot * s_e_dot) + v_t_dot * sin_e + v_t * cos_e * psi_e_dot;
    num_dot = -y_e_ddot * Delta + y_e * Delta_ddot;
    den_dot = 2.0 * (Delta * Delta_dot + y_e * y_e_dot);
    delta_ddot = (num_dot * den - num * den_dot) / (den * den);
    e_psi_dot = psi_e_dot - delta_dot;
    mid_dot = 0.5 * (psi_e_dot + delta_dot);
    S_dot = -sin(mid) * mid_dot * sinc + cos_mid * dsinc * 0.5 * e_psi_dot;
    /* v'' and u'' with r' = 0, and their sensitivities to r' (eq. (17)) */
    d_v_dot = -(p->Y_uv * (u_r_dot * v_r + u_r * v_r_dot) + 2.0 * p->Y_vabsv * abs_v * v_r_dot);
    /* v'' = v_r'' - r' u_c - r u_c', u_c' = r v_c */
    v_ddot_0 = -(m_ur * u_r_dot * r + d_v_dot) / m_v - r * r * v_c;
    dv_ddot_dr = -m_ur * u_r / m_v - u_c;
    if (track_total_speed) {
        u_ref_ddot_0 = (u_d_dot * u_d_dot + u_d * u_d_ddot - v_dot * v_dot - v * v_ddot_0 - u_ref_dot * u_ref_dot) / u_ref;
        du_ddot_dr = -v * dv_ddot_dr / u_ref;
    } else {
        u_ref_ddot_0 = u_d_ddot;
        du_ddot_dr = 0.0;
    }
    u_ddot_0 = u_ref_ddot_0 - k4 * (u_dot - u_ref_dot);
    beta_ddot_0 = (u * v_ddot_0 - v * u_ddot_0) / v_t2 - 2.0 * v_t_dot / v_t * beta_dot;
    A = delta_ddot - (y_e_dot * v_t * S + y_e * v_t_dot * S + y_e * v_t * S_dot) - k2 * e_psi_dot - beta_ddot_0 + c_dot * s_dot +
        c_c * s_ddot;
    B = -(u * dv_ddot_dr - v * du_ddot_dr) / v_t2;

    /* --- backstepping torque, eqs. (13)/(15) ------------------------------ */
    e_r = r - r_d;
    r_dot = (A - k3 * e_r - e_psi) / (1.0 - B);
    r_d_dot = A + B * r_dot;
    Gamma = m_r * r_dot + d_r;

    out.F = F;
    out.Gamma = Gamma;
    out.s_dot = s_dot;
    out.lam_dot = s_dot / point->sigma;
    out.xi_dot = s_dot / point->ratio;
    out.ratio = point->ratio;
    out.ratio_dot = point->ratio_rate * s_dot / point->ratio;
    out.s_ddot = s_ddot;
    out.s_e = s_e;
    out.y_e = y_e;
    out.psi_e = psi_e;
    out.delta = delta;
    out.Delta = Delta;
    out.r_d = r_d;
    out.r_d_dot = r_d_dot;
    out.beta = beta;
    out.v_t = v_t;
    return out;
}

double lyapunov_V2(const ControlOutput *out, double r) {
    double e_psi = out->psi_e - out->delta;
    double e_r = r - out->r_d;
    return 0.5 * (out->s_e * out->s_e + out->y_e * out->y_e + e_psi * e_psi + e_r * e_r);
}

double lyapunov_V2_rate(const ControlOutput *out, double r, const Gains *g) {
    double e_psi = out->psi_e - out->delta;
    double e_r = r - out->r_d;
    return -(g->k1 * out->s_e * out->s_e + g->k2 * e_psi * e_psi +
             out->v_t * out->y_e * out->y_e / sqrt(out->y_e * out->y_e + out->Delta * out->Delta) + g->k3 * e_r * e_r);
}

void current_estimator_rates(double x, double y, double psi, double u_r, double v_r, double p_hat_x, double p_hat_y,
                             double V_hat_x, double V_hat_y, double k_p, double k_c, double rates[4]) {
    double c = cos(psi);
    double s = sin(psi);
    double ex = x - p_hat_x;
    double ey = y - p_hat_y;
    rates[0] = u_r * c - v_r * s + V_hat_x + k_p * ex;
    rates[1] = u_r * s + v_r * c + V_hat_y + k_p * ey;
    rates[2] = k_c * ex;
    rates[3] = k_c * ey;
}
