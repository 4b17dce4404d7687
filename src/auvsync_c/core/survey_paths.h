/* Survey paths: the C twin of src/auvsync_core/survey_paths.py.
 *
 * Waypoints joined by arcs of a turn radius, the natural quintic (C^4) spline through points and
 * the Lissajous figure, each evaluated at a path parameter into a PathPoint (paths.h); the points
 * text of the controller's String parameter is parsed as points_from_text parses it.  A lawnmower
 * is the waypoints it generates (it reaches the controller FMU as their text).  The piecewise paths own tables allocated by
 * their *_build function (never while stepping) and freed by *_free.  Every function returns 0, or
 * -1 with the Python's message in msg. */
#ifndef AUVSYNC_SURVEY_PATHS_H
#define AUVSYNC_SURVEY_PATHS_H

#include <stddef.h>

#include "paths.h"

/* Straight legs through points joined by arcs of turn_radius [m]; lambda is arc length. */
typedef struct {
    int n_points;
    double *points; /* x0, y0, x1, y1, ... */
    double turn_radius;
    int n_segments;
    double *starts, *xs, *ys, *psis, *curvatures;
    double length;
} Waypoints;

/* Natural quintic spline through points, chord-length parameter. */
typedef struct {
    int n_points;
    double *points;
    int n_segments; /* n_points + 1: the two Taylor extensions and the n_points - 1 quintics */
    double *starts;
    double (*cx)[6], (*cy)[6];
    double *knots;
    double length_parameter;
} Spline;

/* x = x_c + A sin(a lambda + phase), y = y_c + B sin(b lambda). */
typedef struct { double x_c, y_c, A, B; int a, b; double phase; } Lissajous;

/* "x0 y0; x1 y1; ..." into a new array of 2 n doubles (*xy, free() it); name prefixes messages. */
int points_from_text(const char *text, const char *name, double **xy, int *n, char *msg, size_t size);

int waypoints_build(Waypoints *w, const double *points, int n, double turn_radius, char *msg, size_t size);
void waypoints_free(Waypoints *w);
int waypoints_check_offset(const Waypoints *w, double d, char *msg, size_t size);
PathPoint waypoints_at(const Waypoints *w, double lam);

/* lawnmower_points: the 2 lanes corner points of a lawnmower into out (4 lanes doubles). */
void lawnmower_points(double x0, double y0, double heading, int lanes, double lane_spacing, double lane_length, int side, double *out);
/* lawnmower: the Waypoints path that sweeps the area lane by lane (its checks, then waypoints_build). */
int lawnmower_build(Waypoints *w, double x0, double y0, double heading, int lanes, double lane_spacing, double lane_length,
                    double turn_radius, int side, char *msg, size_t size);

int spline_build(Spline *sp, const double *points, int n, char *msg, size_t size);
void spline_free(Spline *sp);
int spline_check_offset(const Spline *sp, double d, char *msg, size_t size);
void spline_velocity(const Spline *sp, double lam, double *vx, double *vy);
PathPoint spline_at(const Spline *sp, double lam);

int lissajous_check(const Lissajous *li, char *msg, size_t size);
int lissajous_check_offset(const Lissajous *li, double d, char *msg, size_t size);
void lissajous_velocity(const Lissajous *li, double lam, double *vx, double *vy);
PathPoint lissajous_at(const Lissajous *li, double lam);

/* Index of the last break <= value, clamped to 0 .. n - 1 (bisect_right - 1). */
int path_segment(const double *breaks, int n, double value);

#endif
