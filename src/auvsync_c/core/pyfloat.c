/* repr() of a float as CPython 3.11 writes it (Objects/floatobject.c float_repr -> PyOS_double_to_string
 * with mode 'r' and Py_DTSF_ADD_DOT_0): the shortest decimal digits that read back to x, in fixed notation
 * when the decimal exponent of the leading digit lies in [-5, 16), otherwise as d.ddde+XX. */
#include "pyfloat.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The p significant digits M (an integer of p digits) of |x| and the exponent of the last one, x ~ M 10^e10:
 * correctly rounded by printf, then M + 1 and M - 1, the first of them that reads back to x.  (The correctly
 * rounded M is the closest; where the gap below x differs from the gap above, as at a power of two, it can
 * miss the reading interval while its neighbour on the other side of x lies in it.) */
static int digits_of(double ax, int p, uint64_t *M, int *e10) {
    static const int delta[3] = {0, 1, -1};
    char buf[48];
    uint64_t m0 = 0, top = 1;
    int k, e;
    const char *c;
    snprintf(buf, sizeof buf, "%.*e", p - 1, ax);
    for (c = buf; *c != 'e'; c++) {
        if (*c != '.') {
            m0 = m0 * 10u + (uint64_t)(*c - '0');
        }
    }
    e = atoi(c + 1) - (p - 1);
    for (k = 1; k < p; k++) {
        top *= 10u;
    }
    for (k = 0; k < 3; k++) {
        uint64_t m = delta[k] < 0 ? m0 - 1u : m0 + (uint64_t)delta[k];
        if (m < top || m >= top * 10u) { /* a carry or a borrow changes the number of digits: not a candidate */
            continue;
        }
        snprintf(buf, sizeof buf, "%llue%d", (unsigned long long)m, e);
        if (strtod(buf, NULL) == ax) {
            *M = m;
            *e10 = e;
            return 1;
        }
    }
    return 0;
}

/* The shortest digits of |x| > 0 (no dot) and decpt: |x| = 0.d1d2... x 10^decpt. */
static int shortest_digits(double ax, char *digits, int *decpt) {
    uint64_t M = 0;
    int p, e10 = 0, k;
    for (p = 1; p < 17 && !digits_of(ax, p, &M, &e10); p++) {
    }
    if (p == 17) { /* 17 digits always read back */
        digits_of(ax, 17, &M, &e10);
    }
    snprintf(digits, 24, "%llu", (unsigned long long)M);
    k = (int)strlen(digits);
    while (k > 1 && digits[k - 1] == '0') { /* (a shortest string has none but its first) */
        digits[--k] = '\0';
        e10++;
    }
    *decpt = e10 + k;
    return k;
}

void py_repr(double x, char *out) {
    char digits[24];
    int decpt, n, k, pos = 0;
    if (isnan(x)) {
        strcpy(out, "nan");
        return;
    }
    if (isinf(x)) {
        strcpy(out, x < 0 ? "-inf" : "inf");
        return;
    }
    if (x == 0.0) {
        strcpy(out, signbit(x) ? "-0.0" : "0.0");
        return;
    }
    if (signbit(x)) {
        out[pos++] = '-';
    }
    n = shortest_digits(fabs(x), digits, &decpt);
    if (decpt <= -4 || decpt > 16) { /* exponent form: d.ddd e+XX, no ".0" added */
        int exp10 = decpt - 1;
        out[pos++] = digits[0];
        if (n > 1) {
            out[pos++] = '.';
            for (k = 1; k < n; k++) {
                out[pos++] = digits[k];
            }
        }
        snprintf(out + pos, PY_REPR_SIZE - (size_t)pos, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
        return;
    }
    if (decpt <= 0) { /* 0.000ddd */
        out[pos++] = '0';
        out[pos++] = '.';
        for (k = 0; k < -decpt; k++) {
            out[pos++] = '0';
        }
        for (k = 0; k < n; k++) {
            out[pos++] = digits[k];
        }
    } else { /* ddd.ddd, or ddd000.0 */
        for (k = 0; k < decpt; k++) {
            out[pos++] = k < n ? digits[k] : '0';
        }
        out[pos++] = '.';
        if (n > decpt) {
            for (k = decpt; k < n; k++) {
                out[pos++] = digits[k];
            }
        } else {
            out[pos++] = '0';
        }
    }
    out[pos] = '\0';
}
