/* The probe model of the layer's tests (see ../README.md): x moves by F * h per step. */
#include "model.h"

ModelStatus model_instantiate(ModelInstance *m) {
    m->s.t = 0.0;
    m->s.steps = 0.0;
    return MODEL_OK;
}

ModelStatus model_setup_experiment(ModelInstance *m, double start_time) {
    m->s.t = start_time;
    return MODEL_OK;
}

static ModelStatus start_state(ModelInstance *m) {
    if (!(m->v.F_min < m->v.F_max)) {  /* a check across parameters, which no bound of one can make */
        return model_error(m, "F_min = %.17g must be < F_max = %.17g", m->v.F_min, m->v.F_max);
    }
    m->v.x = m->v.x0;
    m->v.y = m->v.y0;
    m->v.psi = m->v.psi0;
    m->v.u_r = m->v.u0;
    m->v.v_r = m->v.v0;
    m->v.r = m->v.r0;
    m->stale = 0;
    return model_refresh(m);
}

ModelStatus model_enter_initialization(ModelInstance *m) { return start_state(m); }

ModelStatus model_exit_initialization(ModelInstance *m) { return start_state(m); }

ModelStatus model_refresh(ModelInstance *m) {
    m->v.u = m->v.u_r + m->v.current_x;
    m->v.v = m->v.v_r + m->v.current_y;
    m->v.F_applied = m->v.F;
    m->v.Gamma_applied = m->v.Gamma;
    m->dirty = 0;
    return MODEL_OK;
}

ModelStatus model_do_step(ModelInstance *m, double t, double h) {
    m->v.x = m->v.x + m->v.F * h;
    m->s.t = t + h;
    m->s.steps = m->s.steps + 1.0;
    return model_refresh(m);
}

void model_terminate(ModelInstance *m) { (void)m; }
