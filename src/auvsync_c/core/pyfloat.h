/* Python's float arithmetic where it is not plain IEEE + libm: CPython 3.11's math.hypot and the
 * repr() of a float.  Header only; pure functions, no state.
 *
 * math.hypot(x, y) in CPython 3.11 is not libm's hypot: it scales both arguments by a power of two
 * into [0.5, 1), squares them exactly (Dekker's product: T. J. Dekker, "A floating-point technique
 * for extending the available precision", Numer. Math. 18, 1971), sums with a compensation term and
 * corrects the square root once (Newton).  py_hypot follows those steps in the same order, so it
 * returns the same bits.  py_repr writes the shortest text that reads back to the same double, in
 * the layout of Python's repr (exponent when the decimal exponent is < -4 or >= 16). */
#ifndef AUVSYNC_PYFLOAT_H
#define AUVSYNC_PYFLOAT_H

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the longest repr() of a float and its terminating zero ("-2.2250738585072014e-308") */
#define PY_REPR_SIZE 32

/* max(a, b): a unless b > a; min(a, b): a unless b < a (not fmax/fmin: they differ on NaN and signed zeros) */
static inline double py_max(double a, double b) { return b > a ? b : a; }
static inline double py_min(double a, double b) { return b < a ? b : a; }

/* math.pi */
#define PY_PI 3.141592653589793

typedef struct { double hi, lo; } PyDoubleLength;

static inline PyDoubleLength py_split(double x) {
    double t = x * 134217729.0; /* 2^27 + 1 */
    double hi = t - (t - x);
    PyDoubleLength r;
    r.hi = hi;
    r.lo = x - hi;
    return r;
}

static inline PyDoubleLength py_exact_product(double x, double y) {
    PyDoubleLength a = py_split(x), b = py_split(y), r;
    double p = a.hi * b.hi;
    double q = a.hi * b.lo + a.lo * b.hi;
    double z = p + q;
    r.hi = z;
    r.lo = p - z + q + a.lo * b.lo;
    return r;
}

static inline PyDoubleLength py_fast_sum(double a, double b) {
    PyDoubleLength r;
    r.hi = a + b;
    r.lo = (a - r.hi) + b;
    return r;
}

static inline double py_norm2(double x, double y, double largest, int found_nan) {
    double v[2], scale, csum = 1.0, frac1 = 0.0, frac2 = 0.0, h, t;
    PyDoubleLength pr, sm;
    int e, i;
    if (isinf(largest)) return largest;
    if (found_nan) return NAN;
    if (largest == 0.0) return largest;
    frexp(largest, &e);
    if (e < -1023) return DBL_MIN * py_norm2(x / DBL_MIN, y / DBL_MIN, largest / DBL_MIN, 0);
    scale = ldexp(1.0, -e);
    v[0] = x;
    v[1] = y;
    for (i = 0; i < 2; i++) {
        t = v[i] * scale;
        pr = py_exact_product(t, t);
        sm = py_fast_sum(csum, pr.hi);
        csum = sm.hi;
        frac1 += pr.lo;
        frac2 += sm.lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2));
    pr = py_exact_product(-h, h);
    sm = py_fast_sum(csum, pr.hi);
    csum = sm.hi;
    frac1 += pr.lo;
    frac2 += sm.lo;
    t = csum - 1.0 + (frac1 + frac2);
    h += t / (2.0 * h);
    return h / scale;
}

/* math.hypot(x, y) of CPython 3.11, bit for bit. */
static inline double py_hypot(double x, double y) {
    double ax = fabs(x), ay = fabs(y), largest = 0.0;
    int found_nan = isnan(ax) || isnan(ay);
    if (ax > largest) largest = ax;
    if (ay > largest) largest = ay;
    return py_norm2(ax, ay, largest, found_nan);
}

/* repr(value) of a Python float into out (32 bytes hold every repr). */
static inline void py_repr(double value, char *out, size_t size) {
    char digits[32], text[64], *ex;
    int precision, exponent, decimals;
    if (isnan(value)) {
        strcpy(text, "nan");
    } else if (isinf(value)) {
        strcpy(text, value > 0 ? "inf" : "-inf");
    } else {
        for (precision = 1; precision < 17; precision++) {
            snprintf(digits, sizeof digits, "%.*e", precision - 1, value);
            if (strtod(digits, NULL) == value) break;
        }
        snprintf(digits, sizeof digits, "%.*e", precision - 1, value);
        /* digits is "[-]d.ddde[+-]XX": rebuild it in repr's layout */
        ex = strchr(digits, 'e');
        exponent = atoi(ex + 1) % 1000;
        *ex = '\0';
        if (exponent < -4 || exponent >= 16) {
            snprintf(text, sizeof text, "%.20se%c%02d", digits, exponent < 0 ? '-' : '+', exponent < 0 ? -exponent : exponent);
        } else {
            decimals = precision - 1 - exponent;
            snprintf(text, sizeof text, "%.*f", decimals > 0 ? decimals : 0, value);
            if (!strchr(text, '.')) strcat(text, ".0");
        }
    }
    if (size == 0) return;
    {
        size_t n = strlen(text);
        if (n > size - 1) n = size - 1;
        memcpy(out, text, n);
        out[n] = '\0';
    }
}

#endif
