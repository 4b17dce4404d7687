/* Planar paths for path following: the C twin of src/auvsync_core/paths.py.
 *
 * A path is a curve p(lambda) in the inertial plane; at a parameter value every path returns a
 * PathPoint (position, tangent angle psi_F, sigma = ds/dlambda, curvature c_c, g_c = dc_c/ds,
 * h_c = d^2 c_c/ds^2, ratio = ds/dxi, ratio_rate).  Frames, signs and the lateral offset are those
 * of the Python module's docstring.  Pure functions on plain structs; the same operations in the
 * same order as the Python, so the results are equal bit for bit where libm is. */
#ifndef AUVSYNC_PATHS_H
#define AUVSYNC_PATHS_H

#include <stddef.h>

typedef struct {
    double x, y, psi_F, sigma, c_c, g_c, h_c, ratio, ratio_rate;
} PathPoint;

/* Straight line through (x0, y0) [m] with direction chi [rad]; lambda is arc length. */
typedef struct { double x0, y0, chi; } Line;

/* Circle of centre (x_c, y_c) [m], radius R [m], direction +1 (counter-clockwise) or -1. */
typedef struct { double x_c, y_c, R; int direction; double theta0; } Circle;

/* The largest number of coefficients poly_derivatives takes. */
#define PATHS_MAX_COEFFICIENTS 16

/* x = sum a[i] lambda^i, y = sum b[i] lambda^i (the paper's Case 2; n_a, n_b coefficients). */
typedef struct {
    double a[PATHS_MAX_COEFFICIENTS], b[PATHS_MAX_COEFFICIENTS];
    int n_a, n_b;
} Polynomial;

/* "<kind> path: <name> must be a finite number, got <repr>": 0 when value is finite, else -1 with that in msg. */
int path_check_finite(const char *kind, const char *name, double value, char *msg, size_t size);

/* Each constructor checks its values as the Python's __post_init__ does: 0, or -1 with the
 * Python's message in msg. */
int line_check(const Line *line, char *msg, size_t size);
int circle_check(const Circle *circle, char *msg, size_t size);
int polynomial_check(const Polynomial *poly, char *msg, size_t size);

PathPoint line_at(const Line *line, double lam);
double circle_period(const Circle *circle);
PathPoint circle_at(const Circle *circle, double lam);
PathPoint polynomial_at(const Polynomial *poly, double lam);

/* Values of sum coefficients[i] lam^i and its first `order` derivatives into values[0..order]. */
void poly_derivatives(const double *coefficients, int n, double lam, int order, double *values);

/* Geometry of a regular curve from (x, x', x'', x''', x'''') and the same of y. */
PathPoint geometry_from_derivatives(const double xd[5], const double yd[5]);

/* Offset's own check of d (finite): 0, or -1 with the Python's message. */
int offset_check(double d, char *msg, size_t size);

/* The offset of the circle: 0, or -1 when d is not finite or puts the curve through the centre. */
int circle_check_offset(const Circle *circle, double d, char *msg, size_t size);

/* The base point b shifted laterally by d [m] (Offset.at). */
PathPoint offset_at(PathPoint b, double d);

/* (s_e, y_e) of (x, y) in the Serret-Frenet frame at point. */
void frenet_errors(double x, double y, const PathPoint *point, double *s_e, double *y_e);

/* Smallest signed angle equal to angle modulo 2 pi, in [-pi, pi]. */
double wrap_angle(double angle);

#endif
