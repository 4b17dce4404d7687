/* The horizontal ocean current in C99: the twin of src/auvsync_core/current.py, function for function and in
 * the same order of operations (its module docstring states the model, the frames and the noise recipe).
 * Pure functions and a flat struct (no pointers): a CurrentField is copied with the FMU state as it is. */
#ifndef AUVSYNC_CURRENT_H
#define AUVSYNC_CURRENT_H

#include <stddef.h>
#include <stdint.h>

/* CurrentModel.model */
typedef enum { CURRENT_CONSTANT = 0, CURRENT_GAUSS_MARKOV = 1 } CurrentKind;

/* CurrentModel: parameters of the current (SI units, radians) */
typedef struct {
    double speed;           /* mean speed V_0 [m/s] */
    double direction;       /* direction beta_c the current flows towards [rad] */
    CurrentKind model;
    double mu;              /* Gauss-Markov: V' + mu V = w [1/s] */
    double sigma;           /* Gauss-Markov noise intensity [m/s^1.5] */
    double speed_min;       /* Gauss-Markov bounds [m/s] */
    double speed_max;
    int64_t seed;           /* Gauss-Markov random stream, 0 .. 2^31 - 1 */
    double dt;              /* Gauss-Markov grid interval [s] */
    double shear;           /* linear shear: speed gradient [1/s] ... */
    double shear_direction; /* ... along this direction [rad] */
} CurrentModel;

/* CurrentModel.__post_init__: 0 if valid, else -1 with the Python message in msg. */
int current_model_check(const CurrentModel *m, char *msg, size_t size);

/* CurrentModel.still */
int current_model_still(const CurrentModel *m);

/* n_k of grid interval k of the stream seed: two SplitMix64 draws and Box-Muller (current.normal_draw) */
double normal_draw(int64_t seed, int64_t k);

/* CurrentField: the model, the constants derived from it, and the latest grid values (the memo of the Python
 * field, cut to what a forward-running evaluation needs: V_top and V_(top-1)). */
typedef struct {
    CurrentModel model;
    double a, b;            /* exp(-mu dt) and the noise gain (Gauss-Markov only) */
    double cos_, sin_;      /* of direction */
    double cg, sg;          /* of shear_direction */
    int64_t top;            /* the latest grid index computed */
    double v_top;           /* V_top */
    double v_below;         /* V_(top-1), when has_below */
    int has_below;
} CurrentField;

/* CurrentField(model) */
void current_field_init(CurrentField *f, const CurrentModel *m);
/* V_k, the speed at t = k dt (k >= 0) */
double grid_value(CurrentField *f, int64_t k);
/* V(t) without shear */
double speed_at(CurrentField *f, double t);
/* (V_cx, V_cy) at time t and position (x, y) */
void current_velocity(CurrentField *f, double t, double x, double y, double *V_cx, double *V_cy);
/* state() / set_state(): the latest grid index and value */
void current_field_state(const CurrentField *f, int64_t *k, double *v_k);
void current_field_set_state(CurrentField *f, int64_t k, double v_k);

/* body_components: (u_c, v_c), the current in the body frame at yaw psi */
void body_components(double V_cx, double V_cy, double psi, double *u_c, double *v_c);

#endif
