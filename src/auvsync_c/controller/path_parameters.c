/* The path as typed FMU parameters: the C twin of src/controller_fmu/path_parameters.py. */
#include "path_parameters.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void controller_path_free(ControllerPath *path) {
    if (path->kind == PATH_WAYPOINTS) waypoints_free(&path->waypoints);
    if (path->kind == PATH_SPLINE) spline_free(&path->spline);
    memset(path, 0, sizeof *path);
}

static int base_from_parameters(const PathParameters *values, ControllerPath *path, char *msg, size_t size) {
    double *xy = NULL;
    int n = 0, i, status;
    switch (values->path_type) {
    case PATH_LINE:
        path->line.x0 = values->line_x0;
        path->line.y0 = values->line_y0;
        path->line.chi = values->line_chi;
        return line_check(&path->line, msg, size);
    case PATH_CIRCLE:
        path->circle.x_c = values->circle_x_c;
        path->circle.y_c = values->circle_y_c;
        path->circle.R = values->circle_R;
        path->circle.direction = values->circle_direction;
        path->circle.theta0 = values->circle_theta0;
        return circle_check(&path->circle, msg, size);
    case PATH_POLYNOMIAL:
        path->poly.n_a = path->poly.n_b = N_POLY;
        for (i = 0; i < N_POLY; i++) {
            path->poly.a[i] = values->poly_a[i];
            path->poly.b[i] = values->poly_b[i];
        }
        return polynomial_check(&path->poly, msg, size);
    case PATH_WAYPOINTS:
    case PATH_SPLINE:
        if (points_from_text(values->path_points, "path_points", &xy, &n, msg, size)) return -1;
        if (values->path_type == PATH_WAYPOINTS) status = waypoints_build(&path->waypoints, xy, n, values->path_turn_radius, msg, size);
        else status = spline_build(&path->spline, xy, n, msg, size);
        free(xy);
        return status;
    case PATH_LISSAJOUS:
        path->lissajous.x_c = values->liss_x_c;
        path->lissajous.y_c = values->liss_y_c;
        path->lissajous.A = values->liss_A;
        path->lissajous.B = values->liss_B;
        path->lissajous.a = values->liss_a;
        path->lissajous.b = values->liss_b;
        path->lissajous.phase = values->liss_phase;
        return lissajous_check(&path->lissajous, msg, size);
    default:
        snprintf(msg, size, "path_type must be one of [0, 1, 2, 3, 4, 5] ({'line': 0, 'circle': 1, 'polynomial': 2, 'waypoints': 3, "
                 "'spline': 4, 'lissajous': 5}), got %d", values->path_type);
        return -1;
    }
}

static int check_offset(const ControllerPath *path, double d, char *msg, size_t size) {
    switch (path->kind) {
    case PATH_CIRCLE: return circle_check_offset(&path->circle, d, msg, size);
    case PATH_WAYPOINTS: return waypoints_check_offset(&path->waypoints, d, msg, size);
    case PATH_SPLINE: return spline_check_offset(&path->spline, d, msg, size);
    case PATH_LISSAJOUS: return lissajous_check_offset(&path->lissajous, d, msg, size);
    default: return offset_check(d, msg, size);
    }
}

int path_from_parameters(const PathParameters *values, ControllerPath *path, char *msg, size_t size) {
    memset(path, 0, sizeof *path);
    path->kind = values->path_type;
    if (base_from_parameters(values, path, msg, size)) {
        controller_path_free(path);
        return -1;
    }
    if (values->path_offset != 0.0) {
        if (check_offset(path, values->path_offset, msg, size)) {
            controller_path_free(path);
            return -1;
        }
        path->has_offset = 1;
        path->d = values->path_offset;
    }
    return 0;
}

PathPoint controller_path_at(const ControllerPath *path, double lam) {
    PathPoint b;
    switch (path->kind) {
    case PATH_LINE: b = line_at(&path->line, lam); break;
    case PATH_CIRCLE: b = circle_at(&path->circle, lam); break;
    case PATH_POLYNOMIAL: b = polynomial_at(&path->poly, lam); break;
    case PATH_WAYPOINTS: b = waypoints_at(&path->waypoints, lam); break;
    case PATH_SPLINE: b = spline_at(&path->spline, lam); break;
    default: b = lissajous_at(&path->lissajous, lam); break;
    }
    return path->has_offset ? offset_at(b, path->d) : b;
}
