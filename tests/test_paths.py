"""Path geometry against finite differences of the positions themselves."""

import math

import numpy as np
import pytest

from auvsync_core.paths import Circle, Line, Offset, Polynomial, frenet_errors, wrap_angle

CASE2 = Polynomial((0.0, 0.87, -0.02, 1e-5, 1.5e-6), (0.0, 0.5, -5e-4, 1e-5, 1e-7))
PATHS = {
    "line": Line(1.0, -2.0, 0.3),
    "circle_ccw": Circle(0.0, 10.0, 10.0, 1, -math.pi / 2),
    "circle_cw": Circle(3.0, -1.0, 7.0, -1, 0.4),
    "polynomial": CASE2,
    "poly_offset_left": Offset(CASE2, 4.0),
    "poly_offset_right": Offset(CASE2, -5.0),
    "circle_offset": Offset(Circle(0.0, 10.0, 20.0, 1, -math.pi / 2), 5.0),
}


def numeric_geometry(path, lam, h=1e-3):
    """sigma, tangent angle, curvature and its arc-length derivatives from positions only."""
    def pos(l):
        p = path.at(l)
        return np.array([p.x, p.y])

    d1 = (pos(lam + h) - pos(lam - h)) / (2 * h)
    d2 = (pos(lam + h) - 2 * pos(lam) + pos(lam - h)) / h**2
    sigma = np.hypot(*d1)
    curv = (d1[0] * d2[1] - d1[1] * d2[0]) / sigma**3
    return sigma, math.atan2(d1[1], d1[0]), curv


@pytest.mark.parametrize("name", list(PATHS))
@pytest.mark.parametrize("lam", [2.0, 17.0, 45.0, 80.0])
def test_geometry_matches_positions(name, lam):
    path = PATHS[name]
    p = path.at(lam)
    sigma, angle, curv = numeric_geometry(path, lam)
    assert p.sigma == pytest.approx(sigma, rel=1e-6)
    assert wrap_angle(p.psi_F - angle) == pytest.approx(0.0, abs=1e-7)
    assert p.c_c == pytest.approx(curv, rel=1e-4, abs=1e-7)
    # g_c = dc/ds and h_c = d^2c/ds^2 from the curvature at neighbouring points
    h = 1e-3
    pp, pm = path.at(lam + h), path.at(lam - h)
    g_num = (pp.c_c - pm.c_c) / (2 * h) / p.sigma
    assert p.g_c == pytest.approx(g_num, rel=1e-5, abs=1e-9)
    h_num = (pp.g_c - pm.g_c) / (2 * h) / p.sigma
    assert p.h_c == pytest.approx(h_num, rel=1e-4, abs=1e-9)


def test_polynomial_is_not_arc_length_parameterised():
    # the Case 2 curve's parameter runs at |p'(lambda)| metres per unit: 1.003 at 0, ~0.5 at 20
    assert CASE2.at(0.0).sigma == pytest.approx(math.hypot(0.87, 0.5))
    assert CASE2.at(20.0).sigma < 0.6


@pytest.mark.golden
def test_circle_directions_and_closure():
    ccw, cw = Circle(0, 0, 5.0, 1, 0.0), Circle(0, 0, 5.0, -1, 0.0)
    assert ccw.at(0.0).psi_F == pytest.approx(math.pi / 2)
    assert cw.at(0.0).psi_F == pytest.approx(-math.pi / 2)
    assert ccw.at(1.0).c_c == pytest.approx(0.2) and cw.at(1.0).c_c == pytest.approx(-0.2)
    # one lap later the position repeats and the tangent angle has grown by exactly 2 pi: no flip
    for c in (ccw, cw):
        a, b = c.at(1.3), c.at(1.3 + c.period)
        assert (a.x, a.y) == pytest.approx((b.x, b.y), abs=1e-12)
        assert b.psi_F - a.psi_F == pytest.approx(2 * math.pi * c.direction)


@pytest.mark.golden
def test_offset_is_parallel_at_distance():
    off = PATHS["poly_offset_left"]
    for lam in (5.0, 30.0, 70.0):
        b, o = CASE2.at(lam), off.at(lam)
        s_e, y_e = frenet_errors(o.x, o.y, b)
        assert (s_e, y_e) == pytest.approx((0.0, 4.0), abs=1e-12)
    # an offset circle is the concentric circle of radius R - d
    c = PATHS["circle_offset"].at(3.0)
    assert c.c_c == pytest.approx(1 / 15.0)
    assert math.hypot(c.x, c.y - 10.0) == pytest.approx(15.0)


@pytest.mark.parametrize("bad, match", [
    (lambda: Circle(R=-1.0), "R must be > 0"),
    (lambda: Circle(direction=2), "direction"),
    (lambda: Offset(Circle(R=5.0), 5.0), "centre"),
    (lambda: Line(chi=float("nan")), "chi must be a finite"),
    (lambda: Polynomial((1.0,), (2.0,)), "single point"),
])
def test_invalid_paths(bad, match):
    with pytest.raises(ValueError, match=match):
        bad()


@pytest.mark.golden
def test_array_evaluation_matches_scalar():
    from auvsync_core.ops import array_ops

    lam = np.array([1.0, 10.0, 33.0])
    arr = Offset(CASE2, 2.0).at(lam, array_ops())
    for i, l in enumerate(lam):
        s = Offset(CASE2, 2.0).at(float(l))
        assert np.allclose([f[i] for f in arr], list(s), rtol=1e-14, atol=0)
