/* Path-following controller FMU: the C twin of src/controller_fmu/slave.py, hook for hook.
 *
 * A sampled-data controller: the outputs are computed from the inputs of a communication point
 * and the virtual target's lambda there, held over the step (direct feedthrough, computed when an
 * output is read after new inputs or at the start of doStep); F_dot and Gamma_dot carry the slope
 * of the last two samples (command_hold = 1); doStep advances lambda, s, xi (and the current
 * estimator's states with current_compensation = 2) by two-step Adams-Bashforth (Euler on the
 * first step).  The law is src/auvsync_c/core/control.c; the path, path_parameters.c. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "coefficients.h"
#include "control.h"
#include "diagnose.h"
#include "pyfloat.h"
#include "path_parameters.h"

#define MESSAGE 1024

static void path_parameters_of(const ModelVariables *v, PathParameters *p) {
    memset(p, 0, sizeof *p);
    p->path_type = v->path_type;
    p->path_offset = v->path_offset;
    p->line_x0 = v->line_x0;
    p->line_y0 = v->line_y0;
    p->line_chi = v->line_chi;
    p->circle_x_c = v->circle_x_c;
    p->circle_y_c = v->circle_y_c;
    p->circle_R = v->circle_R;
    p->circle_direction = v->circle_direction;
    p->circle_theta0 = v->circle_theta0;
    p->poly_a[0] = v->poly_a1;
    p->poly_a[1] = v->poly_a2;
    p->poly_a[2] = v->poly_a3;
    p->poly_a[3] = v->poly_a4;
    p->poly_a[4] = v->poly_a5;
    p->poly_b[0] = v->poly_b1;
    p->poly_b[1] = v->poly_b2;
    p->poly_b[2] = v->poly_b3;
    p->poly_b[3] = v->poly_b4;
    p->poly_b[4] = v->poly_b5;
    p->path_points = v->path_points;
    p->path_turn_radius = v->path_turn_radius;
    p->liss_x_c = v->liss_x_c;
    p->liss_y_c = v->liss_y_c;
    p->liss_A = v->liss_A;
    p->liss_B = v->liss_B;
    p->liss_a = v->liss_a;
    p->liss_b = v->liss_b;
    p->liss_phase = v->liss_phase;
}

/* The path of the current parameters in m->h (built at initialisation; again only when an FMU state of other
 * parameters was restored). */
static int path_parameters_equal(const PathParameters *a, const PathParameters *b) {
    PathParameters x, y;   /* the numbers byte for byte (with the zeroed padding), the texts as texts */
    memcpy(&x, a, sizeof x);
    memcpy(&y, b, sizeof y);
    x.path_points = y.path_points = NULL;
    return memcmp(&x, &y, sizeof x) == 0 && strcmp(a->path_points, b->path_points) == 0;
}

static void free_path(ModelInstance *m) {
    if (m->h.built) controller_path_free(&m->h.path);
    free(m->h.built_points);
    m->h.built_points = NULL;
    m->h.built = 0;
}

static ModelStatus ensure_path(ModelInstance *m) {
    PathParameters wanted;
    char msg[MESSAGE];
    size_t n;
    path_parameters_of(&m->v, &wanted);
    if (m->h.built && path_parameters_equal(&wanted, &m->h.built_from)) return MODEL_OK;
    free_path(m);
    n = strlen(wanted.path_points) + 1;
    m->h.built_points = (char *)malloc(n);
    if (m->h.built_points == NULL) return model_error(m, "path_points: out of memory for a text of %lu characters",
                                                      (unsigned long)(n - 1));
    memcpy(m->h.built_points, wanted.path_points, n);
    if (path_from_parameters(&wanted, &m->h.path, msg, sizeof msg)) {
        free_path(m);
        return model_error(m, "%s", msg);
    }
    memcpy(&m->h.built_from, &wanted, sizeof wanted);
    m->h.built_from.path_points = m->h.built_points;
    m->h.built = 1;
    return MODEL_OK;
}

/* _configure: the vehicle coefficients, the gains and the path of the parameters */
static ModelStatus configure(ModelInstance *m) {
    const ModelVariables *v = &m->v;
    char msg[MESSAGE];
    VehicleParameters p;
    Gains g;
    PARAMETERS_OF(v, p);
    if (vehicle_parameters_check(&p, msg, sizeof msg)) return model_error(m, "%s", msg);
    g.k0 = v->k0;
    g.k1 = v->k1;
    g.k2 = v->k2;
    g.k3 = v->k3;
    g.k4 = v->k4;
    if (gains_check(&g, msg, sizeof msg)) return model_error(m, "%s", msg);
    m->s.params = p;
    m->s.gains = g;
    return ensure_path(m);
}

static PathPoint target_point(const ModelInstance *m) {
    return controller_path_at(&m->h.path, m->s.lam);
}

/* _publish_state: the outputs of the virtual target alone, valid right after a step */
static void publish_state(ModelInstance *m) {
    m->v.lam = m->s.lam;
    m->v.s = m->s.s;
    m->v.xi = m->s.xi;
    m->v.path_ratio = target_point(m).ratio;
}

static ModelStatus start(ModelInstance *m) {
    ModelStatus status;
    m->stale = 0;
    status = configure(m);
    if (status > MODEL_WARNING) return status;
    m->s.configured = 1;
    m->s.lam = m->v.lambda0;
    m->s.s = m->v.s0;
    m->s.xi = m->v.xi0;
    publish_state(m);
    m->s.h_prev = 0.0;
    memset(m->s.est, 0, sizeof m->s.est);
    memset(m->s.est_rates, 0, sizeof m->s.est_rates);
    m->s.est_started = 0;
    m->dirty = 1;
    return MODEL_OK;
}

ModelStatus model_instantiate(ModelInstance *m) {
    m->dirty = 1;
    m->stale = 1;
    memset(&m->s.rates_prev, 0, sizeof m->s.rates_prev);
    return MODEL_OK;
}

ModelStatus model_setup_experiment(ModelInstance *m, double start_time) {
    (void)m;
    (void)start_time;
    return MODEL_OK;
}

ModelStatus model_enter_initialization(ModelInstance *m) {
    m->s.in_init = 1;
    return start(m);
}

ModelStatus model_exit_initialization(ModelInstance *m) {
    /* outputs are evaluated when first read (or at the first doStep) */
    m->s.in_init = 0;
    return start(m);
}

/* _compensated_current: the current the law is given (NULL for the paper's law), into current[2] */
static const double *compensated_current(ModelInstance *m, double current[2]) {
    ModelVariables *v = &m->v;
    int mode = v->current_compensation;
    if (mode == 1) {
        v->Vc_hat_x = v->current_x;
        v->Vc_hat_y = v->current_y;
        current[0] = v->current_x;
        current[1] = v->current_y;
        return current;
    }
    if (mode == 2) {
        /* the observer starts at the position of the first step (inputs may not be set yet when an output is
         * first read during initialisation) */
        double est[4];
        if (m->s.est_started) memcpy(est, m->s.est, sizeof est);
        else {
            est[0] = v->x;
            est[1] = v->y;
            est[2] = 0.0;
            est[3] = 0.0;
        }
        v->Vc_hat_x = est[2];
        v->Vc_hat_y = est[3];
        current_estimator_rates(v->x, v->y, v->psi, v->u_r, v->v_r, est[0], est[1], est[2], est[3], v->estimator_k_p,
                                v->estimator_k_c, m->s.est_rates);
        current[0] = est[2];
        current[1] = est[3];
        return current;
    }
    v->Vc_hat_x = v->Vc_hat_y = 0.0;
    return NULL;
}

static void hold_still(ModelInstance *m, const char *why) {
    ModelVariables *v = &m->v;
    model_warning(m, "%s: %s", m->instance_name, why);
    v->F = v->Gamma = v->s_dot = v->xi_dot = v->s_e = v->y_e = v->psi_e = v->delta = v->r_d = 0.0;
    v->F_dot = v->Gamma_dot = v->path_ratio_dot = 0.0;
    m->s.lam_dot = 0.0;
    memset(m->s.est_rates, 0, sizeof m->s.est_rates);
    publish_state(m);
    m->dirty = 0;
}

/* _explain: which input made the control law fail (the inputs of this sample and the virtual target) */
static ModelStatus law_failed(ModelInstance *m, const char *what) {
    static const char *const names[12] = {"x", "y", "psi", "u", "v", "r", "u_d", "u_d_dot", "current_x", "current_y", "lambda", "s"};
    const ModelVariables *v = &m->v;
    double values[12];
    char msg[MESSAGE];
    values[0] = v->x;
    values[1] = v->y;
    values[2] = v->psi;
    values[3] = v->u;
    values[4] = v->v;
    values[5] = v->r;
    values[6] = v->u_d;
    values[7] = v->u_d_dot;
    values[8] = v->current_x;
    values[9] = v->current_y;
    values[10] = m->s.lam;
    values[11] = m->s.s;
    explain(m->instance_name, what, m->s.t, names, values, 12, NULL, msg, sizeof msg);
    return model_error(m, "%s", msg);
}

ModelStatus model_refresh(ModelInstance *m) {
    ModelVariables *v = &m->v;
    ControlOutput out;
    PathPoint point;
    double current[2];
    const double *compensated;
    int total;
    ModelStatus status;
    if (m->stale && m->s.in_init) { /* parameters set during initialisation mode */
        status = start(m);
        if (status > MODEL_WARNING) return status;
    }
    if (!m->s.configured) return MODEL_OK; /* not initialised yet: outputs keep their start values */
    status = ensure_path(m);
    if (status > MODEL_WARNING) return status;
    if (v->u * v->u + v->v * v->v <= 0.0) {
        /* The law needs v_t > 0 (beta is undefined at rest): command nothing and say so, rather than fail. */
        hold_still(m, "the vehicle's total speed is zero; the law needs v_t > 0: commands set to zero");
        return MODEL_OK;
    }
    total = v->speed_mode == 1 && v->u_d > 0.0; /* a total speed of zero is no reference */
    point = target_point(m);
    compensated = compensated_current(m, current);
    out = control_law(v->x, v->y, v->psi, v->u, v->v, v->r, &point, v->u_d, v->u_d_dot, 0.0, &m->s.params, &m->s.gains, total,
                      compensated, NULL);
    if (!isfinite(out.F + out.Gamma + out.lam_dot)) {
        char what[256], F[40], Gamma[40], lam_dot[40];
        py_repr(out.F, F, sizeof F);
        py_repr(out.Gamma, Gamma, sizeof Gamma);
        py_repr(out.lam_dot, lam_dot, sizeof lam_dot);
        snprintf(what, sizeof what, "the control law (non-finite result: F = %s, Gamma = %s, lambda_dot = %s)", F, Gamma, lam_dot);
        return law_failed(m, what);
    }
    v->F = out.F;
    v->Gamma = out.Gamma;
    v->s_dot = out.s_dot;
    v->xi_dot = out.xi_dot;
    v->s_e = out.s_e;
    v->y_e = out.y_e;
    v->psi_e = out.psi_e;
    v->delta = out.delta;
    v->r_d = out.r_d;
    /* (lam, s, xi and path_ratio are those start or the last step published: the law does not move them) */
    v->path_ratio_dot = out.ratio_dot;
    if (v->command_hold == 1 && m->s.h_prev > 0.0) {
        v->F_dot = (out.F - m->s.F_prev) / m->s.h_prev;
        v->Gamma_dot = (out.Gamma - m->s.Gamma_prev) / m->s.h_prev;
    } else {
        v->F_dot = 0.0;
        v->Gamma_dot = 0.0;
    }
    m->s.lam_dot = out.lam_dot;
    m->dirty = 0;
    return MODEL_OK;
}

ModelStatus model_do_step(ModelInstance *m, double t, double h) {
    ModelVariables *v = &m->v;
    ModelState *s = &m->s;
    double rates[7], q[7], a, b, h_prev;
    int n = 3, estimating, i;
    if (m->dirty) {
        ModelStatus status = model_refresh(m);
        if (status > MODEL_WARNING) return status;
    }
    if (!s->configured) return model_error(m, "%s: doStep before initialisation", m->instance_name);
    h_prev = s->h_prev;
    rates[0] = s->lam_dot;
    rates[1] = v->s_dot;
    rates[2] = v->xi_dot;
    estimating = v->current_compensation == 2;
    if (estimating) {
        for (i = 0; i < 4; i++) rates[3 + i] = s->est_rates[i];
        n = 7;
    }
    if (h_prev > 0.0) {
        /* two-step Adams-Bashforth for a variable step: second order in h */
        a = 1.0 + 0.5 * h / h_prev;
        b = -0.5 * h / h_prev;
        for (i = 0; i < n; i++) q[i] = s->rates_prev[i];
    } else { /* explicit Euler on the first step */
        a = 1.0;
        b = 0.0;
        for (i = 0; i < n; i++) q[i] = 0.0;
    }
    s->lam += h * (a * rates[0] + b * q[0]);
    s->s += h * (a * rates[1] + b * q[1]);
    s->xi += h * (a * rates[2] + b * q[2]);
    if (estimating) {
        if (!s->est_started) {
            s->est[0] = v->x;
            s->est[1] = v->y;
            s->est[2] = 0.0;
            s->est[3] = 0.0;
            s->est_started = 1;
        }
        for (i = 0; i < 4; i++) s->est[i] = s->est[i] + h * (a * rates[3 + i] + b * q[3 + i]);
    }
    for (i = 0; i < n; i++) s->rates_prev[i] = rates[i];
    s->F_prev = v->F;
    s->Gamma_prev = v->Gamma;
    s->h_prev = h;
    s->t = t + h;
    publish_state(m);
    return MODEL_OK;
}

void model_terminate(ModelInstance *m) {
    free_path(m);
}
