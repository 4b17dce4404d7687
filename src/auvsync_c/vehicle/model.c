/* The vehicle plant FMU's hooks: the twin of src/vehicle_fmu/slave.py, hook for hook and in the same order of
 * operations (its docstring describes the FMU: inputs held or ramped over a step, the current of the parameters
 * plus the current inputs, saturated and lagged actuators).  The mathematics is src/auvsync_c/core's
 * vehicle_model.c and current.c. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "coefficients.h"
#include "diagnose.h"
#include "model.h"
#include "pyfloat.h"

/* the integrated state, as the slave's STATE names it (velocities through the water) */
static const char *const STATE_NAMES[6] = {"x", "y", "psi", "u_r", "v_r", "r"};

ModelStatus model_instantiate(ModelInstance *m) {
    ModelState *s = &m->s;
    m->dirty = 0;
    m->stale = 1;
    s->in_init = 0;
    s->t = 0.0;
    s->F_a = 0.0;
    s->G_a = 0.0;
    memset(&s->params, 0, sizeof s->params);
    s->limits = no_limits();
    s->has_field = 0;
    memset(&s->field, 0, sizeof s->field);
    return MODEL_OK;
}

ModelStatus model_setup_experiment(ModelInstance *m, double start_time) {
    m->s.t = start_time;
    return MODEL_OK;
}

/* _configure: the parameter objects from the parameters (each assigned only once it is checked) */
static ModelStatus configure(ModelInstance *m) {
    const ModelVariables *v = &m->v;
    ModelState *s = &m->s;
    VehicleParameters p;
    ActuatorLimits limits;
    CurrentModel current;
    char msg[512];
    PARAMETERS_OF(v, p);
    if (vehicle_parameters_check(&p, msg, sizeof msg)) return model_error(m, "%s", msg);
    s->params = p;
    if (v->actuator_limits == 1) {
        limits.F_min = v->F_min;
        limits.F_max = v->F_max;
        limits.Gamma_max = v->Gamma_max;
        limits.tau_F = v->tau_F;
        limits.tau_Gamma = v->tau_Gamma;
        limits.ideal = 0;
        if (actuator_limits_check(&limits, msg, sizeof msg)) return model_error(m, "%s", msg);
        s->limits = limits;
    } else {
        s->limits = no_limits();
    }
    if (v->current_model == 0) {
        s->has_field = 0;
    } else {
        current.speed = v->current_speed;
        current.direction = v->current_direction;
        current.model = v->current_model == 1 ? CURRENT_CONSTANT : CURRENT_GAUSS_MARKOV;
        current.mu = v->current_mu;
        current.sigma = v->current_sigma;
        current.speed_min = v->current_speed_min;
        current.speed_max = v->current_speed_max;
        current.seed = (int64_t)v->current_seed;
        current.dt = v->current_dt;
        current.shear = v->current_shear;
        current.shear_direction = v->current_shear_direction;
        if (current_model_check(&current, msg, sizeof msg)) return model_error(m, "%s", msg);
        current_field_init(&s->field, &current);
        s->has_field = 1;
    }
    return MODEL_OK;
}

/* _current: the current at (t, x, y), the model's plus the (held) inputs; a CurrentFunction with ctx = m */
static void current_at(void *ctx, double t, double x, double y, double *V_cx, double *V_cy) {
    ModelInstance *m = (ModelInstance *)ctx;
    double field_x, field_y;
    if (!m->s.has_field) {
        *V_cx = m->v.current_x;
        *V_cy = m->v.current_y;
        return;
    }
    current_velocity(&m->s.field, t, x, y, &field_x, &field_y);
    *V_cx = field_x + m->v.current_x;
    *V_cy = field_y + m->v.current_y;
}

/* _update_derived: the outputs that follow from the state, the current and the commands */
static void update_derived(ModelInstance *m) {
    ModelVariables *v = &m->v;
    double u, w, u_c, v_c, applied[2];
    current_at(m, m->s.t, v->x, v->y, &v->Vc_x, &v->Vc_y);
    if (v->Vc_x == 0.0 && v->Vc_y == 0.0) {
        u = v->u_r; /* still water: over ground is through the water */
        w = v->v_r;
    } else {
        body_components(v->Vc_x, v->Vc_y, v->psi, &u_c, &v_c);
        u = v->u_r + u_c;
        w = v->v_r + v_c;
    }
    v->u = u;
    v->v = w;
    v->v_t = pow(u * u + w * w, 0.5);
    v->beta = atan2(w, u);
    applied_forces(m->s.F_a, m->s.G_a, v->F, v->Gamma, &m->s.limits, applied);
    v->F_applied = applied[0];
    v->Gamma_applied = applied[1];
}

/* _start_state */
static ModelStatus start_state(ModelInstance *m) {
    ModelVariables *v = &m->v;
    double lag[2];
    char r[32];
    ModelStatus status;
    m->stale = 0;
    status = configure(m);
    if (status > MODEL_WARNING) return status;
    if (!(v->max_substep > 0.0)) {
        py_repr(v->max_substep, r, sizeof r);
        return model_error(m, "max_substep must be > 0, got %s", r);
    }
    v->x = v->x0;
    v->y = v->y0;
    v->psi = v->psi0;
    v->u_r = v->u0;
    v->v_r = v->v0;
    v->r = v->r0;
    saturate(&m->s.limits, 0.0, 0.0, lag);
    m->s.F_a = lag[0];
    m->s.G_a = lag[1];
    update_derived(m);
    return MODEL_OK;
}

ModelStatus model_enter_initialization(ModelInstance *m) {
    m->s.in_init = 1;
    return start_state(m);
}

ModelStatus model_exit_initialization(ModelInstance *m) {
    m->s.in_init = 0;
    return start_state(m);
}

ModelStatus model_refresh(ModelInstance *m) {
    ModelVariables *v = &m->v;
    double applied[2];
    ModelStatus status;
    /* outputs are the state; only parameters set during initialisation mode change them */
    if (m->stale && m->s.in_init) {
        status = start_state(m);
        if (status > MODEL_WARNING) return status;
    }
    if (!m->s.has_field && v->current_x == v->Vc_x && v->current_y == v->Vc_y) {
        /* no current model and the current inputs unchanged: only the commands may have moved */
        applied_forces(m->s.F_a, m->s.G_a, v->F, v->Gamma, &m->s.limits, applied);
        v->F_applied = applied[0];
        v->Gamma_applied = applied[1];
    } else {
        update_derived(m); /* u, v follow the current inputs */
    }
    m->dirty = 0;
    return MODEL_OK;
}

/* _explain: which quantity made a step fail, the state (at the start, or as computed) and the inputs */
static ModelStatus step_failed(ModelInstance *m, const char *what, double t, double h, const double state[6],
                               const char *cause) {
    const char *names[10];
    double values[10];
    char text[256], msg[2048];
    int i;
    for (i = 0; i < 6; i++) {
        names[i] = STATE_NAMES[i];
        values[i] = state[i];
    }
    names[6] = "F";
    values[6] = m->v.F;
    names[7] = "Gamma";
    values[7] = m->v.Gamma;
    names[8] = "F_dot";
    values[8] = m->v.F_dot;
    names[9] = "Gamma_dot";
    values[9] = m->v.Gamma_dot;
    snprintf(text, sizeof text, "%s over [%g, %g] s", what, t, t + h);
    explain(m->instance_name, text, t, names, values, 10, cause, msg, sizeof msg);
    return model_error(m, "%s", msg);
}

ModelStatus model_do_step(ModelInstance *m, double t, double h) {
    ModelVariables *v = &m->v;
    ModelState *s = &m->s;
    int still = !s->has_field && v->current_x == 0.0 && v->current_y == 0.0 && s->limits.ideal;
    double start[6], z[8];
    int failed, i;
    start[0] = v->x;
    start[1] = v->y;
    start[2] = v->psi;
    start[3] = v->u_r;
    start[4] = v->v_r;
    start[5] = v->r;
    for (i = 0; i < 6; i++) z[i] = start[i];
    z[6] = s->F_a;
    z[7] = s->G_a;
    if (still) { /* still water, ideal actuators: eq. (3) as it always was */
        failed = integrate_linear_inputs(z, v->F, v->F_dot, v->Gamma, v->Gamma_dot, &s->params, h, v->max_substep);
    } else {
        failed = integrate_plant(z, t, v->F, v->F_dot, v->Gamma, v->Gamma_dot, &s->params, h, v->max_substep, &s->limits,
                                 current_at, m);
    }
    if (failed) return step_failed(m, "integrating the state", t, h, start, vehicle_error_text(failed));
    if (!isfinite(z[0] + z[1] + z[2] + z[3] + z[4] + z[5])) {
        /* e.g. a sampled loop gone unstable (the paper's law in a strong current, h too large) */
        return step_failed(m, "integrating the state (it became non-finite)", t, h, z, NULL);
    }
    v->x = z[0];
    v->y = z[1];
    v->psi = z[2];
    v->u_r = z[3];
    v->v_r = z[4];
    v->r = z[5];
    if (!still) {
        s->F_a = z[6];
        s->G_a = z[7];
    }
    s->t = t + h;
    update_derived(m);
    m->dirty = 0; /* every output is now that of the new state and the inputs held */
    return MODEL_OK;
}

void model_terminate(ModelInstance *m) { (void)m; }
