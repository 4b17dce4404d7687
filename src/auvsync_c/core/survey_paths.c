/* Survey paths: the C twin of src/auvsync_core/survey_paths.py (see survey_paths.h). */
#include "survey_paths.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pyfloat.h"

/* ---- the points text ------------------------------------------------------------------------ */

/* The ASCII whitespace of Python's str.split() and str.strip(). */
static int py_space(char c) {
    return c == ' ' || (c >= '\t' && c <= '\r') || (c >= '\x1c' && c <= '\x1f');
}

/* repr() of an ASCII/UTF-8 Python string into out. */
static void py_str_repr(const char *s, size_t len, char *out, size_t size) {
    size_t i, k = 0;
    char quote = (memchr(s, '\'', len) && !memchr(s, '"', len)) ? '"' : '\'';
    if (size < 8) return;
    out[k++] = quote;
    for (i = 0; i < len && k + 6 < size; i++) {
        unsigned char c = (unsigned char)s[i];
        if (c == '\\' || c == (unsigned char)quote) { out[k++] = '\\'; out[k++] = (char)c; }
        else if (c == '\t') { out[k++] = '\\'; out[k++] = 't'; }
        else if (c == '\n') { out[k++] = '\\'; out[k++] = 'n'; }
        else if (c == '\r') { out[k++] = '\\'; out[k++] = 'r'; }
        else if (c < 0x20 || c == 0x7f) k += (size_t)snprintf(out + k, size - k, "\\x%02x", c);
        else out[k++] = (char)c;
    }
    out[k++] = quote;
    out[k] = '\0';
}

static int strncasecmp_ascii(const char *a, const char *b, size_t n) {
    size_t i;
    for (i = 0; i < n; i++)
        if (tolower((unsigned char)a[i]) != tolower((unsigned char)b[i])) return 1;
    return 0;
}

static int digits_with_underscores(const char **p, char **out) {
    /* digits, single underscores only between two digits; returns the number of digits */
    int count = 0;
    while (isdigit((unsigned char)**p) || (**p == '_' && count > 0 && isdigit((unsigned char)(*p)[1]))) {
        if (**p != '_') { *(*out)++ = **p; count++; }
        (*p)++;
    }
    return count;
}

/* float(field) as Python reads a number (decimal, inf, infinity, nan, underscores between digits):
 * 0 with *value, or -1 where Python raises ValueError.  field is NUL-terminated, len its length. */
static int py_float(const char *field, size_t len, double *value) {
    char clean[512], *out = clean;
    const char *p = field, *end = field + len;
    int mantissa = 0;
    if (len >= sizeof clean) return -1;
    if (*p == '+' || *p == '-') *out++ = *p++;
    {
        size_t rest = (size_t)(end - p);
        if ((rest == 3 && (!strncasecmp_ascii(p, "inf", 3) || !strncasecmp_ascii(p, "nan", 3))) ||
            (rest == 8 && !strncasecmp_ascii(p, "infinity", 8))) {
            memcpy(out, p, rest);
            out[rest] = '\0';
            *value = strtod(clean, NULL);
            return 0;
        }
    }
    mantissa += digits_with_underscores(&p, &out);
    if (*p == '.') {
        *out++ = *p++;
        mantissa += digits_with_underscores(&p, &out);
    }
    if (mantissa == 0) return -1;
    if (p < end && (*p == 'e' || *p == 'E')) {
        *out++ = *p++;
        if (*p == '+' || *p == '-') *out++ = *p++;
        if (digits_with_underscores(&p, &out) == 0) return -1;
    }
    if (p != end) return -1;
    *out = '\0';
    *value = strtod(clean, NULL);
    return 0;
}

int points_from_text(const char *text, const char *name, double **xy, int *n, char *msg, size_t size) {
    size_t len = strlen(text), start = 0, cap = 16;
    char *copy = malloc(len + 1), item_repr[256];
    double *out = malloc(cap * 2 * sizeof(double));
    int count = 0;
    *xy = NULL;
    *n = 0;
    if (!copy || !out) {
        free(copy);
        free(out);
        snprintf(msg, size, "%s: out of memory", name);
        return -1;
    }
    memcpy(copy, text, len + 1);
    for (start = 0; start < len; start++)
        if (copy[start] == ',') copy[start] = ' ';
    start = 0;
    while (start <= len) {
        size_t stop = start, a, b, fields = 0, f0 = 0, l0 = 0, f1 = 0, l1 = 0, i;
        while (stop < len && copy[stop] != ';') stop++;
        a = start;
        b = stop;
        while (a < b && py_space(copy[a])) a++;
        while (b > a && py_space(copy[b - 1])) b--;
        if (a < b) { /* a non-blank item: its fields */
            double x, y;
            char field0[512], field1[512];
            i = a;
            while (i < b) {
                size_t f = i;
                while (i < b && !py_space(copy[i])) i++;
                if (fields == 0) { f0 = f; l0 = i - f; }
                else if (fields == 1) { f1 = f; l1 = i - f; }
                fields++;
                while (i < b && py_space(copy[i])) i++;
            }
            py_str_repr(copy + a, b - a, item_repr, sizeof item_repr);
            if (fields != 2) {
                snprintf(msg, size, "%s: point %d must be two numbers 'x y', got %s", name, count, item_repr);
                goto fail;
            }
            if (l0 >= sizeof field0 || l1 >= sizeof field1) goto not_numbers;
            memcpy(field0, copy + f0, l0);
            field0[l0] = '\0';
            memcpy(field1, copy + f1, l1);
            field1[l1] = '\0';
            if (py_float(field0, l0, &x) || py_float(field1, l1, &y)) goto not_numbers;
            if (!(isfinite(x) && isfinite(y))) {
                snprintf(msg, size, "%s: point %d must be finite, got %s", name, count, item_repr);
                goto fail;
            }
            if ((size_t)count == cap) {
                double *bigger = realloc(out, cap * 4 * sizeof(double));
                if (!bigger) {
                    snprintf(msg, size, "%s: out of memory", name);
                    goto fail;
                }
                out = bigger;
                cap *= 2;
            }
            out[2 * count] = x;
            out[2 * count + 1] = y;
            count++;
            goto next;
        not_numbers:
            snprintf(msg, size, "%s: point %d is not two numbers: %s", name, count, item_repr);
            goto fail;
        }
    next:
        start = stop + 1;
    }
    free(copy);
    *xy = out;
    *n = count;
    return 0;
fail:
    free(copy);
    free(out);
    return -1;
}

/* ---- shared checks ------------------------------------------------------------------------- */

/* _points: at least minimum points, no point repeating the one before. */
static int check_points(const char *kind, const double *pts, int n, int minimum, char *msg, size_t size) {
    char name[40], tx[40], ty[40];
    int i;
    for (i = 0; i < n; i++) {
        snprintf(name, sizeof name, "points[%d][0]", i);
        if (path_check_finite(kind, name, pts[2 * i], msg, size)) return -1;
        snprintf(name, sizeof name, "points[%d][1]", i);
        if (path_check_finite(kind, name, pts[2 * i + 1], msg, size)) return -1;
    }
    if (n < minimum) {
        snprintf(msg, size, "%s path: points needs at least %d points, got %d", kind, minimum, n);
        return -1;
    }
    for (i = 1; i < n; i++) {
        if (py_hypot(pts[2 * i] - pts[2 * i - 2], pts[2 * i + 1] - pts[2 * i - 1]) <= 1e-9) {
            py_repr(pts[2 * i], tx, sizeof tx);
            py_repr(pts[2 * i + 1], ty, sizeof ty);
            snprintf(msg, size, "%s path: points[%d] repeats points[%d] ([%s, %s])", kind, i, i - 1, tx, ty);
            return -1;
        }
    }
    return 0;
}

static double *copy_points(const double *pts, int n) {
    double *out = malloc((size_t)(2 * n) * sizeof(double));
    if (out) memcpy(out, pts, (size_t)(2 * n) * sizeof(double));
    return out;
}

int path_segment(const double *breaks, int n, double value) {
    int lo = 0, hi = n; /* bisect_right */
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (value < breaks[mid]) hi = mid;
        else lo = mid + 1;
    }
    return lo - 1 < 0 ? 0 : lo - 1;
}

static double sample(double lo, double hi, int k, int n) {
    return lo + (hi - lo) * (double)k / (double)n;
}

/* ---- waypoints ----------------------------------------------------------------------------- */

void waypoints_free(Waypoints *w) {
    free(w->points);
    free(w->starts);
    memset(w, 0, sizeof *w);
}

static int waypoints_tables(Waypoints *w, const double *chi, const double *length, const double *theta, const double *tangent) {
    int n_legs = w->n_points - 1, k, m = 0, cap = 2 * n_legs;
    double s = 0.0, psi = chi[0], x = w->points[0], y = w->points[1], R = w->turn_radius;
    w->starts = malloc((size_t)(5 * cap) * sizeof(double));
    if (!w->starts) return -1;
    w->xs = w->starts + cap;
    w->ys = w->xs + cap;
    w->psis = w->ys + cap;
    w->curvatures = w->psis + cap;
    for (k = 0; k < n_legs; k++) {
        double line = length[k] - tangent[k] - tangent[k + 1];
        w->starts[m] = s;
        w->xs[m] = x;
        w->ys[m] = y;
        w->psis[m] = psi;
        w->curvatures[m] = 0.0;
        m++;
        s += line;
        x += line * cos(psi);
        y += line * sin(psi);
        if (k + 1 < n_legs && theta[k + 1] != 0.0) {
            double c = copysign(1.0 / R, theta[k + 1]), psi_end;
            w->starts[m] = s;
            w->xs[m] = x;
            w->ys[m] = y;
            w->psis[m] = psi;
            w->curvatures[m] = c;
            m++;
            psi_end = psi + theta[k + 1];
            x += (sin(psi_end) - sin(psi)) / c;
            y -= (cos(psi_end) - cos(psi)) / c;
            s += R * fabs(theta[k + 1]);
            psi = psi_end;
        }
    }
    w->n_segments = m;
    w->length = s;
    return 0;
}

int waypoints_build(Waypoints *w, const double *pts, int n, double turn_radius, char *msg, size_t size) {
    char tr[40];
    double R, *chi = NULL, *length, *theta, *tangent;
    int n_legs, k, status = -1;
    memset(w, 0, sizeof *w);
    if (check_points("waypoints", pts, n, 2, msg, size)) return -1;
    if (path_check_finite("waypoints", "turn_radius", turn_radius, msg, size)) return -1;
    R = turn_radius;
    py_repr(R, tr, sizeof tr);
    if (R <= 0.0) {
        snprintf(msg, size, "waypoints path: turn_radius must be > 0, got %s", tr);
        return -1;
    }
    n_legs = n - 1;
    chi = malloc((size_t)(4 * n + 2) * sizeof(double));
    if (!chi) goto memory;
    length = chi + n_legs;
    theta = length + n_legs;
    tangent = theta + n_legs + 1;
    for (k = 0; k < n_legs; k++) {
        double dx = pts[2 * k + 2] - pts[2 * k], dy = pts[2 * k + 3] - pts[2 * k + 1];
        chi[k] = atan2(dy, dx);
        length[k] = py_hypot(dx, dy);
    }
    theta[0] = 0.0;
    for (k = 1; k < n_legs; k++) theta[k] = wrap_angle(chi[k] - chi[k - 1]);
    theta[n_legs] = 0.0;
    for (k = 1; k < n_legs; k++) {
        if (fabs(theta[k]) > PY_PI - 1e-6) {
            snprintf(msg, size, "waypoints path: points[%d] reverses the direction (a 180 degree turn); "
                     "no arc of turn_radius can join the legs", k);
            goto done;
        }
    }
    for (k = 0; k <= n_legs; k++) tangent[k] = R * tan(0.5 * fabs(theta[k]));
    for (k = 0; k < n_legs; k++) {
        double need = tangent[k] + tangent[k + 1];
        if (need > length[k] * (1.0 + 1e-12)) {
            snprintf(msg, size, "waypoints path: turn_radius = %s m is too large for the leg from points[%d] to points[%d]: "
                     "it is %.6g m long and its arcs need %.6g m (largest radius it holds: %.6g m)",
                     tr, k, k + 1, length[k], need, R * length[k] / need);
            goto done;
        }
    }
    w->n_points = n;
    w->turn_radius = R;
    w->points = copy_points(pts, n);
    if (!w->points || waypoints_tables(w, chi, length, theta, tangent)) goto memory;
    status = 0;
    goto done;
memory:
    snprintf(msg, size, "waypoints path: out of memory");
done:
    free(chi);
    if (status) waypoints_free(w);
    return status;
}

int waypoints_check_offset(const Waypoints *w, double d, char *msg, size_t size) {
    char td[40], tr[40];
    int i;
    if (offset_check(d, msg, size)) return -1;
    for (i = 0; i < w->n_segments; i++) {
        double c = w->curvatures[i];
        if (c != 0.0 && 1.0 - d * c <= 0.0) {
            py_repr(d, td, sizeof td);
            py_repr(w->turn_radius, tr, sizeof tr);
            snprintf(msg, size, "offset path: lateral offset d = %s m reaches the centre of a turn of radius %s m "
                     "(needs |d| < turn_radius)", td, tr);
            return -1;
        }
    }
    return 0;
}

PathPoint waypoints_at(const Waypoints *w, double lam) {
    int i = path_segment(w->starts, w->n_segments, lam);
    double s0 = w->starts[i], x0 = w->xs[i], y0 = w->ys[i], psi0 = w->psis[i], c = w->curvatures[i];
    double u = lam - s0;
    int straight = c == 0.0;
    double c_safe = straight ? 1.0 : c;
    double psi = psi0 + c * u;
    double sin0 = sin(psi0), cos0 = cos(psi0);
    double zero = 0.0 * lam;
    PathPoint p;
    p.x = x0 + (straight ? u * cos0 : (sin(psi) - sin0) / c_safe);
    p.y = y0 + (straight ? u * sin0 : -(cos(psi) - cos0) / c_safe);
    p.psi_F = psi;
    p.sigma = 1.0 + zero;
    p.c_c = c + zero;
    p.g_c = zero;
    p.h_c = zero;
    p.ratio = 1.0 + zero;
    p.ratio_rate = zero;
    return p;
}

/* ---- lawnmower ----------------------------------------------------------------------------- */

void lawnmower_points(double x0, double y0, double heading, int lanes, double lane_spacing, double lane_length, int side, double *out) {
    double t[2], n[2];
    int k;
    t[0] = cos(heading);
    t[1] = sin(heading);
    n[0] = (double)(-side) * t[1];
    n[1] = (double)side * t[0];
    for (k = 0; k < lanes; k++) {
        double ax = x0 + (double)k * lane_spacing * n[0], ay = y0 + (double)k * lane_spacing * n[1];
        double bx = ax + lane_length * t[0], by = ay + lane_length * t[1];
        double *p = out + 4 * k;
        if (k % 2 == 0) {
            p[0] = ax;
            p[1] = ay;
            p[2] = bx;
            p[3] = by;
        } else {
            p[0] = bx;
            p[1] = by;
            p[2] = ax;
            p[3] = ay;
        }
    }
}

int lawnmower_build(Waypoints *w, double x0, double y0, double heading, int lanes, double lane_spacing, double lane_length,
                    double turn_radius, int side, char *msg, size_t size) {
    const char *names[6] = {"x0", "y0", "heading", "lane_spacing", "lane_length", "turn_radius"};
    double values[6], *points;
    char text[40], twice[40], other[40];
    int i, status;
    values[0] = x0;
    values[1] = y0;
    values[2] = heading;
    values[3] = lane_spacing;
    values[4] = lane_length;
    values[5] = turn_radius;
    memset(w, 0, sizeof *w);
    for (i = 0; i < 6; i++)
        if (path_check_finite("lawnmower", names[i], values[i], msg, size)) return -1;
    if (lanes < 1) {
        snprintf(msg, size, "lawnmower path: lanes must be an integer >= 1, got %d", lanes);
        return -1;
    }
    if (side != 1 && side != -1) {
        snprintf(msg, size, "lawnmower path: side must be 1 (next lane to the left) or -1 (to the right), got %d", side);
        return -1;
    }
    for (i = 3; i < 6; i++) {
        if (!(values[i] > 0.0)) {
            py_repr(values[i], text, sizeof text);
            snprintf(msg, size, "lawnmower path: %s must be > 0, got %s", names[i], text);
            return -1;
        }
    }
    py_repr(turn_radius, text, sizeof text);
    py_repr(2.0 * turn_radius, twice, sizeof twice);
    if (lanes > 1 && 2.0 * turn_radius > lane_spacing) {
        py_repr(lane_spacing, other, sizeof other);
        snprintf(msg, size, "lawnmower path: turn_radius = %s m needs lane_spacing >= 2 turn_radius = %s m (got lane_spacing = %s m)",
                 text, twice, other);
        return -1;
    }
    if (lanes > 2 && 2.0 * turn_radius > lane_length) {
        py_repr(lane_length, other, sizeof other);
        snprintf(msg, size, "lawnmower path: turn_radius = %s m needs lane_length >= 2 turn_radius = %s m (got lane_length = %s m)",
                 text, twice, other);
        return -1;
    }
    points = malloc((size_t)(4 * lanes) * sizeof(double));
    if (!points) {
        snprintf(msg, size, "lawnmower path: out of memory");
        return -1;
    }
    lawnmower_points(x0, y0, heading, lanes, lane_spacing, lane_length, side, points);
    status = waypoints_build(w, points, 2 * lanes, turn_radius, msg, size);
    free(points);
    return status;
}

/* ---- the quintic spline -------------------------------------------------------------------- */

/* A row of the banded system: its entries in the order the Python's dict holds them. */
#define ROW_CAPACITY 24
typedef struct {
    int n;
    int column[ROW_CAPACITY];
    double value[ROW_CAPACITY];
} SparseRow;

static double row_get(const SparseRow *row, int column) {
    int i;
    for (i = 0; i < row->n; i++)
        if (row->column[i] == column) return row->value[i];
    return 0.0;
}

static int row_set(SparseRow *row, int column, double value) {
    int i;
    for (i = 0; i < row->n; i++) {
        if (row->column[i] == column) {
            row->value[i] = value;
            return 0;
        }
    }
    if (row->n == ROW_CAPACITY) return -1;
    row->column[row->n] = column;
    row->value[row->n] = value;
    row->n++;
    return 0;
}

/* _solve_banded: Gaussian elimination with partial pivoting; rows and b are overwritten, z out. */
static int solve_banded(SparseRow *a, double *b, int n, int band, double *z, char *msg, size_t size) {
    int k, i, j;
    for (k = 0; k < n; k++) {
        int last = n < k + band + 1 ? n : k + band + 1, p = k;
        double best = fabs(row_get(&a[k], k)), pivot;
        for (i = k + 1; i < last; i++) {
            double v = fabs(row_get(&a[i], k));
            if (v > best) {
                best = v;
                p = i;
            }
        }
        pivot = row_get(&a[p], k);
        if (fabs(pivot) < 1e-300) {
            snprintf(msg, size, "spline path: the interpolation system is singular (points too few or degenerate)");
            return -1;
        }
        if (p != k) {
            SparseRow t = a[k];
            double tb = b[k];
            a[k] = a[p];
            a[p] = t;
            b[k] = b[p];
            b[p] = tb;
        }
        for (i = k + 1; i < last; i++) {
            double f = row_get(&a[i], k) / pivot;
            if (f != 0.0) {
                for (j = 0; j < a[k].n; j++) {
                    int column = a[k].column[j];
                    if (column >= k && row_set(&a[i], column, row_get(&a[i], column) - f * a[k].value[j])) {
                        snprintf(msg, size, "spline path: the interpolation system outgrew its band");
                        return -1;
                    }
                }
                b[i] -= f * b[k];
            }
        }
    }
    for (k = n - 1; k >= 0; k--) {
        double sum = 0.0; /* sum(...) starts from the integer 0: 0 + -0.0 is 0.0, as here */
        for (j = 0; j < a[k].n; j++)
            if (a[k].column[j] > k) sum += a[k].value[j] * z[a[k].column[j]];
        z[k] = (b[k] - sum) / row_get(&a[k], k);
    }
    return 0;
}

static void hermite5(double p0, double p1, double d0, double e0, double d1, double e1, double h, double c[6]) {
    double A = p1 - p0 - d0 * h - 0.5 * e0 * h * h;
    double B = d1 - d0 - e0 * h;
    double C = e1 - e0;
    c[0] = p0;
    c[1] = d0;
    c[2] = 0.5 * e0;
    c[3] = (10.0 * A - 4.0 * B * h + 0.5 * C * h * h) / pow(h, 3.0);
    c[4] = (-15.0 * A + 7.0 * B * h - C * h * h) / pow(h, 4.0);
    c[5] = (6.0 * A - 3.0 * B * h + 0.5 * C * h * h) / pow(h, 5.0);
}

static void third_fourth(const double c[6], double u, double r[2]) {
    r[0] = 6.0 * c[3] + 24.0 * c[4] * u + 60.0 * c[5] * u * u;
    r[1] = 24.0 * c[4] + 120.0 * c[5] * u;
}

typedef struct {
    int n;
    const double *knots, *values, *h;
} QuinticAxis;

static void axis_segment(const QuinticAxis *q, int i, const double *z, double c[6]) {
    hermite5(q->values[i], q->values[i + 1], z[2 * i], z[2 * i + 1], z[2 * i + 2], z[2 * i + 3], q->h[i], c);
}

/* the two equations that belong to knot i */
static void axis_equations(const QuinticAxis *q, int i, const double *z, double r[2]) {
    double c[6], left[2], right[2];
    int n = q->n;
    if (i == 0) {
        axis_segment(q, 0, z, c);
        third_fourth(c, 0.0, r);
        return;
    }
    if (i == n - 1) {
        axis_segment(q, n - 2, z, c);
        third_fourth(c, q->h[n - 2], r);
        return;
    }
    axis_segment(q, i - 1, z, c);
    third_fourth(c, q->h[i - 1], left);
    axis_segment(q, i, z, c);
    third_fourth(c, 0.0, right);
    r[0] = left[0] - right[0];
    r[1] = left[1] - right[1];
}

/* _quintic_axis: the n - 1 segments of one coordinate into segments (work: 2 n rows, 6 n doubles). */
static int quintic_axis(const double *knots, const double *values, int n, double (*segments)[6], SparseRow *rows,
                        double *work, char *msg, size_t size) {
    int size2 = 2 * n, i, j, m;
    double *h = work, *rhs = h + n, *z = rhs + size2;
    QuinticAxis q;
    for (i = 0; i < n - 1; i++) h[i] = knots[i + 1] - knots[i];
    q.n = n;
    q.knots = knots;
    q.values = values;
    q.h = h;
    for (j = 0; j < size2; j++) z[j] = 0.0;
    for (i = 0; i < n; i++) {
        int lo = 2 * (i - 1 > 0 ? i - 1 : 0), hi = 2 * (i + 1 < n - 1 ? i + 1 : n - 1) + 2;
        double r0[2], r[2];
        SparseRow *pair = &rows[2 * i];
        pair[0].n = pair[1].n = 0;
        axis_equations(&q, i, z, r0);
        for (j = lo; j < hi; j++) {
            z[j] = 1.0;
            axis_equations(&q, i, z, r);
            z[j] = 0.0;
            for (m = 0; m < 2; m++)
                if (r[m] != r0[m]) row_set(&pair[m], j, r[m] - r0[m]);
        }
        rhs[2 * i] = -r0[0];
        rhs[2 * i + 1] = -r0[1];
    }
    if (solve_banded(rows, rhs, size2, 5, z, msg, size)) return -1;
    for (i = 0; i < n - 1; i++) axis_segment(&q, i, z, segments[i]);
    return 0;
}

static void taylor(const double c[6], double u, double out[6]) {
    double v[3];
    poly_derivatives(c, 6, u, 2, v);
    out[0] = v[0];
    out[1] = v[1];
    out[2] = 0.5 * v[2];
    out[3] = out[4] = out[5] = 0.0;
}

void spline_free(Spline *sp) {
    free(sp->points);
    free(sp->starts);
    memset(sp, 0, sizeof *sp);
}

static int check_regular(const void *path, void (*velocity)(const void *, double, double *, double *), double lo, double hi,
                         int n, const char *kind, char *msg, size_t size) {
    double vx, vy, scale, s;
    int k;
    velocity(path, lo, &vx, &vy);
    s = py_hypot(vx, vy);
    scale = 1e-300 > s ? 1e-300 : s; /* max(s, 1e-300) */
    for (k = 0; k <= n; k++) {
        double lam = sample(lo, hi, k, n);
        velocity(path, lam, &vx, &vy);
        if (py_hypot(vx, vy) <= 1e-6 * scale) {
            snprintf(msg, size, "%s path: the curve has a cusp (p'(lambda) = 0) near lambda = %.6g; the law needs a regular path",
                     kind, lam);
            return -1;
        }
    }
    return 0;
}

static int check_offset(const void *path, PathPoint (*at)(const void *, double), double d, double lo, double hi, int n,
                        const char *kind, char *msg, size_t size) {
    char td[40];
    double worst = 0.0;
    int k;
    if (offset_check(d, msg, size)) return -1;
    for (k = 0; k <= n; k++) {
        double v = d * at(path, sample(lo, hi, k, n)).c_c;
        if (k == 0 || v > worst) worst = v;
    }
    if (worst >= 1.0) {
        py_repr(d, td, sizeof td);
        snprintf(msg, size, "offset path: lateral offset d = %s m crosses the %s's centre of curvature "
                 "(largest d c_c = %.3g on a sampled lambda grid; needs < 1)", td, kind, worst);
        return -1;
    }
    return 0;
}

static void spline_velocity_of(const void *path, double lam, double *vx, double *vy) {
    spline_velocity((const Spline *)path, lam, vx, vy);
}

static PathPoint spline_at_of(const void *path, double lam) {
    return spline_at((const Spline *)path, lam);
}

int spline_build(Spline *sp, const double *pts, int n, char *msg, size_t size) {
    double *values = NULL, *work = NULL, (*cx)[6], (*cy)[6], h_last;
    SparseRow *rows = NULL;
    int i, status = -1, segs;
    memset(sp, 0, sizeof *sp);
    if (check_points("spline", pts, n, 3, msg, size)) return -1;
    segs = n + 1;
    /* one block: starts[segs], knots[n], cx[segs][6], cy[segs][6] */
    sp->starts = malloc((size_t)(segs + n + 12 * segs) * sizeof(double));
    sp->points = copy_points(pts, n);
    values = malloc((size_t)(2 * n) * sizeof(double));
    work = malloc((size_t)(6 * n) * sizeof(double));
    rows = malloc((size_t)(2 * n) * sizeof(SparseRow));
    if (!sp->starts || !sp->points || !values || !work || !rows) {
        snprintf(msg, size, "spline path: out of memory");
        goto done;
    }
    sp->n_points = n;
    sp->n_segments = segs;
    sp->knots = sp->starts + segs;
    sp->cx = (double (*)[6])(sp->knots + n);
    sp->cy = sp->cx + segs;
    cx = sp->cx;
    cy = sp->cy;
    sp->knots[0] = 0.0;
    for (i = 1; i < n; i++)
        sp->knots[i] = sp->knots[i - 1] + py_hypot(pts[2 * i] - pts[2 * i - 2], pts[2 * i + 1] - pts[2 * i - 1]);
    for (i = 0; i < n; i++) {
        values[i] = pts[2 * i];
        values[n + i] = pts[2 * i + 1];
    }
    /* the quintics go to segments 1 .. n - 1; the Taylor extensions to 0 and n */
    if (quintic_axis(sp->knots, values, n, cx + 1, rows, work, msg, size)) goto done;
    if (quintic_axis(sp->knots, values + n, n, cy + 1, rows, work, msg, size)) goto done;
    h_last = sp->knots[n - 1] - sp->knots[n - 2];
    taylor(cx[1], 0.0, cx[0]);
    taylor(cx[n - 1], h_last, cx[n]);
    taylor(cy[1], 0.0, cy[0]);
    taylor(cy[n - 1], h_last, cy[n]);
    sp->starts[0] = sp->knots[0];
    for (i = 0; i < n; i++) sp->starts[i + 1] = sp->knots[i];
    sp->length_parameter = sp->knots[n - 1];
    status = check_regular(sp, spline_velocity_of, sp->knots[0], sp->knots[n - 1], 40 * (n - 1), "spline", msg, size);
done:
    free(values);
    free(work);
    free(rows);
    if (status) spline_free(sp);
    return status;
}

int spline_check_offset(const Spline *sp, double d, char *msg, size_t size) {
    return check_offset(sp, spline_at_of, d, sp->knots[0], sp->knots[sp->n_points - 1], 40 * (sp->n_points - 1), "spline", msg, size);
}

void spline_velocity(const Spline *sp, double lam, double *vx, double *vy) {
    int i = path_segment(sp->starts, sp->n_segments, lam);
    double u = lam - sp->starts[i], v[2];
    poly_derivatives(sp->cx[i], 6, u, 1, v);
    *vx = v[1];
    poly_derivatives(sp->cy[i], 6, u, 1, v);
    *vy = v[1];
}

PathPoint spline_at(const Spline *sp, double lam) {
    int i = path_segment(sp->starts, sp->n_segments, lam);
    double u = lam - sp->starts[i], xd[5], yd[5];
    poly_derivatives(sp->cx[i], 6, u, 4, xd);
    poly_derivatives(sp->cy[i], 6, u, 4, yd);
    return geometry_from_derivatives(xd, yd);
}

/* ---- Lissajous ----------------------------------------------------------------------------- */

static void lissajous_velocity_of(const void *path, double lam, double *vx, double *vy) {
    lissajous_velocity((const Lissajous *)path, lam, vx, vy);
}

static PathPoint lissajous_at_of(const void *path, double lam) {
    return lissajous_at((const Lissajous *)path, lam);
}

/* The largest frequency whose a^4 is an exact 64-bit integer product (Python's ints are unbounded). */
#define LISSAJOUS_MAX_FREQUENCY 50000

int lissajous_check(const Lissajous *li, char *msg, size_t size) {
    const char *names[5] = {"x_c", "y_c", "A", "B", "phase"};
    double values[5];
    char text[40];
    int i, f[2], top;
    values[0] = li->x_c;
    values[1] = li->y_c;
    values[2] = li->A;
    values[3] = li->B;
    values[4] = li->phase;
    for (i = 0; i < 5; i++)
        if (path_check_finite("lissajous", names[i], values[i], msg, size)) return -1;
    for (i = 2; i < 4; i++) {
        if (!(values[i] > 0.0)) {
            py_repr(values[i], text, sizeof text);
            snprintf(msg, size, "lissajous path: %s must be > 0, got %s", names[i], text);
            return -1;
        }
    }
    f[0] = li->a;
    f[1] = li->b;
    for (i = 0; i < 2; i++) {
        if (f[i] < 1) {
            snprintf(msg, size, "lissajous path: %s must be an integer >= 1 (a closed figure), got %d", i ? "b" : "a", f[i]);
            return -1;
        }
        if (f[i] > LISSAJOUS_MAX_FREQUENCY) {
            snprintf(msg, size, "lissajous path: %s must be <= %d, got %d", i ? "b" : "a", LISSAJOUS_MAX_FREQUENCY, f[i]);
            return -1;
        }
    }
    top = li->a > li->b ? li->a : li->b;
    return check_regular(li, lissajous_velocity_of, 0.0, 2.0 * PY_PI, 400 * top, "lissajous", msg, size);
}

int lissajous_check_offset(const Lissajous *li, double d, char *msg, size_t size) {
    int top = li->a > li->b ? li->a : li->b;
    return check_offset(li, lissajous_at_of, d, 0.0, 2.0 * PY_PI, 400 * top, "lissajous", msg, size);
}

void lissajous_velocity(const Lissajous *li, double lam, double *vx, double *vy) {
    *vx = (double)li->a * li->A * cos((double)li->a * lam + li->phase);
    *vy = (double)li->b * li->B * cos((double)li->b * lam);
}

PathPoint lissajous_at(const Lissajous *li, double lam) {
    long long wa = li->a, wb = li->b;
    double ta = (double)wa * lam + li->phase;
    double tb = (double)wb * lam;
    double sa = li->A * sin(ta), ca = li->A * cos(ta);
    double sb = li->B * sin(tb), cb = li->B * cos(tb);
    double xd[5], yd[5];
    xd[0] = li->x_c + sa;
    xd[1] = (double)wa * ca;
    xd[2] = (double)(-wa * wa) * sa;
    xd[3] = (double)(-(wa * wa * wa)) * ca;
    xd[4] = (double)(wa * wa * wa * wa) * sa;
    yd[0] = li->y_c + sb;
    yd[1] = (double)wb * cb;
    yd[2] = (double)(-wb * wb) * sb;
    yd[3] = (double)(-(wb * wb * wb)) * cb;
    yd[4] = (double)(wb * wb * wb * wb) * sb;
    return geometry_from_derivatives(xd, yd);
}
