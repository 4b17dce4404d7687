"""The C twin of the controller's math (src/auvsync_c/core: paths, survey_paths, control) against the Python core.

The C files are compiled into a shared library with the house flags (C99, -Wall -Wextra -Werror,
-ffp-contract=off, -O2) and called through ctypes.  Both sides use only + - * / and the machine's
libm (CPython's math module calls the same glibc functions), so every comparison here is exact:
``==`` on every field, on many seeded random inputs per path type, and the same error message where
the Python refuses an input.
"""

from __future__ import annotations

import ctypes as C
import math
import random
import shutil
import subprocess
from pathlib import Path

import pytest

from auvsync_core import control as pyc
from auvsync_core import paths as pyp
from auvsync_core import survey_paths as pys
from auvsync_core.vehicle_model import REMUS100_PRESTERO2001

CORE = Path(__file__).resolve().parents[1] / "src" / "auvsync_c" / "core"
FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", "-fPIC", "-shared"]

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")

# the header-only helpers, exported for the test
_EXPORTS = r"""
#include "pyfloat.h"
double test_py_hypot(double x, double y) { return py_hypot(x, y); }
void test_py_repr(double x, char *out, size_t size) { py_repr(x, out, size); }
"""


class PathPoint(C.Structure):
    _fields_ = [(n, C.c_double) for n in pyp.PathPoint._fields]


class Line(C.Structure):
    _fields_ = [("x0", C.c_double), ("y0", C.c_double), ("chi", C.c_double)]


class Circle(C.Structure):
    _fields_ = [("x_c", C.c_double), ("y_c", C.c_double), ("R", C.c_double), ("direction", C.c_int), ("theta0", C.c_double)]


class Polynomial(C.Structure):
    _fields_ = [("a", C.c_double * 16), ("b", C.c_double * 16), ("n_a", C.c_int), ("n_b", C.c_int)]


class Waypoints(C.Structure):
    _fields_ = [("n_points", C.c_int), ("points", C.POINTER(C.c_double)), ("turn_radius", C.c_double), ("n_segments", C.c_int)] + [
        (n, C.POINTER(C.c_double)) for n in ("starts", "xs", "ys", "psis", "curvatures")
    ] + [("length", C.c_double)]


class Spline(C.Structure):
    _fields_ = [("n_points", C.c_int), ("points", C.POINTER(C.c_double)), ("n_segments", C.c_int), ("starts", C.POINTER(C.c_double)),
                ("cx", C.c_void_p), ("cy", C.c_void_p), ("knots", C.POINTER(C.c_double)), ("length_parameter", C.c_double)]


class Lissajous(C.Structure):
    _fields_ = [("x_c", C.c_double), ("y_c", C.c_double), ("A", C.c_double), ("B", C.c_double), ("a", C.c_int), ("b", C.c_int),
                ("phase", C.c_double)]


class Gains(C.Structure):
    _fields_ = [(n, C.c_double) for n in ("k0", "k1", "k2", "k3", "k4")]


VEHICLE_FIELDS = tuple(REMUS100_PRESTERO2001.coefficients())


class VehicleParameters(C.Structure):
    _fields_ = [(n, C.c_double) for n in VEHICLE_FIELDS]


class ControlOutput(C.Structure):
    _fields_ = [(n, C.c_double) for n in pyc.ControlOutput._fields]


class Guidance(C.Structure):
    _fields_ = [(n, C.c_double) for n in pyc.Guidance._fields]


class Frame(C.Structure):
    _fields_ = [(n, C.c_double) for n in ("v_t", "beta", "s_e", "y_e", "psi_e", "cos_e", "sin_e")]


MSG = 512


def _sig(lib, name, restype, *argtypes):
    f = getattr(lib, name)
    f.restype = restype
    f.argtypes = list(argtypes)
    return f


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("ccore")
    (out / "exports.c").write_text(_EXPORTS)
    so = out / "libcontroller_core.so"
    sources = [CORE / f"{n}.c" for n in ("paths", "survey_paths", "control", "vehicle_model", "current")] + [out / "exports.c"]
    subprocess.run(["cc", *FLAGS, "-I", str(CORE), "-o", str(so), *map(str, sources), "-lm"], check=True)
    lib = C.CDLL(str(so))
    P, D, I, S = C.POINTER, C.c_double, C.c_int, C.c_char_p
    _sig(lib, "test_py_hypot", D, D, D)
    _sig(lib, "test_py_repr", None, D, S, C.c_size_t)
    _sig(lib, "line_at", PathPoint, P(Line), D)
    _sig(lib, "circle_at", PathPoint, P(Circle), D)
    _sig(lib, "circle_period", D, P(Circle))
    _sig(lib, "polynomial_at", PathPoint, P(Polynomial), D)
    _sig(lib, "offset_at", PathPoint, PathPoint, D)
    for kind, struct in (("line", Line), ("circle", Circle), ("polynomial", Polynomial), ("lissajous", Lissajous)):
        _sig(lib, f"{kind}_check", I, P(struct), S, C.c_size_t)
    _sig(lib, "circle_check_offset", I, P(Circle), D, S, C.c_size_t)
    _sig(lib, "frenet_errors", None, D, D, P(PathPoint), P(D), P(D))
    _sig(lib, "wrap_angle", D, D)
    _sig(lib, "points_from_text", I, S, S, P(P(D)), P(I), S, C.c_size_t)
    _sig(lib, "free", None, C.c_void_p)
    _sig(lib, "waypoints_build", I, P(Waypoints), P(D), I, D, S, C.c_size_t)
    _sig(lib, "waypoints_free", None, P(Waypoints))
    _sig(lib, "waypoints_at", PathPoint, P(Waypoints), D)
    _sig(lib, "waypoints_check_offset", I, P(Waypoints), D, S, C.c_size_t)
    _sig(lib, "lawnmower_build", I, P(Waypoints), D, D, D, I, D, D, D, I, S, C.c_size_t)
    _sig(lib, "spline_build", I, P(Spline), P(D), I, S, C.c_size_t)
    _sig(lib, "spline_free", None, P(Spline))
    _sig(lib, "spline_at", PathPoint, P(Spline), D)
    _sig(lib, "spline_check_offset", I, P(Spline), D, S, C.c_size_t)
    _sig(lib, "lissajous_at", PathPoint, P(Lissajous), D)
    _sig(lib, "lissajous_check_offset", I, P(Lissajous), D, S, C.c_size_t)
    _sig(lib, "gains_check", I, P(Gains), S, C.c_size_t)
    _sig(lib, "vehicle_parameters_check", I, P(VehicleParameters), S, C.c_size_t)
    _sig(lib, "frame", Frame, D, D, D, D, D, P(PathPoint))
    _sig(lib, "virtual_target_speed", D, D, D, D, D, D, P(PathPoint), P(Gains))
    _sig(lib, "guidance", Guidance, D, D, D, D, D, P(PathPoint), P(VehicleParameters), P(Gains), P(Frame))
    _sig(lib, "control_law", ControlOutput, D, D, D, D, D, D, P(PathPoint), D, D, D, P(VehicleParameters), P(Gains), I, P(D), P(Frame))
    _sig(lib, "lyapunov_V2", D, P(ControlOutput), D)
    _sig(lib, "lyapunov_V2_rate", D, P(ControlOutput), D, P(Gains))
    _sig(lib, "current_estimator_rates", None, *([D] * 11), P(D))
    return lib


def same(a, b) -> bool:
    """Equal bit for bit (NaN equals NaN, -0.0 differs from 0.0)."""
    return math.copysign(1.0, a) == math.copysign(1.0, b) and (a == b or (math.isnan(a) and math.isnan(b)))


def assert_point(c_point, py_point, where):
    for name in pyp.PathPoint._fields:
        a, b = getattr(c_point, name), getattr(py_point, name)
        assert same(a, b), f"{where}: {name}: C {a!r} != Python {b!r}"


def call_check(fn, *args):
    msg = C.create_string_buffer(MSG)
    status = fn(*args, msg, MSG)
    return None if status == 0 else msg.value.decode()


def py_error(build, *args, **kwargs):
    try:
        return build(*args, **kwargs), None
    except ValueError as err:
        return None, str(err)


def lams(rng, n=60, scale=200.0):
    return [rng.uniform(-scale, scale) for _ in range(n)] + [0.0, -0.0, 1e-300, 1e6]


def c_points(points):
    flat = [v for p in points for v in p]
    return (C.c_double * max(len(flat), 1))(*flat)


# ---- Python's float arithmetic ------------------------------------------------------------------

def test_hypot_is_cpythons_bit_for_bit(lib):
    rng = random.Random(1)
    values = [(rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3)) for _ in range(20000)]
    values += [(rng.uniform(-1, 1) * 10.0 ** rng.randint(-320, 300), rng.uniform(-1, 1) * 10.0 ** rng.randint(-320, 300))
               for _ in range(20000)]
    values += [(0.0, 0.0), (-0.0, 3.0), (math.inf, math.nan), (math.nan, 1.0), (5e-324, 5e-324), (1.7e308, 1.7e308), (3.0, 4.0)]
    bad = [(x, y) for x, y in values if not same(lib.test_py_hypot(x, y), math.hypot(x, y))]
    assert not bad, f"{len(bad)} of {len(values)} differ, e.g. {bad[:3]}"
    # and libm's hypot is a different function: the mirror is needed (at least one of these differs)
    libm = C.CDLL(None)
    libm.hypot.restype = C.c_double
    libm.hypot.argtypes = [C.c_double, C.c_double]
    assert any(libm.hypot(x, y) != math.hypot(x, y) for x, y in values[:20000])


def test_repr_is_pythons(lib):
    rng = random.Random(2)
    values = [rng.uniform(-1, 1) * 10.0 ** rng.randint(-330, 308) for _ in range(5000)]
    values += [float(rng.randint(-10**17, 10**17)) for _ in range(500)] + [rng.choice([1.0, 0.1, 1e16, 1e-5, 9.5e15]) * k for k in range(-5, 6)]
    values += [0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, 1.7976931348623157e308, 123456789012345678.0, 0.0001, 0.00001]
    buf = C.create_string_buffer(64)
    for v in values:
        lib.test_py_repr(v, buf, 64)
        assert buf.value.decode() == repr(v)


# ---- paths.py -----------------------------------------------------------------------------------

def _polys(rng):
    for _ in range(20):
        n_a, n_b = rng.randint(1, 6), rng.randint(2, 6)
        a = [rng.uniform(-2, 2) * 10.0 ** -rng.randint(0, 6) for _ in range(n_a)]
        b = [rng.uniform(-2, 2) * 10.0 ** -rng.randint(0, 6) for _ in range(n_b)]
        yield pyp.Polynomial(tuple(a), tuple(b))
    yield pyp.Polynomial()


def _c_poly(p):
    return _raw_poly(p.a, p.b)


def test_line_circle_polynomial_and_their_offsets_equal_python(lib):
    rng = random.Random(3)
    cases = []
    for _ in range(20):
        line = pyp.Line(rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-7, 7))
        cl = Line(line.x0, line.y0, line.chi)
        cases.append((line, lambda lam, c=cl: lib.line_at(C.byref(c), lam)))
        circle = pyp.Circle(rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(0.5, 80), rng.choice((1, -1)), rng.uniform(-7, 7))
        cc = Circle(circle.x_c, circle.y_c, circle.R, circle.direction, circle.theta0)
        assert lib.circle_period(C.byref(cc)) == circle.period
        cases.append((circle, lambda lam, c=cc: lib.circle_at(C.byref(c), lam)))
    for poly in _polys(rng):
        cpoly = _c_poly(poly)
        cases.append((poly, lambda lam, c=cpoly: lib.polynomial_at(C.byref(c), lam)))
    count = 0
    for path, at in cases:
        for lam in lams(rng, scale=3 * (path.R if isinstance(path, pyp.Circle) else 50.0)):
            base = at(lam)
            assert_point(base, path.at(lam), f"{path} at {lam!r}")
            d = rng.uniform(-3, 3)
            if isinstance(path, pyp.Circle) and d * path.direction >= path.R:
                continue
            assert_point(lib.offset_at(base, d), pyp.Offset(path, d).at(lam), f"offset {d!r} of {path} at {lam!r}")
            count += 1
    assert count > 2000


def test_frenet_errors_and_wrap_angle_equal_python(lib):
    rng = random.Random(4)
    circle = pyp.Circle(1.0, -2.0, 30.0, -1, 0.3)
    cc = Circle(1.0, -2.0, 30.0, -1, 0.3)
    s_e, y_e = C.c_double(), C.c_double()
    for _ in range(3000):
        lam, x, y = rng.uniform(-500, 500), rng.uniform(-100, 100), rng.uniform(-100, 100)
        point = lib.circle_at(C.byref(cc), lam)
        lib.frenet_errors(x, y, C.byref(point), C.byref(s_e), C.byref(y_e))
        ps, py_ = pyp.frenet_errors(x, y, circle.at(lam))
        assert same(s_e.value, ps) and same(y_e.value, py_)
        angle = rng.uniform(-1, 1) * 10.0 ** rng.randint(-10, 8)
        assert same(lib.wrap_angle(angle), pyp.wrap_angle(angle))


def test_path_checks_give_pythons_messages(lib):
    bad_lines = [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)]
    for x0, y0, chi in bad_lines:
        _, err = py_error(pyp.Line, x0, y0, chi)
        assert call_check(lib.line_check, C.byref(Line(x0, y0, chi))) == err and err
    for args in ((0.0, 0.0, -1.0, 1, 0.0), (0.0, 0.0, 0.0, 1, 0.0), (0.0, 0.0, 2.0, 0, 0.0), (0.0, math.nan, 2.0, 1, 0.0), (0, 0, 3.0, 1, math.inf)):
        _, err = py_error(pyp.Circle, *args)
        assert call_check(lib.circle_check, C.byref(Circle(*args))) == err and err
    for d, direction in ((10.0, 1), (-10.0, -1), (12.5, 1), (math.nan, 1)):
        _, err = py_error(pyp.Offset, pyp.Circle(0.0, 0.0, 10.0, direction, 0.0), d)
        assert call_check(lib.circle_check_offset, C.byref(Circle(0.0, 0.0, 10.0, direction, 0.0)), d) == err and err
    assert call_check(lib.circle_check_offset, C.byref(Circle(0.0, 0.0, 10.0, 1, 0.0)), -10.0) is None
    for a, b in (((1.0,), (2.0,)), ((1.0, 0.0, 0.0), (2.0, 0.0)), ((1.0, math.nan), (0.0, 1.0)), ((1.0, 2.0), (0.0, math.inf, 1.0))):
        _, err = py_error(pyp.Polynomial, a, b)
        assert call_check(lib.polynomial_check, C.byref(_raw_poly(a, b))) == err
        assert err


def _raw_poly(a, b):
    cp = Polynomial(n_a=len(a), n_b=len(b))
    for i, v in enumerate(a):
        cp.a[i] = v
    for i, v in enumerate(b):
        cp.b[i] = v
    return cp


# ---- survey_paths.py ----------------------------------------------------------------------------

TEXTS = [
    "0 0; 100 0", "0 0;100 0;100 50;", " 1.5e1 , -2_000.25 ; 3 4 ", "1 2; ;; 3 4", "", ";;", "1 2 3", "1", "a b", "1 nan",
    "inf 2", "1_ 2", "1__0 2", "_1 2", "1._5 2", "1e1_0 2", ".5 5.", ". 1", "1e 2", "0x10 1", "+1 -1", "1,2;3,4", "1\t2\x0b;\x1c3 4",
    "'1' 2", "\"1' 2", "1 2; 3\n4 5", "Infinity 2", "-iNf 3", "1e400 0", "1e-400 0", "1.0.0 2",
]


def test_points_text_is_parsed_as_python_parses_it(lib):
    texts = TEXTS + [pys.points_to_text([(random.Random(k).uniform(-1e4, 1e4), random.Random(k + 1).gauss(0, 1e-3)) for _ in range(k)])
                     for k in range(1, 30)]
    xy, n = C.POINTER(C.c_double)(), C.c_int()
    for text in texts:
        msg = C.create_string_buffer(MSG)
        status = lib.points_from_text(text.encode(), b"path_points", C.byref(xy), C.byref(n), msg, MSG)
        points, err = py_error(pys.points_from_text, text)
        if err is not None:
            assert status == -1 and msg.value.decode() == err, text
            continue
        assert status == 0, (text, msg.value)
        assert [(xy[2 * i], xy[2 * i + 1]) for i in range(n.value)] == list(points), text
        lib.free(xy)
    # the one difference: Python's float() also reads non-ASCII digits; the C side reads ASCII numbers only
    msg = C.create_string_buffer(MSG)
    assert lib.points_from_text("１ 2".encode(), b"path_points", C.byref(xy), C.byref(n), msg, MSG) == -1
    assert msg.value.decode() == "path_points: point 0 is not two numbers: '１ 2'"


def _walk(rng, n):
    """Points of a random walk whose turns stay away from 180 degrees."""
    x, y, heading = rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-3, 3)
    points = [(x, y)]
    for _ in range(n - 1):
        heading += rng.uniform(-2.5, 2.5)
        step = rng.uniform(5, 60)
        x, y = x + step * math.cos(heading), y + step * math.sin(heading)
        points.append((x, y))
    return points


def _build_waypoints(lib, points, radius):
    w = Waypoints()
    err = call_check(lib.waypoints_build, C.byref(w), c_points(points), len(points), radius)
    return w, err


def test_waypoints_equal_python(lib):
    rng = random.Random(5)
    built = refused = 0
    for k in range(60):
        points = _walk(rng, rng.randint(2, 9))
        radius = rng.choice((0.5, 2.0, 5.0, 20.0))
        path, err = py_error(pys.Waypoints, points, radius)
        w, c_err = _build_waypoints(lib, points, radius)
        assert c_err == err, points
        if err:
            refused += 1
            continue
        built += 1
        try:
            starts = list(path._tables[0])
            assert w.n_segments == len(starts) and w.length == path.length
            for lam in lams(rng, 40, path.length) + starts + [s + 1e-9 for s in starts]:
                assert_point(lib.waypoints_at(C.byref(w), lam), path.at(lam), f"waypoints {k} at {lam!r}")
            for d in (rng.uniform(-radius, radius), 0.999 * radius, radius, -radius, 2.0 * radius):
                _, err = py_error(pyp.Offset, path, d)
                assert call_check(lib.waypoints_check_offset, C.byref(w), d) == err
        finally:
            lib.waypoints_free(C.byref(w))
    assert built > 20 and refused > 5


def test_waypoint_refusals_give_pythons_messages(lib):
    cases = [([(0, 0)], 5.0), ([(0, 0), (0, 0)], 5.0), ([(0, 0), (10, 0), (0, 0)], 1.0), ([(0, 0), (10, 0)], 0.0),
             ([(0, 0), (10, 0)], math.nan), ([(0, 0), (10, 0), (10, 3)], 5.0), ([(0, 0), (10, 0), (10, 1e-10)], 5.0)]
    for points, radius in cases:
        _, err = py_error(pys.Waypoints, points, radius)
        w, c_err = _build_waypoints(lib, points, radius)
        assert err and c_err == err


def test_lawnmower_equals_python(lib):
    rng = random.Random(10)
    cases = [(rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-4, 4), rng.randint(1, 7), rng.uniform(2, 30), rng.uniform(2, 120),
              rng.uniform(0.5, 12), rng.choice((1, -1))) for _ in range(40)]
    cases += [(0, 0, 0, 0, 20.0, 100.0, 5.0, 1), (0, 0, 0, 3, 20.0, 100.0, 5.0, 2), (0, 0, 0, 3, -1.0, 100.0, 5.0, 1),
              (0, 0, math.inf, 3, 20.0, 100.0, 5.0, 1), (0, 0, 0, 3, 8.0, 100.0, 5.0, 1), (0, 0, 0, 3, 20.0, 8.0, 5.0, 1)]
    built = 0
    for x0, y0, heading, lanes, spacing, length, radius, side in cases:
        path, err = py_error(pys.lawnmower, x0, y0, heading, lanes, spacing, length, radius, side)
        w = Waypoints()
        assert call_check(lib.lawnmower_build, C.byref(w), x0, y0, heading, lanes, spacing, length, radius, side) == err
        if err:
            continue
        built += 1
        try:
            assert [(w.points[2 * i], w.points[2 * i + 1]) for i in range(w.n_points)] == list(path.points)
            for lam in lams(rng, 30, path.length):
                assert_point(lib.waypoints_at(C.byref(w), lam), path.at(lam), f"lawnmower at {lam!r}")
        finally:
            lib.waypoints_free(C.byref(w))
    assert built > 10


def _build_spline(lib, points):
    sp = Spline()
    return sp, call_check(lib.spline_build, C.byref(sp), c_points(points), len(points))


def test_spline_with_its_banded_solve_equals_python(lib):
    rng = random.Random(6)
    for k in range(25):
        points = _walk(rng, rng.randint(3, 12))
        path, err = py_error(pys.Spline, points)
        sp, c_err = _build_spline(lib, points)
        assert c_err == err
        if err:
            continue
        try:
            assert [sp.knots[i] for i in range(len(points))] == list(path.knots)
            top = path.length_parameter
            for lam in lams(rng, 80, 1.2 * top) + list(path.knots):
                assert_point(lib.spline_at(C.byref(sp), lam), path.at(lam), f"spline {k} at {lam!r}")
            for d in (rng.uniform(-3, 3), 50.0, -50.0):
                _, err = py_error(pyp.Offset, path, d)
                assert call_check(lib.spline_check_offset, C.byref(sp), d) == err
        finally:
            lib.spline_free(C.byref(sp))
    for points in ([(0, 0), (1, 1)], [(0, 0), (1, 0), (1, 0)], [(0, 0), (10, 0), (10, 10), (0, 10), (0, 0), (10, 0)]):
        _, err = py_error(pys.Spline, points)
        sp, c_err = _build_spline(lib, points)
        assert c_err == err
        if c_err is None:
            lib.spline_free(C.byref(sp))


def test_lissajous_equals_python(lib):
    rng = random.Random(7)
    for _ in range(25):
        args = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(1, 60), rng.uniform(1, 60), rng.randint(1, 5), rng.randint(1, 5),
                rng.uniform(-3, 3))
        path, err = py_error(pys.Lissajous, *args)
        li = Lissajous(*args)
        assert call_check(lib.lissajous_check, C.byref(li)) == err
        if err:
            continue
        for lam in lams(rng, 60, 10.0):
            assert_point(lib.lissajous_at(C.byref(li), lam), path.at(lam), f"lissajous {args} at {lam!r}")
        for d in (rng.uniform(-2, 2), 0.9 * min(args[2], args[3]), -30.0):
            _, err = py_error(pyp.Offset, path, d)
            assert call_check(lib.lissajous_check_offset, C.byref(li), d) == err
    for args in ((0, 0, 0.0, 1.0, 1, 2, 0.0), (0, 0, 1.0, -1.0, 1, 2, 0.0), (0, 0, 1.0, 1.0, 0, 2, 0.0), (math.nan, 0, 1.0, 1.0, 1, 2, 0.0),
                 (0, 0, 10.0, 10.0, 1, 1, 0.0)):
        _, err = py_error(pys.Lissajous, *args)
        assert err and call_check(lib.lissajous_check, C.byref(Lissajous(*args))) == err


# ---- control.py ---------------------------------------------------------------------------------

def _vehicle(p):
    return VehicleParameters(*(getattr(p, n) for n in VEHICLE_FIELDS))


def _control_cases(lib, rng):
    """(python path, C at) pairs of every path type, offsets included."""
    wp_points = [(0.0, 0.0), (60.0, 0.0), (60.0, 40.0), (0.0, 80.0)]
    wp = pys.Waypoints(wp_points, 8.0)
    w, err = _build_waypoints(lib, wp_points, 8.0)
    sp_points = [(0.0, 0.0), (30.0, 10.0), (60.0, -5.0), (90.0, 20.0)]
    spline = pys.Spline(sp_points)
    s, err2 = _build_spline(lib, sp_points)
    assert err is None and err2 is None
    liss = Lissajous(0.0, 0.0, 40.0, 20.0, 1, 2, 0.0)
    circ = Circle(5.0, -3.0, 25.0, -1, 0.4)
    line = Line(1.0, 2.0, 0.7)
    poly = _c_poly(pyp.Polynomial())
    bases = [
        (pyp.Line(1.0, 2.0, 0.7), lambda lam: lib.line_at(C.byref(line), lam)),
        (pyp.Circle(5.0, -3.0, 25.0, -1, 0.4), lambda lam: lib.circle_at(C.byref(circ), lam)),
        (pyp.Polynomial(), lambda lam: lib.polynomial_at(C.byref(poly), lam)),
        (wp, lambda lam: lib.waypoints_at(C.byref(w), lam)),
        (spline, lambda lam: lib.spline_at(C.byref(s), lam)),
        (pys.Lissajous(), lambda lam: lib.lissajous_at(C.byref(liss), lam)),
    ]
    cases = []
    for path, at in bases:
        cases.append((path, at))
        d = 2.5
        cases.append((pyp.Offset(path, d), lambda lam, at=at, d=d: lib.offset_at(at(lam), d)))
    return cases, (w, s)


def test_control_law_guidance_and_rates_equal_python(lib):
    rng = random.Random(8)
    p = REMUS100_PRESTERO2001
    cp = _vehicle(p)
    cases, (w, s) = _control_cases(lib, rng)
    compared = 0
    try:
        for path, at in cases:
            for _ in range(150):
                g = pyc.Gains(*(rng.uniform(0.1, 3.0) for _ in range(5)))
                cg = Gains(g.k0, g.k1, g.k2, g.k3, g.k4)
                lam = rng.uniform(-5, 120) if path.kind not in ("lissajous",) and getattr(path, "base", None) is None else rng.uniform(-3, 9)
                point = path.at(lam)
                c_point = at(lam)
                assert_point(c_point, point, f"{path.kind} at {lam}")
                x, y = point.x + rng.gauss(0, 5), point.y + rng.gauss(0, 5)
                psi = rng.uniform(-10, 10)
                u, v, r = rng.uniform(0.2, 2.5), rng.gauss(0, 0.2), rng.gauss(0, 0.3)
                u_d, u_d_dot, u_d_ddot = rng.uniform(0.5, 2.0), rng.gauss(0, 0.1), rng.gauss(0, 0.01)
                total = rng.random() < 0.5
                current = (rng.gauss(0, 0.3), rng.gauss(0, 0.3)) if rng.random() < 0.6 else None
                c_current = (C.c_double * 2)(*current) if current else None
                ref = pyc.control_law(x, y, psi, u, v, r, point, u_d, u_d_dot, u_d_ddot, p, g, track_total_speed=total, current=current)
                out = lib.control_law(x, y, psi, u, v, r, C.byref(c_point), u_d, u_d_dot, u_d_ddot, C.byref(cp), C.byref(cg), int(total),
                                      c_current, None)
                for name in pyc.ControlOutput._fields:
                    assert same(getattr(out, name), getattr(ref, name)), f"{path.kind}: {name}: {getattr(out, name)!r} != {getattr(ref, name)!r}"
                fr = lib.frame(x, y, psi, u, v, C.byref(c_point))
                assert all(same(a, b) for a, b in zip((getattr(fr, n) for n, _ in Frame._fields_), pyc.frame(x, y, psi, u, v, point)))
                gd = lib.guidance(x, y, psi, u, v, C.byref(c_point), C.byref(cp), C.byref(cg), C.byref(fr))
                py_gd = pyc.guidance(x, y, psi, u, v, point, p, g)
                assert all(same(getattr(gd, n), getattr(py_gd, n)) for n in pyc.Guidance._fields)
                assert same(lib.virtual_target_speed(x, y, psi, u, v, C.byref(c_point), C.byref(cg)),
                            pyc.virtual_target_speed(x, y, psi, u, v, point, g))
                # the frame handed over gives the same law as the frame evaluated inside
                again = lib.control_law(x, y, psi, u, v, r, C.byref(c_point), u_d, u_d_dot, u_d_ddot, C.byref(cp), C.byref(cg), int(total),
                                        c_current, C.byref(fr))
                assert bytes(again) == bytes(out)
                assert same(lib.lyapunov_V2(C.byref(out), r), pyc.lyapunov_V2(ref, r))
                assert same(lib.lyapunov_V2_rate(C.byref(out), r, C.byref(cg)), pyc.lyapunov_V2_rate(ref, r, g))
                compared += 1
    finally:
        lib.waypoints_free(C.byref(w))
        lib.spline_free(C.byref(s))
    assert compared == 150 * 12


def test_current_estimator_rates_equal_python(lib):
    rng = random.Random(9)
    rates = (C.c_double * 4)()
    for _ in range(3000):
        args = [rng.gauss(0, 50), rng.gauss(0, 50), rng.uniform(-10, 10), rng.gauss(1, 0.5), rng.gauss(0, 0.2), rng.gauss(0, 50),
                rng.gauss(0, 50), rng.gauss(0, 0.3), rng.gauss(0, 0.3), rng.uniform(0.01, 2), rng.uniform(0.001, 1)]
        lib.current_estimator_rates(*args, rates)
        assert all(same(a, b) for a, b in zip(rates, pyc.current_estimator_rates(*args)))


def test_gain_and_vehicle_checks_give_pythons_messages(lib):
    for values in ((0.0, 1, 1, 1, 1), (1, 1, -2.0, 1, 1), (1, 1, 1, math.inf, 1), (1, 1, 1, 1, math.nan), (1.0, 1.0, 1.0, 1.0, 1.0)):
        _, err = py_error(pyc.Gains, *values)
        assert call_check(lib.gains_check, C.byref(Gains(*values))) == err
    base = REMUS100_PRESTERO2001.coefficients()
    for change in ({}, {"m": 0.0}, {"I_z": -1.0}, {"length": 0.0}, {"X_udot": 40.0}, {"N_rdot": 5.0}, {"Y_ur": -100.0}, {"N_ur": math.nan},
                   {"Y_vdot": 31.0}):
        values = dict(base, **change)
        _, err = py_error(pyc.VehicleParameters, name="x", **values)
        assert call_check(lib.vehicle_parameters_check, C.byref(VehicleParameters(*(values[n] for n in VEHICLE_FIELDS)))) == err
