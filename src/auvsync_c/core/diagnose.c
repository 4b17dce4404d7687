/* Messages that name the quantity of a failed computation: the C twin of auvsync_fmu_support/diagnose.py. */
#include "diagnose.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "pyfloat.h"

static void append(char *out, size_t size, const char *text) {
    size_t used = strlen(out);
    size_t n = strlen(text);
    if (used + 1 >= size) return;
    if (n > size - used - 1) n = size - used - 1;
    memcpy(out + used, text, n);
    out[used + n] = '\0';
}

void explain(const char *instance, const char *what, double time, const char *const *names, const double *values, int n,
             const char *cause, char *out, size_t size) {
    char piece[512], number[40];
    int i, k, bad = 0, picked[3] = {-1, -1, -1}, n_largest = 0;
    double top = 0.0;
    if (size == 0) return;
    snprintf(out, size, "%s: %s at t = %g s failed", instance, what, time);
    for (i = 0; i < n; i++) {
        if (isfinite(values[i])) continue;
        py_repr(values[i], number, sizeof number);
        snprintf(piece, sizeof piece, "%s%s = %s", bad ? ", " : "; non-finite: ", names[i], number);
        append(out, size, piece);
        bad++;
    }
    /* the three largest finite magnitudes, the first of equals first (a stable sort's order) */
    for (k = 0; k < 3; k++) {
        int best = -1;
        for (i = 0; i < n; i++) {
            if (!isfinite(values[i]) || i == picked[0] || i == picked[1]) continue;
            if (best < 0 || fabs(values[i]) > fabs(values[best])) best = i;
        }
        if (best < 0) break;
        picked[k] = best;
        n_largest++;
    }
    for (k = 0; k < n_largest; k++) {
        snprintf(piece, sizeof piece, "%s%s = %.3g", k ? ", " : "; largest: ", names[picked[k]], values[picked[k]]);
        append(out, size, piece);
    }
    if (n_largest) top = fabs(values[picked[0]]);
    if (cause != NULL) {
        snprintf(piece, sizeof piece, " (%s)", cause);
        append(out, size, piece);
    }
    if (bad || (n_largest && top > 1e6)) append(out, size, "; the run has probably diverged: the step size may be too large for these gains");
}
