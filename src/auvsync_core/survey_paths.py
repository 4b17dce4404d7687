"""Survey paths: waypoints joined by arcs, lawnmowers, quintic splines, Lissajous figures.

Each class here is a path in the sense of :mod:`auvsync_core.paths`: ``at(lam,
ops)`` returns a :class:`~auvsync_core.paths.PathPoint` (position, tangent angle,
sigma = ds/dlambda, curvature c_c, g_c = dc_c/ds, h_c = dg_c/ds), on floats or on
numpy arrays of lambda, and a lateral offset of any of them is an
:class:`~auvsync_core.paths.Offset`.  Everything is standard library; the
piecewise paths find their piece with ``ops.segment`` (``bisect`` on floats,
``numpy.searchsorted`` on arrays).

Waypoints (:class:`Waypoints`)
    Straight legs between consecutive points, each corner rounded by a
    circular arc of radius ``turn_radius`` tangent to both legs (the Dubins-like
    "fillet" construction of survey planners).  lambda is arc length.  At the
    corner P_i with turn angle theta_i (signed, |theta_i| < pi) the arc starts
    T_i = R tan(|theta_i|/2) before P_i and ends T_i after it, so a leg of
    length L between corners i and i+1 holds the radius when
    T_i + T_i+1 <= L (the first and last legs have no tangent length at their
    free end).  Before lambda = 0 and after the last point the path continues
    as the straight extension of the first and last legs.

    Continuity: position and tangent angle are continuous (C^1, G^1); the
    curvature c_c jumps between 0 and +-1/R where a leg meets an arc, so g_c
    and h_c are zero everywhere except at the joints, where they would be
    Dirac impulses.  The law sees exactly this: at a joint the yaw-rate
    reference r_d of :mod:`auvsync_core.control` jumps by s_dot/R (the
    feed-forward c_c s_dot term) and its derivative term g_c s_dot^2 is zero,
    so the yaw torque Gamma jumps once at each joint; the cross-track error
    y_e it leaves decays along the next leg (measured in the tests and in
    docs/guides/survey-paths.md).

Lawnmower (:func:`lawnmower`)
    A :class:`Waypoints` path generated from an area: ``lanes`` parallel lanes
    of ``lane_length`` along ``heading`` from the origin, ``lane_spacing``
    apart, each next lane to the left (``side = +1``) or right (``side = -1``)
    of the previous one, joined by two 90 degree arcs and a cross leg
    (so 2 R <= lane_spacing and 2 R <= lane_length are required).

Spline (:class:`Spline`)
    The interpolating quintic spline through the points, parameterised by
    chord length (lambda = cumulative distance between the points, so sigma is
    close to 1), with the natural end conditions p''' = p'''' = 0 at both ends
    (the end conditions of the quintic smoothing spline, see C. de Boor, A
    Practical Guide to Splines, 2001, ch. XIV).  A quintic with simple knots is
    C^4, so x(lambda), y(lambda) and their first four derivatives are
    continuous; c_c (2nd derivatives), g_c (3rd) and h_c (4th) are then
    continuous wherever the curve is regular (p' != 0, checked at
    construction).  Beyond the ends the path continues as the quadratic Taylor
    polynomial of the end point; with p''' = p'''' = 0 there this extension is
    C^4 too.  Each piece is a quintic Hermite segment given by p, p' and p'' at
    its ends; p' and p'' at the knots solve the banded linear system of the
    C^3 and C^4 conditions at interior knots plus the end conditions.

Lissajous (:class:`Lissajous`)
    x = x_c + A sin(a lambda + phase), y = y_c + B sin(b lambda), lambda [rad]
    and integer frequencies a, b >= 1; a = 1, b = 2, phase = 0 is the figure
    eight.  Closed with period 2 pi in lambda; sigma = |p'(lambda)| [m/rad].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .ops import SCALAR
from .paths import PathPoint, geometry_from_derivatives, poly_derivatives


def _finite(kind: str, name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{kind} path: {name} must be a finite number, got {value!r}")
    return float(value)


def _points(kind: str, points, minimum: int) -> tuple:
    if not isinstance(points, (list, tuple)):
        raise ValueError(f"{kind} path: points must be a list of [x, y] pairs, got {points!r}")
    out = []
    for i, p in enumerate(points):
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise ValueError(f"{kind} path: points[{i}] must be an [x, y] pair, got {p!r}")
        out.append((_finite(kind, f"points[{i}][0]", p[0]), _finite(kind, f"points[{i}][1]", p[1])))
    if len(out) < minimum:
        raise ValueError(f"{kind} path: points needs at least {minimum} points, got {len(out)}")
    for i in range(1, len(out)):
        if math.hypot(out[i][0] - out[i - 1][0], out[i][1] - out[i - 1][1]) <= 1e-9:
            raise ValueError(f"{kind} path: points[{i}] repeats points[{i - 1}] ({list(out[i])})")
    return tuple(out)


def points_to_text(points) -> str:
    """Points as the text the controller FMU's String parameter takes: 'x0 y0; x1 y1; ...' (exact round trip)."""
    return "; ".join(f"{float(x)!r} {float(y)!r}" for x, y in points)


def points_from_text(text: str, name: str = "path_points") -> tuple:
    """Inverse of :func:`points_to_text`; numbers are parsed with ``float`` only (never evaluated)."""
    if not isinstance(text, str):
        raise ValueError(f"{name}: must be text 'x0 y0; x1 y1; ...', got {text!r}")
    points = []
    for i, item in enumerate(p for p in text.replace(",", " ").split(";") if p.strip()):
        fields = item.split()
        if len(fields) != 2:
            raise ValueError(f"{name}: point {i} must be two numbers 'x y', got {item.strip()!r}")
        try:
            x, y = float(fields[0]), float(fields[1])
        except ValueError:
            raise ValueError(f"{name}: point {i} is not two numbers: {item.strip()!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"{name}: point {i} must be finite, got {item.strip()!r}")
        points.append((x, y))
    return tuple(points)


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


@dataclass(frozen=True)
class Waypoints:
    """Straight legs through ``points`` [m] joined by arcs of ``turn_radius`` [m] (see the module docstring)."""

    points: tuple
    turn_radius: float = 5.0

    kind = "waypoints"
    period = None
    #: the reference simulator evaluates each such path on its own (its tables differ per path)
    batchable = False
    #: c_c is piecewise constant (an integrator with error control must not step over a joint blindly)
    curvature_jumps = True

    def __post_init__(self) -> None:
        pts = _points("waypoints", self.points, 2)
        object.__setattr__(self, "points", pts)
        R = _finite("waypoints", "turn_radius", self.turn_radius)
        if R <= 0.0:
            raise ValueError(f"waypoints path: turn_radius must be > 0, got {self.turn_radius!r}")
        n_legs = len(pts) - 1
        chi = [math.atan2(pts[k + 1][1] - pts[k][1], pts[k + 1][0] - pts[k][0]) for k in range(n_legs)]
        length = [math.hypot(pts[k + 1][0] - pts[k][0], pts[k + 1][1] - pts[k][1]) for k in range(n_legs)]
        theta = [0.0] + [_wrap(chi[k] - chi[k - 1]) for k in range(1, n_legs)] + [0.0]
        for i in range(1, n_legs):
            if abs(theta[i]) > math.pi - 1e-6:
                raise ValueError(f"waypoints path: points[{i}] reverses the direction (a 180 degree turn); no arc of turn_radius can join the legs")
        tangent = [R * math.tan(0.5 * abs(t)) for t in theta]
        for k in range(n_legs):
            need = tangent[k] + tangent[k + 1]
            if need > length[k] * (1.0 + 1e-12):
                raise ValueError(
                    f"waypoints path: turn_radius = {R!r} m is too large for the leg from points[{k}] to points[{k + 1}]: "
                    f"it is {length[k]:.6g} m long and its arcs need {need:.6g} m (largest radius it holds: "
                    f"{R * length[k] / need:.6g} m)"
                )
        # segments: (start arc length, x, y, tangent angle, curvature)
        starts, xs, ys, psis, curvatures = [], [], [], [], []
        s = 0.0
        psi = chi[0]
        x, y = pts[0]
        for k in range(n_legs):
            line = length[k] - tangent[k] - tangent[k + 1]
            starts.append(s)
            xs.append(x)
            ys.append(y)
            psis.append(psi)
            curvatures.append(0.0)
            s += line
            x += line * math.cos(psi)
            y += line * math.sin(psi)
            if k + 1 < n_legs and theta[k + 1] != 0.0:
                c = math.copysign(1.0 / R, theta[k + 1])
                starts.append(s)
                xs.append(x)
                ys.append(y)
                psis.append(psi)
                curvatures.append(c)
                psi_end = psi + theta[k + 1]
                x += (math.sin(psi_end) - math.sin(psi)) / c
                y -= (math.cos(psi_end) - math.cos(psi)) / c
                s += R * abs(theta[k + 1])
                psi = psi_end
        object.__setattr__(self, "_tables", (tuple(starts), tuple(xs), tuple(ys), tuple(psis), tuple(curvatures)))
        object.__setattr__(self, "length", s)

    @property
    def legs(self) -> tuple:
        """(start, end) arc lengths of the straight pieces [m] (the first from -inf, the last to +inf)."""
        starts, _, _, _, curvatures = self._tables
        ends = list(starts[1:]) + [math.inf]
        out = [(s0, s1) for s0, s1, c in zip(starts, ends, curvatures) if c == 0.0]
        return tuple(((-math.inf if i == 0 else a), b) for i, (a, b) in enumerate(out))

    def check_offset(self, d: float) -> None:
        """A lateral offset d is a path while |d| < turn_radius on the arcs' inner side."""
        for c in self._tables[4]:
            if c != 0.0 and 1.0 - d * c <= 0.0:
                raise ValueError(
                    f"offset path: lateral offset d = {d!r} m reaches the centre of a turn of radius {self.turn_radius!r} m "
                    "(needs |d| < turn_radius)"
                )

    def at(self, lam, ops=SCALAR) -> PathPoint:
        starts, xs, ys, psis, curvatures = self._tables
        i = ops.segment(starts, lam)
        s0 = ops.take(starts, i)
        x0 = ops.take(xs, i)
        y0 = ops.take(ys, i)
        psi0 = ops.take(psis, i)
        c = ops.take(curvatures, i)
        u = lam - s0
        straight = c == 0.0
        c_safe = ops.where(straight, 1.0, c)
        psi = psi0 + c * u
        sin0, cos0 = ops.sin(psi0), ops.cos(psi0)
        x = x0 + ops.where(straight, u * cos0, (ops.sin(psi) - sin0) / c_safe)
        y = y0 + ops.where(straight, u * sin0, -(ops.cos(psi) - cos0) / c_safe)
        zero = 0.0 * lam
        return PathPoint(x, y, psi, 1.0 + zero, c + zero, zero, zero, 1.0 + zero, zero)


def lawnmower_points(x0: float, y0: float, heading: float, lanes: int, lane_spacing: float, lane_length: float, side: int = 1) -> tuple:
    """Corner points of a lawnmower: lane k runs along ``heading`` (k even) or against it (k odd)."""
    t = (math.cos(heading), math.sin(heading))
    n = (-side * t[1], side * t[0])
    points = []
    for k in range(lanes):
        a = (x0 + k * lane_spacing * n[0], y0 + k * lane_spacing * n[1])
        b = (a[0] + lane_length * t[0], a[1] + lane_length * t[1])
        points += [a, b] if k % 2 == 0 else [b, a]
    return tuple(points)


def lawnmower(x0: float = 0.0, y0: float = 0.0, heading: float = 0.0, lanes: int = 4, lane_spacing: float = 20.0,
              lane_length: float = 100.0, turn_radius: float = 5.0, side: int = 1) -> Waypoints:
    """The :class:`Waypoints` path that sweeps an area lane by lane (see the module docstring)."""
    for name, value in (("x0", x0), ("y0", y0), ("heading", heading), ("lane_spacing", lane_spacing), ("lane_length", lane_length),
                        ("turn_radius", turn_radius)):
        _finite("lawnmower", name, value)
    if isinstance(lanes, bool) or not isinstance(lanes, int) or lanes < 1:
        raise ValueError(f"lawnmower path: lanes must be an integer >= 1, got {lanes!r}")
    if side not in (1, -1):
        raise ValueError(f"lawnmower path: side must be 1 (next lane to the left) or -1 (to the right), got {side!r}")
    for name, value in (("lane_spacing", lane_spacing), ("lane_length", lane_length), ("turn_radius", turn_radius)):
        if not value > 0.0:
            raise ValueError(f"lawnmower path: {name} must be > 0, got {value!r}")
    if lanes > 1 and 2.0 * turn_radius > lane_spacing:
        raise ValueError(f"lawnmower path: turn_radius = {turn_radius!r} m needs lane_spacing >= 2 turn_radius = {2 * turn_radius!r} m "
                         f"(got lane_spacing = {lane_spacing!r} m)")
    if lanes > 2 and 2.0 * turn_radius > lane_length:
        raise ValueError(f"lawnmower path: turn_radius = {turn_radius!r} m needs lane_length >= 2 turn_radius = {2 * turn_radius!r} m "
                         f"(got lane_length = {lane_length!r} m)")
    return Waypoints(lawnmower_points(x0, y0, heading, lanes, lane_spacing, lane_length, side), turn_radius)


def _solve_banded(rows, rhs, band: int) -> list:
    """Solve A z = rhs by Gaussian elimination with partial pivoting; A as sparse rows {column: value}, |i - j| <= band.

    Row exchanges within the band make the fill-in reach at most 2 band right of the diagonal,
    so the cost is O(n band^2).
    """
    n = len(rhs)
    a = [dict(r) for r in rows]
    b = list(rhs)
    for k in range(n):
        last = min(n, k + band + 1)
        p = max(range(k, last), key=lambda i: abs(a[i].get(k, 0.0)))
        pivot = a[p].get(k, 0.0)
        if abs(pivot) < 1e-300:
            raise ValueError("spline path: the interpolation system is singular (points too few or degenerate)")
        if p != k:
            a[k], a[p] = a[p], a[k]
            b[k], b[p] = b[p], b[k]
        row_k = a[k]
        for i in range(k + 1, last):
            f = a[i].get(k, 0.0) / pivot
            if f != 0.0:
                row_i = a[i]
                for j, value in row_k.items():
                    if j >= k:
                        row_i[j] = row_i.get(j, 0.0) - f * value
                b[i] -= f * b[k]
    z = [0.0] * n
    for k in range(n - 1, -1, -1):
        row = a[k]
        acc = b[k] - sum(value * z[j] for j, value in row.items() if j > k)
        z[k] = acc / row[k]
    return z


def _hermite5(p0, p1, d0, e0, d1, e1, h):
    """Coefficients c0..c5 (in u = lambda - lambda_i) of the quintic with value, slope and 2nd derivative at both ends."""
    A = p1 - p0 - d0 * h - 0.5 * e0 * h * h
    B = d1 - d0 - e0 * h
    C = e1 - e0
    return (
        p0,
        d0,
        0.5 * e0,
        (10.0 * A - 4.0 * B * h + 0.5 * C * h * h) / h ** 3,
        (-15.0 * A + 7.0 * B * h - C * h * h) / h ** 4,
        (6.0 * A - 3.0 * B * h + 0.5 * C * h * h) / h ** 5,
    )


def _third_fourth(c, u):
    return 6.0 * c[3] + 24.0 * c[4] * u + 60.0 * c[5] * u * u, 24.0 * c[4] + 120.0 * c[5] * u


def _quintic_axis(knots, values) -> list:
    """Per-segment coefficients of the natural C^4 quintic spline of one coordinate.

    Unknowns z = (D_0, E_0, D_1, E_1, ...), the slope and second derivative at each knot.
    Equations: p''' = p'''' = 0 at both ends and continuity of p''' and p'''' at every
    interior knot.  Each equation is affine in the unknowns of at most three neighbouring
    knots; its coefficients are read off by evaluating it at local unit vectors.
    """
    n = len(knots)
    h = [knots[i + 1] - knots[i] for i in range(n - 1)]

    def segment(i, z):
        return _hermite5(values[i], values[i + 1], z[2 * i], z[2 * i + 1], z[2 * i + 2], z[2 * i + 3], h[i])

    def equations(i, z):  # the two equations that belong to knot i
        if i == 0:
            return _third_fourth(segment(0, z), 0.0)
        if i == n - 1:
            return _third_fourth(segment(n - 2, z), h[n - 2])
        left = _third_fourth(segment(i - 1, z), h[i - 1])
        right = _third_fourth(segment(i, z), 0.0)
        return left[0] - right[0], left[1] - right[1]

    size = 2 * n
    rows, rhs = [], []
    z = [0.0] * size
    for i in range(n):
        columns = range(2 * max(i - 1, 0), 2 * min(i + 1, n - 1) + 2)
        r0 = equations(i, z)
        pair = [{}, {}]
        for j in columns:
            z[j] = 1.0
            r = equations(i, z)
            z[j] = 0.0
            for m in (0, 1):
                if r[m] != r0[m]:
                    pair[m][j] = r[m] - r0[m]
        rows += pair
        rhs += [-r0[0], -r0[1]]
    z = _solve_banded(rows, rhs, band=5)
    return [segment(i, z) for i in range(n - 1)]


@dataclass(frozen=True)
class Spline:
    """Natural quintic (C^4) interpolating spline through ``points`` [m], chord-length parameter (see the module docstring)."""

    points: tuple

    kind = "spline"
    period = None
    batchable = False

    def __post_init__(self) -> None:
        pts = _points("spline", self.points, 3)
        object.__setattr__(self, "points", pts)
        knots = [0.0]
        for i in range(1, len(pts)):
            knots.append(knots[-1] + math.hypot(pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1]))
        cx = _quintic_axis(knots, [p[0] for p in pts])
        cy = _quintic_axis(knots, [p[1] for p in pts])

        def taylor(c, u):  # quadratic Taylor polynomial of segment c at u
            p, d, e = poly_derivatives(c, u, 2)
            return (p, d, 0.5 * e, 0.0, 0.0, 0.0)

        h_last = knots[-1] - knots[-2]
        cx = [taylor(cx[0], 0.0)] + cx + [taylor(cx[-1], h_last)]
        cy = [taylor(cy[0], 0.0)] + cy + [taylor(cy[-1], h_last)]
        starts = tuple([knots[0]] + knots)
        # columns: coefficient k of every segment (so ops.take picks one per lambda)
        object.__setattr__(self, "_tables", (starts, tuple(zip(*cx)), tuple(zip(*cy))))
        object.__setattr__(self, "knots", tuple(knots))
        object.__setattr__(self, "length_parameter", knots[-1])
        _check_regular(self, knots[0], knots[-1], 40 * (len(pts) - 1), "spline")

    def check_offset(self, d: float) -> None:
        _check_offset(self, d, self.knots[0], self.knots[-1], 40 * (len(self.points) - 1))

    def velocity(self, lam: float) -> tuple:
        """(x', y') at lambda (floats)."""
        starts, cx, cy = self._tables
        i = SCALAR.segment(starts, lam)
        u = lam - starts[i]
        return poly_derivatives([c[i] for c in cx], u, 1)[1], poly_derivatives([c[i] for c in cy], u, 1)[1]

    def at(self, lam, ops=SCALAR) -> PathPoint:
        starts, cx, cy = self._tables
        i = ops.segment(starts, lam)
        u = lam - ops.take(starts, i)
        xd = poly_derivatives([ops.take(col, i) for col in cx], u, 4)
        yd = poly_derivatives([ops.take(col, i) for col in cy], u, 4)
        return geometry_from_derivatives(xd, yd, ops)


@dataclass(frozen=True)
class Lissajous:
    """x = x_c + A sin(a lambda + phase), y = y_c + B sin(b lambda); lambda [rad], period 2 pi (see the module docstring)."""

    x_c: float = 0.0
    y_c: float = 0.0
    A: float = 40.0
    B: float = 20.0
    a: int = 1
    b: int = 2
    phase: float = 0.0

    kind = "lissajous"
    period = 2.0 * math.pi

    def __post_init__(self) -> None:
        for name in ("x_c", "y_c", "A", "B", "phase"):
            _finite("lissajous", name, getattr(self, name))
        for name in ("A", "B"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"lissajous path: {name} must be > 0, got {getattr(self, name)!r}")
        for name in ("a", "b"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"lissajous path: {name} must be an integer >= 1 (a closed figure), got {value!r}")
        _check_regular(self, 0.0, 2.0 * math.pi, 400 * max(self.a, self.b), "lissajous")

    def check_offset(self, d: float) -> None:
        _check_offset(self, d, 0.0, 2.0 * math.pi, 400 * max(self.a, self.b))

    def velocity(self, lam: float) -> tuple:
        """(x', y') at lambda (floats) [m/rad]."""
        return self.a * self.A * math.cos(self.a * lam + self.phase), self.b * self.B * math.cos(self.b * lam)

    def at(self, lam, ops=SCALAR) -> PathPoint:
        wa, wb = self.a, self.b
        ta = wa * lam + self.phase
        tb = wb * lam
        sa, ca = self.A * ops.sin(ta), self.A * ops.cos(ta)
        sb, cb = self.B * ops.sin(tb), self.B * ops.cos(tb)
        xd = (self.x_c + sa, wa * ca, -wa * wa * sa, -wa ** 3 * ca, wa ** 4 * sa)
        yd = (self.y_c + sb, wb * cb, -wb * wb * sb, -wb ** 3 * cb, wb ** 4 * sb)
        return geometry_from_derivatives(xd, yd, ops)


def _samples(lo: float, hi: float, n: int):
    return [lo + (hi - lo) * k / n for k in range(n + 1)]


def _check_regular(path, lo: float, hi: float, n: int, kind: str) -> None:
    """Refuse a curve whose velocity p'(lambda) vanishes (a cusp: no tangent, infinite curvature) on a sampled grid."""
    scale = max(math.hypot(*path.velocity(lo)), 1e-300)
    for lam in _samples(lo, hi, n):
        if math.hypot(*path.velocity(lam)) <= 1e-6 * scale:
            raise ValueError(f"{kind} path: the curve has a cusp (p'(lambda) = 0) near lambda = {lam:.6g}; the law needs a regular path")


def _check_offset(path, d: float, lo: float, hi: float, n: int) -> None:
    worst = max(d * path.at(lam).c_c for lam in _samples(lo, hi, n))
    if worst >= 1.0:
        raise ValueError(f"offset path: lateral offset d = {d!r} m crosses the {path.kind}'s centre of curvature "
                         f"(largest d c_c = {worst:.3g} on a sampled lambda grid; needs < 1)")
