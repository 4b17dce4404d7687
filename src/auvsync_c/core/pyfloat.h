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

/* The p significant digits of |x| as an integer M of p digits and the exponent e10 of its last digit,
 * |x| ~ M 10^e10, when some p digits read back to x: the correctly rounded M from printf first, then M + 1
 * and M - 1.  (The correctly rounded M is the closest; where the gap below x differs from the gap above,
 * as next to a power of two, it can miss the reading interval while its neighbour on the other side of x
 * lies in it: repr(-5.986310706507379e+51) has 16 digits, the correctly rounded 16 digits read back wrong.) */
static inline int py_digits_of(double ax, int p, unsigned long long *M, int *e10) {
    static const int delta[3] = {0, 1, -1};
    char buf[48];
    unsigned long long m0 = 0, top = 1;
    const char *c;
    int k, e;
    snprintf(buf, sizeof buf, "%.*e", p - 1, ax);
    for (c = buf; *c != 'e'; c++) {
        if (*c != '.') m0 = m0 * 10u + (unsigned long long)(*c - '0');
    }
    e = atoi(c + 1) - (p - 1);
    for (k = 1; k < p; k++) top *= 10u;
    for (k = 0; k < 3; k++) {
        unsigned long long m = delta[k] < 0 ? m0 - 1u : m0 + (unsigned long long)delta[k];
        if (m < top || m >= top * 10u) continue; /* a carry or a borrow: another number of digits */
        snprintf(buf, sizeof buf, "%llue%d", m, e);
        if (strtod(buf, NULL) == ax) {
            *M = m;
            *e10 = e;
            return 1;
        }
    }
    return 0;
}

/* repr(value) of a Python float into out (32 bytes hold every repr): the shortest digits that read back
 * (Python's dtoa mode 0), fixed notation when the decimal point is within [-4, 16] places of the first
 * digit ("0.0001", "1e-05", "1000000000000000.0", "1e+16"), always with a ".0" or more in fixed notation. */
static inline void py_repr(double value, char *out, size_t size) {
    char digits[24], text[64];
    size_t pos = 0;
    unsigned long long M = 0;
    int p, e10 = 0, n, k, decpt;
    if (isnan(value)) {
        strcpy(text, "nan");
    } else if (isinf(value)) {
        strcpy(text, value > 0 ? "inf" : "-inf");
    } else if (value == 0.0) {
        strcpy(text, signbit(value) ? "-0.0" : "0.0");
    } else {
        for (p = 1; p < 17 && !py_digits_of(fabs(value), p, &M, &e10); p++) {
        }
        if (p == 17) py_digits_of(fabs(value), 17, &M, &e10); /* 17 digits always read back */
        snprintf(digits, sizeof digits, "%llu", M);
        n = (int)strlen(digits);
        while (n > 1 && digits[n - 1] == '0') { /* (a shortest string ends in no zero; kept safe) */
            digits[--n] = '\0';
            e10++;
        }
        decpt = e10 + n; /* |value| = 0.d1d2... x 10^decpt */
        if (signbit(value)) text[pos++] = '-';
        if (decpt <= -4 || decpt > 16) {
            text[pos++] = digits[0];
            if (n > 1) {
                text[pos++] = '.';
                for (k = 1; k < n; k++) text[pos++] = digits[k];
            }
            snprintf(text + pos, sizeof text - pos, "e%c%02d", decpt - 1 < 0 ? '-' : '+', decpt - 1 < 0 ? 1 - decpt : decpt - 1);
        } else {
            if (decpt <= 0) {
                text[pos++] = '0';
                text[pos++] = '.';
                for (k = 0; k < -decpt; k++) text[pos++] = '0';
                for (k = 0; k < n; k++) text[pos++] = digits[k];
            } else {
                for (k = 0; k < decpt; k++) text[pos++] = k < n ? digits[k] : '0';
                text[pos++] = '.';
                if (n > decpt) {
                    for (k = decpt; k < n; k++) text[pos++] = digits[k];
                } else {
                    text[pos++] = '0';
                }
            }
            text[pos] = '\0';
        }
    }
    if (size == 0) return;
    {
        size_t len = strlen(text);
        if (len > size - 1) len = size - 1;
        memcpy(out, text, len);
        out[len] = '\0';
    }
}

#endif
