/* The probe model's private state (see ../README.md). */
#ifndef PROBE_MODEL_STATE_H
#define PROBE_MODEL_STATE_H

typedef struct {
    double t;       /* the time of the state */
    double steps;   /* steps taken since initialisation */
} ModelState;

typedef struct {
    int unused;
} ModelHandles;

#endif
