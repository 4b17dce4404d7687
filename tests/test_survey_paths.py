"""Survey paths (waypoints, lawnmower, quintic spline, Lissajous): geometry, continuity, errors, FMU parameters."""

import math

import numpy as np
import pytest

from auvsync_controller_fmu.path_parameters import parameters_from_path, path_from_parameters
from auvsync_core.ops import array_ops
from auvsync_core.paths import Offset, wrap_angle
from auvsync_core.survey_paths import Lissajous, Spline, Waypoints, lawnmower, points_from_text, points_to_text
from tests.test_paths import numeric_geometry

SQUARE = Waypoints(((0.0, 0.0), (30.0, 0.0), (30.0, 30.0), (0.0, 30.0), (0.0, 60.0)), 5.0)
TEN = ((0, 0), (20, 5), (40, -3), (60, 10), (80, 0), (100, 8), (120, -5), (140, 3), (160, 12), (180, 0))
SPLINE = Spline(TEN)
EIGHT = Lissajous(5.0, -3.0, 40.0, 20.0, 1, 2, 0.0)
MOWER = lawnmower(0.0, 0.0, 0.3, 6, 10.0, 40.0, 5.0)

SMOOTH = {
    "spline": (SPLINE, [3.0, 20.5, 47.0, 99.0, 150.0]),
    "spline_offset": (Offset(SPLINE, 3.0), [3.0, 47.0, 150.0]),
    "lissajous": (EIGHT, [0.2, 1.0, 2.5, 4.0, 5.9]),
    "lissajous_offset": (Offset(EIGHT, -4.0), [0.2, 2.5, 5.9]),
}


@pytest.mark.parametrize("name", list(SMOOTH))
def test_smooth_geometry_matches_positions(name):
    path, lams = SMOOTH[name]
    for lam in lams:
        p = path.at(lam)
        # lambda of the Lissajous figure is an angle (~40 m per unit): smaller differences
        sigma, angle, curv = numeric_geometry(path, lam, h=1e-4 if "lissajous" in name else 1e-3)
        assert p.sigma == pytest.approx(sigma, rel=1e-6)
        assert wrap_angle(p.psi_F - angle) == pytest.approx(0.0, abs=1e-7)
        assert p.c_c == pytest.approx(curv, rel=1e-4, abs=1e-7)
        h = 1e-3
        pp, pm = path.at(lam + h), path.at(lam - h)
        assert p.g_c == pytest.approx((pp.c_c - pm.c_c) / (2 * h) / p.sigma, rel=1e-4, abs=1e-9)
        assert p.h_c == pytest.approx((pp.g_c - pm.g_c) / (2 * h) / p.sigma, rel=1e-3, abs=1e-9)


def test_spline_interpolates_and_is_c4_at_every_knot():
    for (x, y), knot in zip(TEN, SPLINE.knots):
        p = SPLINE.at(knot)
        assert math.hypot(p.x - x, p.y - y) < 1e-9
    scale = {f: max(abs(getattr(SPLINE.at(k), f)) for k in np.linspace(0, SPLINE.knots[-1], 400)) for f in ("c_c", "g_c", "h_c")}
    assert scale["h_c"] > 1e-4  # the curve really bends, so a jump would show
    eps = 1e-7
    for k in SPLINE.knots:  # interior knots and both ends (where the Taylor extension starts)
        left, right = SPLINE.at(k - eps), SPLINE.at(k + eps)
        for f in ("psi_F", "sigma"):
            assert abs(getattr(left, f) - getattr(right, f)) < 1e-6
        for f in ("c_c", "g_c", "h_c"):
            assert abs(getattr(left, f) - getattr(right, f)) < 1e-6 * scale[f], (k, f)
    # natural end conditions: the fourth derivative of each coordinate vanishes at the ends, so
    # h_c there comes from lower derivatives only; the extension beyond the ends is regular
    beyond = SPLINE.at(SPLINE.knots[-1] + 30.0)
    assert beyond.sigma > 0.5


def test_waypoint_curvature_jumps_at_joints():
    """Waypoint paths are only G^1: c_c steps by 1/R where a leg meets an arc (documented, what the law sees)."""
    starts = SQUARE._tables[0]
    joint = starts[1]
    assert abs(SQUARE.at(joint - 1e-7).c_c - SQUARE.at(joint + 1e-7).c_c) == pytest.approx(0.2)


@pytest.mark.golden
def test_waypoint_legs_and_arcs():
    p = SQUARE
    R = 5.0
    # three 90-degree corners: each arc starts R before the corner, ends R after it, and spans R pi / 2
    assert p.length == pytest.approx(30 + 30 + 30 + 30 - 6 * R + 3 * R * math.pi / 2, rel=1e-13)
    legs = p.legs
    assert len(legs) == 4
    assert legs[1][0] == pytest.approx(25.0 + R * math.pi / 2)
    mid = p.at(25.0 + R * math.pi / 4)  # middle of the first arc
    assert math.hypot(mid.x - 30.0, mid.y - 0.0) == pytest.approx(R * (math.sqrt(2) - 1), rel=1e-12)
    assert mid.c_c == pytest.approx(1 / R)
    assert mid.psi_F == pytest.approx(math.pi / 4)
    # second corner turns left again (30,30) -> (0,30), third turns right
    assert p.at(legs[2][0] - 1.0).c_c == pytest.approx(1 / R)
    assert p.at(legs[3][0] - 1.0).c_c == pytest.approx(-1 / R)
    # tangent angle is continuous (not wrapped) and the position is continuous at every joint
    for s in p._tables[0][1:]:
        a, b = p.at(s - 1e-9), p.at(s + 1e-9)
        assert math.hypot(a.x - b.x, a.y - b.y) < 1e-8
        assert abs(a.psi_F - b.psi_F) < 1e-8
    # straight extensions before the start and after the end
    assert p.at(-10.0).x == pytest.approx(-10.0) and p.at(-10.0).y == pytest.approx(0.0)
    end = p.at(p.length + 7.0)
    assert (end.x, end.y) == pytest.approx((0.0, 67.0))


@pytest.mark.parametrize("lam", [3.0, 26.0, 29.5, 40.0, 60.0, 77.0])
def test_waypoint_geometry_matches_positions_away_from_joints(lam):
    p = SQUARE.at(lam)
    sigma, angle, curv = numeric_geometry(SQUARE, lam, h=1e-4)
    assert p.sigma == pytest.approx(sigma, rel=1e-6)
    assert wrap_angle(p.psi_F - angle) == pytest.approx(0.0, abs=1e-7)
    assert p.c_c == pytest.approx(curv, rel=1e-3, abs=1e-5)
    assert p.g_c == 0.0 and p.h_c == 0.0


@pytest.mark.golden
def test_lawnmower_lanes():
    pts = MOWER.points
    assert len(pts) == 12
    t = np.array([math.cos(0.3), math.sin(0.3)])
    n = np.array([-t[1], t[0]])
    for k in range(6):  # lane k lies 10 k m to the left of the first, 40 m long, alternating direction
        a, b = np.array(pts[2 * k]), np.array(pts[2 * k + 1])
        assert np.dot(a, n) == pytest.approx(10.0 * k, abs=1e-12)
        assert np.dot(b - a, t) == pytest.approx(40.0 if k % 2 == 0 else -40.0, abs=1e-12)
    # every straight piece is on a lane or a cross leg; 10 U-turns of two quarter circles
    assert MOWER.length == pytest.approx(6 * 40 + 5 * 10 - 10 * 2 * 5.0 + 10 * 5.0 * math.pi / 2, rel=1e-12)
    assert len(MOWER.legs) == 6 + 5


@pytest.mark.parametrize("path", [SQUARE, MOWER, SPLINE, EIGHT, Offset(MOWER, 2.0), Offset(SPLINE, -2.0)],
                         ids=["waypoints", "lawnmower", "spline", "lissajous", "lawnmower_offset", "spline_offset"])
@pytest.mark.golden
def test_array_evaluation_matches_scalar(path):
    lam = np.array([-3.0, 0.0, 12.5, 25.0, 33.3, 101.0, 400.0]) * (0.01 if isinstance(path, Lissajous) else 1.0)
    arr = path.at(lam, array_ops())
    for i, value in enumerate(lam):
        scalar = path.at(float(value))
        assert np.allclose([f[i] for f in arr], list(scalar), rtol=1e-13, atol=1e-13)


@pytest.mark.golden
def test_lissajous_is_a_closed_figure_eight():
    for lam in (0.3, 2.0, 4.4):
        a, b = EIGHT.at(lam), EIGHT.at(lam + 2 * math.pi)
        assert math.hypot(a.x - b.x, a.y - b.y) < 1e-12
        assert wrap_angle(a.psi_F - b.psi_F) == pytest.approx(0.0, abs=1e-12)
    # it crosses itself at the centre (lambda = 0 and pi) with two different tangents
    p0, p1 = EIGHT.at(0.0), EIGHT.at(math.pi)
    assert (p0.x, p0.y) == pytest.approx((5.0, -3.0)) and (p1.x, p1.y) == pytest.approx((5.0, -3.0))
    assert abs(wrap_angle(p0.psi_F - p1.psi_F)) > 0.5
    # the lobes turn opposite ways
    assert EIGHT.at(math.pi / 2).c_c * EIGHT.at(3 * math.pi / 2).c_c < 0.0


@pytest.mark.golden
def test_points_text_round_trip_is_exact():
    pts = ((0.1, -2.0 / 3.0), (1e-17, 123456.789), (math.pi, math.e))
    assert points_from_text(points_to_text(pts)) == pts
    assert points_from_text("0 0; 10,5 ;20 0") == ((0.0, 0.0), (10.0, 5.0), (20.0, 0.0))
    for bad, match in (("0 0; 1", "point 1"), ("0 0; __import__('os') 1", "not two numbers"), ("0 0; nan 1", "finite")):
        with pytest.raises(ValueError, match=match):
            points_from_text(bad)


@pytest.mark.parametrize("path", [SQUARE, MOWER, SPLINE, EIGHT, Offset(SQUARE, -3.0), Offset(EIGHT, 2.0)],
                         ids=["waypoints", "lawnmower", "spline", "lissajous", "waypoints_offset", "lissajous_offset"])
def test_fmu_parameters_round_trip(path):
    again = path_from_parameters(parameters_from_path(path))
    for lam in (0.5, 17.0, 61.0):
        assert tuple(again.at(lam)) == tuple(path.at(lam))


@pytest.mark.parametrize("bad, match", [
    (lambda: Waypoints(((0.0, 0.0),), 5.0), "at least 2 points"),
    (lambda: Waypoints(((0.0, 0.0), (10.0, 0.0), (10.0, 4.0)), 5.0), "turn_radius = 5.0 m is too large for the leg from points\\[1\\]"),
    (lambda: Waypoints(((0.0, 0.0), (10.0, 0.0), (0.0, 0.0)), 1.0), "reverses"),
    (lambda: Waypoints(((0.0, 0.0), (0.0, 0.0)), 1.0), "repeats"),
    (lambda: Waypoints(((0.0, 0.0), (1.0, 0.0)), 0.0), "turn_radius must be > 0"),
    (lambda: Offset(SQUARE, 5.0), "centre of a turn"),
    (lambda: Offset(MOWER, -5.5), "centre of a turn"),
    (lambda: lawnmower(lanes=0), "lanes must be an integer >= 1"),
    (lambda: lawnmower(lanes=3, lane_spacing=8.0, turn_radius=5.0), "lane_spacing >= 2 turn_radius"),
    (lambda: lawnmower(lanes=3, lane_length=8.0, turn_radius=4.5, lane_spacing=10.0), "lane_length >= 2 turn_radius"),
    (lambda: Spline(((0.0, 0.0), (1.0, 1.0))), "at least 3 points"),
    (lambda: Lissajous(a=0), "a must be an integer"),
    (lambda: Lissajous(A=-1.0), "A must be > 0"),
    (lambda: Lissajous(a=1, b=1, phase=0.0), "cusp"),
    (lambda: Offset(EIGHT, 30.0), "centre of curvature"),
])
def test_invalid_survey_paths(bad, match):
    with pytest.raises(ValueError, match=match):
        bad()


def _random_waypoints(rng):
    """A random polyline with turns of 20-150 degrees and the largest radius every leg holds, times 0.9."""
    heading, x, y = rng.uniform(-math.pi, math.pi), rng.uniform(-50, 50), rng.uniform(-50, 50)
    points = [(x, y)]
    for _ in range(rng.randint(1, 7)):
        length = rng.uniform(5.0, 60.0)
        x, y = x + length * math.cos(heading), y + length * math.sin(heading)
        points.append((x, y))
        heading += rng.choice((-1, 1)) * math.radians(rng.uniform(20.0, 150.0))
    legs = [math.dist(points[k], points[k + 1]) for k in range(len(points) - 1)]
    turns = [0.0] + [abs(wrap_angle(math.atan2(points[k + 1][1] - points[k][1], points[k + 1][0] - points[k][0])
                                    - math.atan2(points[k][1] - points[k - 1][1], points[k][0] - points[k - 1][0])))
                     for k in range(1, len(points) - 1)] + [0.0]
    holds = [L / (math.tan(turns[k] / 2) + math.tan(turns[k + 1] / 2)) for k, L in enumerate(legs) if turns[k] + turns[k + 1] > 0]
    return Waypoints(tuple(points), 0.9 * min(holds + [20.0]))


def test_random_waypoint_paths_are_g1_and_pass_near_every_corner():
    import random

    rng = random.Random(20261214)
    for _ in range(40):
        path = _random_waypoints(rng)
        R = path.turn_radius
        starts = path._tables[0]
        for s in starts[1:]:  # continuous position and unwrapped tangent angle at every joint
            a, b = path.at(s - 1e-9), path.at(s + 1e-9)
            assert math.hypot(a.x - b.x, a.y - b.y) < 1e-7 and abs(a.psi_F - b.psi_F) < 1e-7
        lam = np.linspace(-5.0, path.length + 5.0, 4000)
        p = path.at(lam, array_ops())
        # the middle of corner k's arc lies on the corner's bisector, R (1/cos(theta/2) - 1) from the corner
        pts = np.array(path.points)
        arcs = [(s0, s1) for s0, s1, c in zip(starts, list(starts[1:]) + [math.inf], path._tables[4]) if c != 0.0]
        assert len(arcs) == len(pts) - 2
        for k, (s0, s1) in enumerate(arcs, start=1):
            d_in, d_out = pts[k] - pts[k - 1], pts[k + 1] - pts[k]
            theta = abs(wrap_angle(math.atan2(d_out[1], d_out[0]) - math.atan2(d_in[1], d_in[0])))
            assert s1 - s0 == pytest.approx(R * theta, rel=1e-12)
            mid = path.at(0.5 * (s0 + s1))
            assert math.hypot(mid.x - pts[k][0], mid.y - pts[k][1]) == pytest.approx(R * (1 / math.cos(theta / 2) - 1), rel=1e-9, abs=1e-9)
        # the end is reached at the last point, and lambda is arc length
        end = path.at(path.length)
        assert math.hypot(end.x - pts[-1][0], end.y - pts[-1][1]) < 1e-8
        steps = np.hypot(np.diff(p.x), np.diff(p.y))
        assert steps.sum() == pytest.approx(lam[-1] - lam[0], rel=1e-5)


def test_random_splines_interpolate_and_are_c4():
    import random

    rng = random.Random(7)
    for _ in range(25):
        n = rng.randint(3, 14)
        x, y, heading, pts = 0.0, 0.0, 0.0, [(0.0, 0.0)]
        for _ in range(n - 1):
            heading += rng.uniform(-1.0, 1.0)
            step = rng.uniform(5.0, 25.0)
            x, y = x + step * math.cos(heading), y + step * math.sin(heading)
            pts.append((x, y))
        path = Spline(tuple(pts))
        for (px, py), knot in zip(pts, path.knots):
            p = path.at(knot)
            assert math.hypot(p.x - px, p.y - py) < 1e-9
        grid = np.linspace(path.knots[0], path.knots[-1], 2000)
        geo = path.at(grid, array_ops())
        scale = {f: np.abs(getattr(geo, f)).max() + 1e-12 for f in ("c_c", "g_c", "h_c")}
        for knot in path.knots[1:-1]:
            a, b = path.at(knot - 1e-7), path.at(knot + 1e-7)
            for f in ("c_c", "g_c", "h_c"):
                assert abs(getattr(a, f) - getattr(b, f)) < 1e-5 * scale[f], (n, knot, f)
