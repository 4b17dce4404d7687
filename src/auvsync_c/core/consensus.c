/* The C twin of src/auvsync_core/consensus.py, function for function and in the same order of operations
 * (Xiang et al. 2012, eqs. (19)-(21)). */
#include "consensus.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "pyfloat.h"

double band_mid(SpeedBand b) { return 0.5 * (b.u_min + b.u_max); }

static int root_of(int *parent, int v) {
    while (parent[v] != v) {
        parent[v] = parent[parent[v]];
        v = parent[v];
    }
    return v;
}

int components(int n, const Edge *edges, size_t n_edges, int *parent, int *root) {
    int v, count = 0;
    size_t k;
    for (v = 0; v < n; v++) {
        parent[v] = v;
    }
    for (k = 0; k < n_edges; k++) {
        parent[root_of(parent, edges[k].i)] = root_of(parent, edges[k].j);
    }
    /* name each component by its smallest vertex (the Python's groups, sorted) */
    for (v = 0; v < n; v++) {
        root[v] = -1;
    }
    for (v = 0; v < n; v++) {
        int r = root_of(parent, v), u;
        for (u = 0; u < v; u++) {
            if (root_of(parent, u) == r) {
                root[v] = root[u];
                break;
            }
        }
        if (root[v] < 0) {
            root[v] = v;
            count++;
        }
    }
    return count;
}

int components_text(int n, const int *root, char *out, size_t size) {
    size_t pos = 0;
    int c, v, first_group = 1;
    pos += (size_t)snprintf(out + pos, pos < size ? size - pos : 0, "[");
    for (c = 0; c < n; c++) {
        int first = 1;
        if (root[c] != c) {
            continue;
        }
        pos += (size_t)snprintf(out + pos, pos < size ? size - pos : 0, "%s[", first_group ? "" : ", ");
        first_group = 0;
        for (v = c; v < n; v++) {
            if (root[v] == c) {
                pos += (size_t)snprintf(out + pos, pos < size ? size - pos : 0, "%s%d", first ? "" : ", ", v + 1);
                first = 0;
            }
        }
        pos += (size_t)snprintf(out + pos, pos < size ? size - pos : 0, "]");
    }
    pos += (size_t)snprintf(out + pos, pos < size ? size - pos : 0, "]");
    return pos < size ? 0 : -1;
}

double laplacian_row(int i, const int *nbr, const double *w, size_t count, const double *values) {
    double s = 0.0; /* sum() from integer 0: 0 + -0.0 is 0.0, as 0.0 + -0.0 */
    size_t k;
    for (k = 0; k < count; k++) {
        s += w[k] * (values[i] - values[nbr[k]]);
    }
    return s;
}

int check_bands(const SpeedBand *bands, int n, double rel_tol, char *msg, size_t size) {
    char a[PY_REPR_SIZE], b[PY_REPR_SIZE];
    double hi, lo, big;
    int k;
    for (k = 0; k < n; k++) {
        py_repr(bands[k].u_min, a, sizeof a);
        py_repr(bands[k].u_max, b, sizeof b);
        if (!(isfinite(bands[k].u_min) && isfinite(bands[k].u_max))) {
            snprintf(msg, size, "vehicle %d: speed band [%s, %s] must be finite", k + 1, a, b);
            return -1;
        }
        if (!(bands[k].u_min < bands[k].u_max)) {
            snprintf(msg, size, "vehicle %d: speed band needs u_min < u_max, got [%s, %s]", k + 1, a, b);
            return -1;
        }
        if (bands[k].u_min <= 0.0) {
            snprintf(msg, size, "vehicle %d: speed band needs u_min > 0 (the controller needs a moving vehicle), got %s", k + 1, a);
            return -1;
        }
    }
    hi = lo = band_mid(bands[0]);
    big = fabs(band_mid(bands[0]));
    for (k = 1; k < n; k++) {
        hi = py_max(hi, band_mid(bands[k]));
        lo = py_min(lo, band_mid(bands[k]));
        big = py_max(big, fabs(band_mid(bands[k])));
    }
    if (hi - lo > rel_tol * big) {
        size_t pos = (size_t)snprintf(msg, size, "speed bands break eq. (20): their midpoints (u_min + u_max)/2 must be equal, got ");
        for (k = 0; k < n && pos < size; k++) {
            pos += (size_t)snprintf(msg + pos, size - pos, "%svehicle %d: %g", k ? ", " : "", k + 1, band_mid(bands[k]));
        }
        return -1;
    }
    return 0;
}

void speed_from_coupling(int n, const double *Le, const double *Le_dot, const double *ratio, const double *ratio_dot,
                         const double *rho, const SpeedBand *bands, double *u_d, double *u_d_dot) {
    int i;
    for (i = 0; i < n; i++) {
        double gain = (bands[i].u_max - bands[i].u_min) / (2.0 * PY_PI);
        double u_hat = band_mid(bands[i]) - gain * atan(Le[i]);
        double u_hat_dot = -gain * Le_dot[i] / (1.0 + Le[i] * Le[i]);
        double scale = rho[i] * ratio[i];
        u_d[i] = scale * u_hat;
        u_d_dot[i] = rho[i] * (ratio_dot[i] * u_hat + ratio[i] * u_hat_dot);
    }
}

void speed_command(int n, const double *xi, const double *xi_dot, const double *ratio, const double *ratio_dot,
                   const double *offsets, const double *offsets_dot, const double *rho, const SpeedBand *bands,
                   const int *nbr_start, const int *nbr, const double *w, double *scratch,
                   double *u_d, double *u_d_dot, double *s_hat) {
    double *e = scratch, *e_dot = scratch + n, *Le = scratch + 2 * n, *Le_dot = scratch + 3 * n;
    int i;
    for (i = 0; i < n; i++) {
        s_hat[i] = xi[i] / rho[i];
    }
    for (i = 0; i < n; i++) {
        e[i] = s_hat[i] - offsets[i];
    }
    for (i = 0; i < n; i++) {
        e_dot[i] = xi_dot[i] / rho[i] - offsets_dot[i];
    }
    for (i = 0; i < n; i++) {
        size_t count = (size_t)(nbr_start[i + 1] - nbr_start[i]);
        Le[i] = laplacian_row(i, nbr + nbr_start[i], w + nbr_start[i], count, e);
        Le_dot[i] = laplacian_row(i, nbr + nbr_start[i], w + nbr_start[i], count, e_dot);
    }
    speed_from_coupling(n, Le, Le_dot, ratio, ratio_dot, rho, bands, u_d, u_d_dot);
}

double linear_gain(const SpeedBand *bands, int n) {
    double g = (bands[0].u_max - bands[0].u_min) / (2.0 * PY_PI);
    int i;
    for (i = 1; i < n; i++) {
        g = py_max(g, (bands[i].u_max - bands[i].u_min) / (2.0 * PY_PI));
    }
    return g;
}

double lyapunov_VS(const double *e, const Edge *edges, size_t n_edges) {
    double s = 0.0;
    size_t k;
    for (k = 0; k < n_edges; k++) {
        s += edges[k].w * pow(e[edges[k].i] - e[edges[k].j], 2.0);
    }
    return 0.5 * s;
}
