/* Formation schedules: the C twin of src/auvsync_core/formation.py (piecewise-constant offsets of the
 * normalised coordinate, reached over a transition by the quintic smoothstep 10 tau^3 - 15 tau^4 + 6 tau^5). */
#ifndef AUVSYNC_FORMATION_H
#define AUVSYNC_FORMATION_H

#include <stddef.h>

/* A schedule of n_phases phases for n vehicles: phase k starts at t_start[k], targets offsets[k n .. k n + n)
 * and blends from the previous phase's over transition[k] seconds. */
typedef struct {
    int n_phases, n;
    const double *t_start, *transition, *offsets;
} Schedule;

/* check_schedule: 0, or -1 with the Python's ValueError message in msg. */
int check_schedule(const Schedule *s, char *msg, size_t size);

/* offsets_at: the offsets and their rates at time t (n values each). */
void offsets_at(double t, const Schedule *s, double *offsets, double *rates);

#endif
