/* Planar paths: the C twin of src/auvsync_core/paths.py (see paths.h). */
#include "paths.h"

#include <math.h>
#include <stdio.h>

#include "pyfloat.h"

int path_check_finite(const char *kind, const char *name, double value, char *msg, size_t size) {
    char text[40];
    if (isfinite(value)) return 0;
    py_repr(value, text, sizeof text);
    snprintf(msg, size, "%s path: %s must be a finite number, got %s", kind, name, text);
    return -1;
}

int line_check(const Line *line, char *msg, size_t size) {
    if (path_check_finite("line", "x0", line->x0, msg, size)) return -1;
    if (path_check_finite("line", "y0", line->y0, msg, size)) return -1;
    return path_check_finite("line", "chi", line->chi, msg, size);
}

PathPoint line_at(const Line *line, double lam) {
    double c = cos(line->chi);
    double s = sin(line->chi);
    double zero = 0.0 * lam;
    PathPoint p;
    p.x = line->x0 + lam * c;
    p.y = line->y0 + lam * s;
    p.psi_F = line->chi + zero;
    p.sigma = 1.0 + zero;
    p.c_c = zero;
    p.g_c = zero;
    p.h_c = zero;
    p.ratio = 1.0 + zero;
    p.ratio_rate = zero;
    return p;
}

int circle_check(const Circle *circle, char *msg, size_t size) {
    char text[40];
    if (path_check_finite("circle", "x_c", circle->x_c, msg, size)) return -1;
    if (path_check_finite("circle", "y_c", circle->y_c, msg, size)) return -1;
    if (path_check_finite("circle", "R", circle->R, msg, size)) return -1;
    if (path_check_finite("circle", "theta0", circle->theta0, msg, size)) return -1;
    if (circle->R <= 0.0) {
        py_repr(circle->R, text, sizeof text);
        snprintf(msg, size, "circle path: R must be > 0, got %s", text);
        return -1;
    }
    if (circle->direction != 1 && circle->direction != -1) {
        snprintf(msg, size, "circle path: direction must be 1 (counter-clockwise) or -1 (clockwise), got %d", circle->direction);
        return -1;
    }
    return 0;
}

double circle_period(const Circle *circle) {
    return 2.0 * PY_PI * circle->R;
}

PathPoint circle_at(const Circle *circle, double lam) {
    double direction = (double)circle->direction;
    double theta = circle->theta0 + direction * lam / circle->R;
    double zero = 0.0 * lam;
    PathPoint p;
    p.x = circle->x_c + circle->R * cos(theta);
    p.y = circle->y_c + circle->R * sin(theta);
    p.psi_F = theta + direction * 0.5 * PY_PI;
    p.sigma = 1.0 + zero;
    p.c_c = direction / circle->R + zero;
    p.g_c = zero;
    p.h_c = zero;
    p.ratio = 1.0 + zero;
    p.ratio_rate = zero;
    return p;
}

void poly_derivatives(const double *coefficients, int n, double lam, int order, double *values) {
    double coeffs[PATHS_MAX_COEFFICIENTS];
    int i, k, m = n;
    for (i = 0; i < n; i++) coeffs[i] = coefficients[i];
    for (k = 0; k <= order; k++) {
        double acc = 0.0 * lam;
        for (i = m - 1; i >= 0; i--) acc = acc * lam + coeffs[i];
        values[k] = acc;
        /* coeffs = [i * a for i, a in enumerate(coeffs)][1:] or [0.0] */
        for (i = 1; i < m; i++) coeffs[i - 1] = (double)i * coeffs[i];
        m -= 1;
        if (m == 0) {
            coeffs[0] = 0.0;
            m = 1;
        }
    }
}

int polynomial_check(const Polynomial *poly, char *msg, size_t size) {
    char name[32];
    int i, constant = 1;
    if (poly->n_a < 1 || poly->n_b < 1) {
        snprintf(msg, size, "polynomial path: a and b need at least one coefficient each");
        return -1;
    }
    if (poly->n_a > PATHS_MAX_COEFFICIENTS || poly->n_b > PATHS_MAX_COEFFICIENTS) {
        snprintf(msg, size, "polynomial path: at most %d coefficients per axis", PATHS_MAX_COEFFICIENTS);
        return -1;
    }
    for (i = 0; i < poly->n_a; i++) {
        snprintf(name, sizeof name, "a[%d]", i);
        if (path_check_finite("polynomial", name, poly->a[i], msg, size)) return -1;
    }
    for (i = 0; i < poly->n_b; i++) {
        snprintf(name, sizeof name, "b[%d]", i);
        if (path_check_finite("polynomial", name, poly->b[i], msg, size)) return -1;
    }
    for (i = 1; i < poly->n_a; i++) constant = constant && poly->a[i] == 0.0;
    for (i = 1; i < poly->n_b; i++) constant = constant && poly->b[i] == 0.0;
    if (constant) {
        snprintf(msg, size, "polynomial path: a and b are constant, the curve is a single point");
        return -1;
    }
    return 0;
}

PathPoint polynomial_at(const Polynomial *poly, double lam) {
    double xd[5], yd[5];
    poly_derivatives(poly->a, poly->n_a, lam, 4, xd);
    poly_derivatives(poly->b, poly->n_b, lam, 4, yd);
    return geometry_from_derivatives(xd, yd);
}

PathPoint geometry_from_derivatives(const double xd[5], const double yd[5]) {
    double x0 = xd[0], x1 = xd[1], x2 = xd[2], x3 = xd[3], x4 = xd[4];
    double y0 = yd[0], y1 = yd[1], y2 = yd[2], y3 = yd[3], y4 = yd[4];
    double sigma2 = x1 * x1 + y1 * y1;
    double sigma = sqrt(sigma2);
    /* curvature numerator N = x' y'' - y' x'' and its lambda-derivatives; P = x' x'' + y' y'' */
    double N = x1 * y2 - y1 * x2;
    double N1 = x1 * y3 - y1 * x3;
    double N2 = x1 * y4 - y1 * x4 + x2 * y3 - y2 * x3;
    double P = x1 * x2 + y1 * y2;
    double P1 = x2 * x2 + y2 * y2 + x1 * x3 + y1 * y3;
    double s3 = sigma2 * sigma;
    double s5 = s3 * sigma2;
    double s7 = s5 * sigma2;
    double c_c = N / s3;
    double dc_dlam = N1 / s3 - 3.0 * N * P / s5;
    double d2c_dlam2 = N2 / s3 - 6.0 * N1 * P / s5 - 3.0 * N * P1 / s5 + 15.0 * N * P * P / s7;
    double zero = 0.0 * sigma;
    PathPoint p;
    p.x = x0;
    p.y = y0;
    p.psi_F = atan2(y1, x1);
    p.sigma = sigma;
    p.c_c = c_c;
    p.g_c = dc_dlam / sigma;
    p.h_c = (d2c_dlam2 - dc_dlam * P / sigma2) / sigma2;
    p.ratio = 1.0 + zero;
    p.ratio_rate = zero;
    return p;
}

int offset_check(double d, char *msg, size_t size) {
    return path_check_finite("offset", "d", d, msg, size);
}

int circle_check_offset(const Circle *circle, double d, char *msg, size_t size) {
    char td[40], tr[40];
    if (offset_check(d, msg, size)) return -1;
    if (d * (double)circle->direction >= circle->R) {
        py_repr(d, td, sizeof td);
        py_repr(circle->R, tr, sizeof tr);
        snprintf(msg, size, "offset path: lateral offset d = %s m puts the curve through or past the circle's centre (R = %s m)", td, tr);
        return -1;
    }
    return 0;
}

PathPoint offset_at(PathPoint b, double d) {
    double k = 1.0 - d * b.c_c;
    double k2 = k * k;
    PathPoint p;
    p.x = b.x - d * sin(b.psi_F);
    p.y = b.y + d * cos(b.psi_F);
    p.psi_F = b.psi_F;
    p.sigma = b.sigma * k;
    p.c_c = b.c_c / k;
    p.g_c = b.g_c / (k2 * k);
    p.h_c = b.h_c / (k2 * k2) + 3.0 * d * b.g_c * b.g_c / (k2 * k2 * k);
    p.ratio = k * b.ratio;
    p.ratio_rate = -d * b.g_c * b.ratio * b.ratio + k * b.ratio_rate;
    return p;
}

void frenet_errors(double x, double y, const PathPoint *point, double *s_e, double *y_e) {
    double dx = x - point->x;
    double dy = y - point->y;
    double c = cos(point->psi_F);
    double s = sin(point->psi_F);
    *s_e = dx * c + dy * s;
    *y_e = -dx * s + dy * c;
}

double wrap_angle(double angle) {
    return atan2(sin(angle), cos(angle));
}
