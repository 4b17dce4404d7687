/* The C twin of src/auvsync_core/formation.py, in the same order of operations. */
#include "formation.h"

#include <stdio.h>

#include "pyfloat.h"

int check_schedule(const Schedule *s, char *msg, size_t size) {
    char a[PY_REPR_SIZE], b[PY_REPR_SIZE];
    int k;
    if (s->n_phases < 1) {
        snprintf(msg, size, "a formation schedule needs at least one phase");
        return -1;
    }
    if (s->t_start[0] != 0.0) {
        py_repr(s->t_start[0], a, sizeof a);
        snprintf(msg, size, "the first formation phase must start at t = 0, got %s", a);
        return -1;
    }
    for (k = 0; k < s->n_phases; k++) {
        if (s->transition[k] < 0.0) {
            py_repr(s->transition[k], a, sizeof a);
            snprintf(msg, size, "formation phase %d: transition must be >= 0, got %s", k + 1, a);
            return -1;
        }
        if (k > 0 && !(s->t_start[k] > s->t_start[k - 1])) {
            py_repr(s->t_start[k], a, sizeof a);
            py_repr(s->t_start[k - 1], b, sizeof b);
            snprintf(msg, size, "formation phase %d: t_start %s must be after phase %d's %s", k + 1, a, k, b);
            return -1;
        }
        if (k + 1 < s->n_phases && s->t_start[k] + s->transition[k] > s->t_start[k + 1]) {
            py_repr(s->transition[k], a, sizeof a);
            snprintf(msg, size, "formation phase %d: its transition of %s s overlaps the next phase", k + 1, a);
            return -1;
        }
    }
    return 0;
}

void offsets_at(double t, const Schedule *s, double *offsets, double *rates) {
    int k = 0, i, n = s->n;
    const double *target, *prev;
    double tau, blend, rate;
    while (k + 1 < s->n_phases && t >= s->t_start[k + 1]) {
        k++;
    }
    target = s->offsets + (size_t)k * (size_t)n;
    if (k == 0 || s->transition[k] <= 0.0 || t >= s->t_start[k] + s->transition[k]) {
        for (i = 0; i < n; i++) {
            offsets[i] = target[i];
            rates[i] = 0.0;
        }
        return;
    }
    prev = s->offsets + (size_t)(k - 1) * (size_t)n;
    tau = (t - s->t_start[k]) / s->transition[k];
    blend = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
    rate = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / s->transition[k];
    for (i = 0; i < n; i++) {
        offsets[i] = prev[i] + (target[i] - prev[i]) * blend;
        rates[i] = (target[i] - prev[i]) * rate;
    }
}
