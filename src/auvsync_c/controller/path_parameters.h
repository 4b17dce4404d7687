/* The path as typed FMU parameters: the C twin of src/controller_fmu/path_parameters.py.
 *
 * path_type selects the geometry (0 line, 1 circle, 2 polynomial, 3 waypoints, 4 spline,
 * 5 lissajous); path_offset shifts any of them laterally (positive to the left).  Waypoints and
 * splines take their points as the text of the String parameter path_points.  A ControllerPath
 * owns the tables of the piecewise paths (allocated by path_from_parameters, at initialisation;
 * freed by controller_path_free). */
#ifndef AUVSYNC_PATH_PARAMETERS_H
#define AUVSYNC_PATH_PARAMETERS_H

#include <stddef.h>

#include "paths.h"
#include "survey_paths.h"

#define N_POLY 5

enum { PATH_LINE = 0, PATH_CIRCLE = 1, PATH_POLYNOMIAL = 2, PATH_WAYPOINTS = 3, PATH_SPLINE = 4, PATH_LISSAJOUS = 5 };

/* the controller's path parameters (zero the struct before filling it: its numbers are compared byte for byte) */
typedef struct {
    int path_type;
    double path_offset;
    double line_x0, line_y0, line_chi;
    double circle_x_c, circle_y_c, circle_R;
    int circle_direction;
    double circle_theta0;
    double poly_a[N_POLY], poly_b[N_POLY];
    const char *path_points;  /* the text (not owned); compared by path_parameters_equal, not byte for byte */
    double path_turn_radius;
    double liss_x_c, liss_y_c, liss_A, liss_B;
    int liss_a, liss_b;
    double liss_phase;
} PathParameters;

typedef struct {
    int kind;
    Line line;
    Circle circle;
    Polynomial poly;
    Waypoints waypoints;
    Spline spline;
    Lissajous lissajous;
    int has_offset; /* an Offset of the base path by d */
    double d;
} ControllerPath;

/* Build the path (0), or -1 with the Python's message; path is left empty on failure. */
int path_from_parameters(const PathParameters *values, ControllerPath *path, char *msg, size_t size);
void controller_path_free(ControllerPath *path);
PathPoint controller_path_at(const ControllerPath *path, double lam);

#endif
