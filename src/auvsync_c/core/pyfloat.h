/* Python's float semantics where the C twin must print or compare as CPython 3.11 does: repr() of a float
 * (the shortest string that reads back to the same double, in CPython's layout) and max()/min() of two. */
#ifndef AUVSYNC_PYFLOAT_H
#define AUVSYNC_PYFLOAT_H

#include <stddef.h>

/* Length of the longest repr(): "-2.2250738585072014e-308" and a terminating zero. */
#define PY_REPR_SIZE 32

/* repr(x) into out (at least PY_REPR_SIZE bytes): "0.1", "1e-05", "1e+16", "-0.0", "inf", "nan". */
void py_repr(double x, char *out);

/* max(a, b): a unless b > a; min(a, b): a unless b < a (not fmax/fmin: they differ on NaN and signed zeros). */
static inline double py_max(double a, double b) { return b > a ? b : a; }
static inline double py_min(double a, double b) { return b < a ? b : a; }

#endif
