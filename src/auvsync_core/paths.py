"""Planar paths for path following: geometry at a path parameter.

A path is a curve p(lambda) in the inertial plane.  ``lambda`` is the
parameter the controller integrates; it is the arc length for lines and
circles but not for the polynomial of the paper's Case 2 or for offset
curves.  At a parameter value every path returns a :class:`PathPoint`:

* ``x``, ``y``      position of the point P on the path [m];
* ``psi_F``         tangent angle of the Serret-Frenet frame {F} [rad];
* ``sigma``         ds/dlambda, the arc-length rate of the parameter [m per
                    unit of lambda] (1 for arc-length parameterised paths);
* ``c_c``           signed curvature [1/m], positive when the path turns
                    counter-clockwise (to the left of its direction);
* ``g_c``           dc_c/ds [1/m^2], the paper's g_c;
* ``h_c``           d^2 c_c/ds^2 [1/m^3] (needed for the derivative of the
                    yaw-rate reference);
* ``ratio``         ds/dxi, the path's arc length per arc length xi of its
                    base curve (1 unless the path is a lateral offset; the
                    synchronisation acts on xi, see :mod:`auvsync_core.consensus`);
* ``ratio_rate``    d(ratio)/dxi [1/m].

{F} has its first axis along the tangent and its second axis 90 degrees to
the left (the normal N), so a point p + y_e N lies at cross-track y_e > 0 on
the left of the path.  Curvature and its derivatives are taken with respect
to the path's own arc length s; the virtual target moves by
lambda' = s' / sigma.

A lateral (parallel) offset d of any path is again a path: p + d N, with
sigma_d = sigma (1 - d c_c), c_d = c_c / (1 - d c_c),
g_d = g_c / (1 - d c_c)^3 and h_d = h_c / (1 - d c_c)^4 + 3 d g_c^2 / (1 - d c_c)^5.

Closed paths report a ``period`` in lambda; the parameter itself is never
wrapped, so the tangent angle stays continuous over any number of laps (the
frame does not flip) and a virtual target's coordinate keeps increasing.

All geometry is written with the operations of :mod:`auvsync_core.ops`, so it
evaluates on floats (inside the FMUs) or on numpy arrays of parameters and
path coordinates (in the fleet reference simulator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .ops import SCALAR


class PathPoint(NamedTuple):
    """Geometry of a path at one parameter value (see the module docstring)."""

    x: float
    y: float
    psi_F: float
    sigma: float
    c_c: float
    g_c: float
    h_c: float
    ratio: float
    ratio_rate: float


def _check_finite(kind: str, **values: float) -> None:
    for name, value in values.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise ValueError(f"{kind} path: {name} must be a finite number, got {value!r}")


@dataclass(frozen=True)
class Line:
    """Straight line through (x0, y0) [m] with direction chi [rad]; lambda is arc length [m]."""

    x0: float = 0.0
    y0: float = 0.0
    chi: float = 0.0

    kind = "line"
    period = None

    def __post_init__(self) -> None:
        _check_finite("line", x0=self.x0, y0=self.y0, chi=self.chi)

    def at(self, lam, ops=SCALAR) -> PathPoint:
        c = ops.cos(self.chi)
        s = ops.sin(self.chi)
        zero = 0.0 * lam
        return PathPoint(self.x0 + lam * c, self.y0 + lam * s, self.chi + zero, 1.0 + zero, zero, zero, zero, 1.0 + zero, zero)


@dataclass(frozen=True)
class Circle:
    """Circle of centre (x_c, y_c) [m] and radius R [m].

    ``direction`` is +1 for counter-clockwise travel and -1 for clockwise;
    ``theta0`` [rad] is the polar angle (about the centre) of the point at
    lambda = 0.  lambda is arc length [m].
    """

    x_c: float = 0.0
    y_c: float = 0.0
    R: float = 10.0
    direction: int = 1
    theta0: float = 0.0

    kind = "circle"

    def __post_init__(self) -> None:
        _check_finite("circle", x_c=self.x_c, y_c=self.y_c, R=self.R, theta0=self.theta0)
        if self.R <= 0.0:
            raise ValueError(f"circle path: R must be > 0, got {self.R!r}")
        if self.direction not in (1, -1):
            raise ValueError(f"circle path: direction must be 1 (counter-clockwise) or -1 (clockwise), got {self.direction!r}")

    @property
    def period(self) -> float:
        return 2.0 * math.pi * self.R

    def at(self, lam, ops=SCALAR) -> PathPoint:
        theta = self.theta0 + self.direction * lam / self.R
        zero = 0.0 * lam
        return PathPoint(
            self.x_c + self.R * ops.cos(theta),
            self.y_c + self.R * ops.sin(theta),
            theta + self.direction * 0.5 * math.pi,
            1.0 + zero,
            self.direction / self.R + zero,
            zero,
            zero,
            1.0 + zero,
            zero,
        )


def _poly_derivatives(coefficients, lam, order: int):
    """Values of a polynomial sum_i a_i lam^i and of its first ``order`` derivatives (Horner)."""
    values = []
    coeffs = list(coefficients)
    for _ in range(order + 1):
        acc = 0.0 * lam
        for a in reversed(coeffs):
            acc = acc * lam + a
        values.append(acc)
        coeffs = [i * a for i, a in enumerate(coeffs)][1:] or [0.0]
    return values


@dataclass(frozen=True)
class Polynomial:
    """x(lambda) = sum_i a_i lambda^(i-1), y(lambda) = sum_i b_i lambda^(i-1): the paper's Case 2.

    ``a`` and ``b`` list the coefficients from the constant term up, as the
    paper's A and B vectors do.  lambda is a dimensionless parameter, not arc
    length: sigma = |p'(lambda)|.  The curve must be regular (p' != 0) where
    it is used.
    """

    a: tuple = (0.0, 0.87, -0.02, 1e-5, 1.5e-6)
    b: tuple = (0.0, 0.5, -5e-4, 1e-5, 1e-7)

    kind = "polynomial"
    period = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", tuple(self.a))
        object.__setattr__(self, "b", tuple(self.b))
        if not self.a or not self.b:
            raise ValueError("polynomial path: a and b need at least one coefficient each")
        _check_finite("polynomial", **{f"a[{i}]": v for i, v in enumerate(self.a)}, **{f"b[{i}]": v for i, v in enumerate(self.b)})
        if all(v == 0.0 for v in self.a[1:]) and all(v == 0.0 for v in self.b[1:]):
            raise ValueError("polynomial path: a and b are constant, the curve is a single point")

    def at(self, lam, ops=SCALAR) -> PathPoint:
        return geometry_from_derivatives(_poly_derivatives(self.a, lam, 4), _poly_derivatives(self.b, lam, 4), ops)


def geometry_from_derivatives(xd, yd, ops=SCALAR) -> PathPoint:
    """Geometry of a regular curve from x(lambda), y(lambda) and their first four lambda-derivatives.

    ``xd`` and ``yd`` are (x, x', x'', x''', x''''); sigma = |p'|, c_c = (x' y'' - y' x'') / sigma^3
    and g_c, h_c its first two arc-length derivatives.
    """
    x0, x1, x2, x3, x4 = xd
    y0, y1, y2, y3, y4 = yd
    sigma2 = x1 * x1 + y1 * y1
    sigma = ops.sqrt(sigma2)
    # Curvature numerator N = x' y'' - y' x'' and its lambda-derivatives;
    # P = x' x'' + y' y'' = sigma sigma'.
    N = x1 * y2 - y1 * x2
    N1 = x1 * y3 - y1 * x3
    N2 = x1 * y4 - y1 * x4 + x2 * y3 - y2 * x3
    P = x1 * x2 + y1 * y2
    P1 = x2 * x2 + y2 * y2 + x1 * x3 + y1 * y3
    s3 = sigma2 * sigma
    s5 = s3 * sigma2
    s7 = s5 * sigma2
    c_c = N / s3
    dc_dlam = N1 / s3 - 3.0 * N * P / s5
    d2c_dlam2 = N2 / s3 - 6.0 * N1 * P / s5 - 3.0 * N * P1 / s5 + 15.0 * N * P * P / s7
    g_c = dc_dlam / sigma
    # d/ds (dc/dlam / sigma) = (d2c/dlam2 / sigma - dc/dlam sigma' / sigma^2) / sigma
    h_c = (d2c_dlam2 - dc_dlam * P / sigma2) / sigma2
    zero = 0.0 * sigma
    return PathPoint(x0, y0, ops.atan2(y1, x1), sigma, c_c, g_c, h_c, 1.0 + zero, zero)


#: public name of the polynomial evaluator (value and derivatives), for other path families
poly_derivatives = _poly_derivatives


@dataclass(frozen=True)
class Offset:
    """The base path shifted laterally by d [m] (d > 0: to the left of its direction).

    Shares the base path's parameter lambda, so vehicles on parallel offsets
    of one curve are abreast of each other at equal lambda.  Valid while
    1 - d c_c > 0 (inside the base curve's radius of curvature).
    """

    base: object
    d: float = 0.0

    kind = "offset"

    def __post_init__(self) -> None:
        _check_finite("offset", d=self.d)
        if isinstance(self.base, Circle) and self.d * self.base.direction >= self.base.R:
            raise ValueError(
                f"offset path: lateral offset d = {self.d!r} m puts the curve through or past the circle's centre (R = {self.base.R!r} m)"
            )
        check = getattr(self.base, "check_offset", None)  # survey paths know where their offsets stop being curves
        if check is not None:
            check(self.d)

    @property
    def period(self):
        return self.base.period

    def at(self, lam, ops=SCALAR) -> PathPoint:
        b = self.base.at(lam, ops)
        d = self.d
        k = 1.0 - d * b.c_c
        k2 = k * k
        return PathPoint(
            b.x - d * ops.sin(b.psi_F),
            b.y + d * ops.cos(b.psi_F),
            b.psi_F,
            b.sigma * k,
            b.c_c / k,
            b.g_c / (k2 * k),
            b.h_c / (k2 * k2) + 3.0 * d * b.g_c * b.g_c / (k2 * k2 * k),
            k * b.ratio,
            -d * b.g_c * b.ratio * b.ratio + k * b.ratio_rate,
        )


def frenet_errors(x, y, point: PathPoint, ops=SCALAR):
    """Position of (x, y) in the Serret-Frenet frame at ``point``: (s_e, y_e) [m]."""
    dx = x - point.x
    dy = y - point.y
    c = ops.cos(point.psi_F)
    s = ops.sin(point.psi_F)
    return dx * c + dy * s, -dx * s + dy * c


def wrap_angle(angle, ops=SCALAR):
    """Smallest signed angle equal to ``angle`` modulo 2 pi, in [-pi, pi] [rad]."""
    return ops.atan2(ops.sin(angle), ops.cos(angle))
