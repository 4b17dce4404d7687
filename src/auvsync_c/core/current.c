/* The horizontal ocean current: see current.h and the docstring of src/auvsync_core/current.py. */
#include "current.h"

#include <math.h>
#include <stdio.h>

#include "pyfloat.h"
#include "splitmix.h"

#define SEED_MAX INT64_C(2147483647)

static int finite_or_message(const char *name, double value, char *msg, size_t size) {
    char r[32];
    if (isfinite(value)) return 0;
    py_repr(value, r, sizeof r);
    snprintf(msg, size, "current %s must be a finite number, got %s", name, r);
    return -1;
}

int current_model_check(const CurrentModel *m, char *msg, size_t size) {
    char r1[32], r2[32], r3[32];
    const char *names[] = {"speed", "direction", "mu", "sigma", "speed_min", "speed_max", "dt", "shear",
                           "shear_direction"};
    double values[9];
    int i;
    values[0] = m->speed;
    values[1] = m->direction;
    values[2] = m->mu;
    values[3] = m->sigma;
    values[4] = m->speed_min;
    values[5] = m->speed_max;
    values[6] = m->dt;
    values[7] = m->shear;
    values[8] = m->shear_direction;
    for (i = 0; i < 9; i++) {
        if (finite_or_message(names[i], values[i], msg, size)) return -1;
    }
    if (m->model != CURRENT_CONSTANT && m->model != CURRENT_GAUSS_MARKOV) {
        snprintf(msg, size, "current model must be one of ['constant', 'gauss_markov'], got %d", (int)m->model);
        return -1;
    }
    if (!(0 <= m->seed && m->seed <= SEED_MAX)) {
        snprintf(msg, size,
                 "current seed must be an integer in 0..%lld (the vehicle FMU holds it in a 32-bit FMI Integer), got %lld",
                 (long long)SEED_MAX, (long long)m->seed);
        return -1;
    }
    if (m->model == CURRENT_GAUSS_MARKOV) {
        if (!(m->mu > 0.0)) {
            py_repr(m->mu, r1, sizeof r1);
            snprintf(msg, size, "current mu must be > 0, got %s", r1);
            return -1;
        }
        if (m->sigma < 0.0) {
            py_repr(m->sigma, r1, sizeof r1);
            snprintf(msg, size, "current sigma must be >= 0, got %s", r1);
            return -1;
        }
        if (!(m->dt > 0.0)) {
            py_repr(m->dt, r1, sizeof r1);
            snprintf(msg, size, "current dt must be > 0, got %s", r1);
            return -1;
        }
        if (!(0.0 <= m->speed_min && m->speed_min <= m->speed && m->speed <= m->speed_max)) {
            py_repr(m->speed_min, r1, sizeof r1);
            py_repr(m->speed, r2, sizeof r2);
            py_repr(m->speed_max, r3, sizeof r3);
            snprintf(msg, size, "current needs 0 <= speed_min <= speed <= speed_max, got %s, %s, %s", r1, r2, r3);
            return -1;
        }
    }
    return 0;
}

int current_model_still(const CurrentModel *m) {
    return m->speed == 0.0 && m->shear == 0.0 && (m->model == CURRENT_CONSTANT || m->speed_max == 0.0);
}

double normal_draw(int64_t seed, int64_t k) {
    uint64_t state = ((uint64_t)seed << 32) + (uint64_t)k;
    double u1 = splitmix_next(&state);
    double u2 = splitmix_next(&state);
    return sqrt(-2.0 * log(1.0 - u1)) * cos(2.0 * PY_PI * u2);
}

void current_field_init(CurrentField *f, const CurrentModel *m) {
    double a;
    f->model = *m;
    f->top = 0;
    f->v_top = m->speed;
    f->v_below = m->speed;
    f->has_below = 0;
    f->a = 0.0;
    f->b = 0.0;
    if (m->model == CURRENT_GAUSS_MARKOV) {
        a = exp(-m->mu * m->dt);
        f->a = a;
        f->b = m->sigma * sqrt((1.0 - a * a) / (2.0 * m->mu));
    }
    f->cos_ = cos(m->direction);
    f->sin_ = sin(m->direction);
    f->cg = cos(m->shear_direction);
    f->sg = sin(m->shear_direction);
}

/* V_{k+1} from V_k (CurrentField._step) */
static double current_step(const CurrentField *f, int64_t k, double v_k) {
    const CurrentModel *m = &f->model;
    double n_k = normal_draw(m->seed, k);
    double v = m->speed + f->a * (v_k - m->speed) + f->b * n_k;
    /* min(max(v, speed_min), speed_max) */
    v = m->speed_min > v ? m->speed_min : v;
    return m->speed_max < v ? m->speed_max : v;
}

double grid_value(CurrentField *f, int64_t k) {
    double v;
    if (k == f->top) return f->v_top;
    if (k == f->top - 1 && f->has_below) return f->v_below;
    if (k < f->top) { /* below what is kept: replay from t = 0 */
        f->top = 0;
        f->v_top = f->model.speed;
        f->has_below = 0;
    }
    v = f->v_top;
    while (f->top < k) {
        f->v_below = v;
        f->has_below = 1;
        v = current_step(f, f->top, v);
        f->top += 1;
    }
    f->v_top = v;
    return v;
}

double speed_at(CurrentField *f, double t) {
    const CurrentModel *m = &f->model;
    double s, j, w, v_j;
    if (m->model == CURRENT_CONSTANT) return m->speed;
    s = t / m->dt;
    j = floor(s);
    j = j > 0.0 ? j : 0.0; /* max(0, int(floor(s))) */
    w = 0.0 > s - j ? 0.0 : s - j; /* min(max(s - j, 0.0), 1.0) */
    w = 1.0 < w ? 1.0 : w;
    v_j = grid_value(f, (int64_t)j);
    return v_j + w * (grid_value(f, (int64_t)j + 1) - v_j);
}

void current_velocity(CurrentField *f, double t, double x, double y, double *V_cx, double *V_cy) {
    double v = speed_at(f, t);
    if (f->model.shear != 0.0) v = v + f->model.shear * (x * f->cg + y * f->sg);
    *V_cx = v * f->cos_;
    *V_cy = v * f->sin_;
}

void current_field_state(const CurrentField *f, int64_t *k, double *v_k) {
    *k = f->top;
    *v_k = f->v_top;
}

void current_field_set_state(CurrentField *f, int64_t k, double v_k) {
    f->top = k;
    f->v_top = v_k;
    f->v_below = v_k;
    f->has_below = 0; /* V_(k-1) is not known: grid_value(k - 1) replays from t = 0 */
}

void body_components(double V_cx, double V_cy, double psi, double *u_c, double *v_c) {
    double c = cos(psi);
    double s = sin(psi);
    *u_c = V_cx * c + V_cy * s;
    *v_c = -V_cx * s + V_cy * c;
}
