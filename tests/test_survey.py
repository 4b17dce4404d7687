"""Survey scenarios end to end: lawnmower, waypoints, spline, Lissajous; separation; bad survey input."""

import json
import math
import re
from importlib import resources

import numpy as np
import pytest

from auvsync_core.ops import array_ops
from auvsync_core.paths import Offset
from auvsync_core.survey_paths import Spline
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.reference.engine import simulate
from auvsync_orchestrator.results.separation import closest_approach, pairwise_distances
from auvsync_orchestrator.results.summary import along_path_positions, sync_errors
from auvsync_orchestrator.run import RunSettings, run_cosim, run_scenario
from auvsync_orchestrator.scenario import load_scenario


def _base(path):
    while isinstance(path, Offset):
        path = path.base
    return path


def on_legs(results, spec):
    """Samples where the vehicle's virtual target is on a straight piece (c_c = 0) of its path."""
    lam = results.column(f"{spec.name}_ctrl.lam")
    return spec.path.at(lam, array_ops()).c_c == 0.0


def position_gap(a, b, scenario):
    return max(float(np.hypot(a.column(f"{v.name}.x") - b.column(f"{v.name}.x"), a.column(f"{v.name}.y") - b.column(f"{v.name}.y")).max())
               for v in scenario.vehicles)


SETTLED = 10.0  # s: the vehicles start up to 3 m off their paths; the leg criterion counts after this


def test_lawnmower_of_6_lanes_flown_abreast(fmu_dir, tmp_path):
    sc = load_scenario("survey_lawnmower")
    base = _base(sc.vehicles[0].path)
    assert len(base.points) == 12 and len(base.legs) == 11  # 6 lanes and 5 cross legs
    results, summary = run_scenario(sc, RunSettings(), tmp_path, fmu_dir)
    t = results.time
    for spec in sc.vehicles:
        legs = on_legs(results, spec) & (t >= SETTLED)
        y_e = np.abs(results.column(f"{spec.name}_ctrl.y_e"))
        assert legs.sum() > 0.6 * len(t)  # most of the survey is lanes
        assert y_e[legs].max() < 0.05, spec.name
        assert (~legs & (t >= SETTLED)).sum() > 0.2 * len(t)  # and the turns were flown too
    # the whole area was swept: the base-path coordinate passed the end of the last lane
    assert along_path_positions(results, sc)[-1].min() > base.length
    assert summary["final"]["sync_error_abs_max"] < 1e-2
    # abreast, 4 m apart (offsets +-2 m), with no warning below the 2 m safety distance
    assert 3.9 < summary["final"]["min_separation_m"] < 4.05
    assert summary["warnings"] == []


def test_waypoint_path_with_90_degree_turns(fmu_dir):
    sc = load_scenario("survey_waypoints")
    path = sc.vehicles[0].path
    pts = np.array(path.points)
    d = np.diff(pts, axis=0)
    turns = np.diff(np.unwrap(np.arctan2(d[:, 1], d[:, 0])))
    assert np.allclose(np.abs(turns), math.pi / 2) and (turns > 0).any() and (turns < 0).any()
    T = sc.experiment.stop_time
    cosim = run_cosim(sc, fmu_dir, "gauss-seidel", T, 0.01)
    ref = simulate(sc, T, 0.01)
    assert position_gap(cosim, ref, sc) < 0.05
    t = cosim.time
    spec = sc.vehicles[0]
    legs = on_legs(cosim, spec) & (t >= SETTLED)
    arcs = ~on_legs(cosim, spec) & (t >= SETTLED)
    y_e = np.abs(cosim.column("auv1_ctrl.y_e"))
    assert y_e[legs].max() < 0.05
    assert y_e[arcs].max() < 0.05
    assert cosim.column("auv1_ctrl.s")[-1] > path.length  # all the way through
    # the curvature jumps leave a visible but small error after each joint: the law is not exact here
    assert y_e[legs].max() > 1e-3


def test_spline_through_10_points_cosimulation_matches_reference(fmu_dir):
    sc = load_scenario("survey_spline")
    path = sc.vehicles[0].path
    assert isinstance(path, Spline) and len(path.points) == 10
    T = 120.0
    cosim = run_cosim(sc, fmu_dir, "gauss-seidel", T, 0.01)
    ref = simulate(sc, T, 0.01)
    assert position_gap(cosim, ref, sc) < 0.05
    # continuous c_c, g_c, h_c: the feed-forward is exact and the error decays to nothing on the curve
    y_e = np.abs(cosim.column("auv1_ctrl.y_e"))
    assert y_e[0] > 0.5 and y_e[cosim.time >= 60.0].max() < 1e-4


def test_lissajous_pair_cosimulation_matches_reference(fmu_dir):
    sc = load_scenario("survey_lissajous")
    T = 60.0
    cosim = run_cosim(sc, fmu_dir, "gauss-seidel", T, 0.01)
    ref = simulate(sc, T, 0.01)
    assert position_gap(cosim, ref, sc) < 0.05
    assert sync_errors(cosim, sc)[-1] < 1e-3
    # abreast on +-3 m offsets: 6 m apart once settled
    pairs, D = pairwise_distances(cosim, sc)
    assert np.abs(D[cosim.time > 40.0, 0] - 6.0).max() < 0.05


def _variant(tmp_path, name, old, new):
    text = (resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text()
    assert old in text, old
    path = tmp_path / f"{name}_variant.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_closest_approach_and_safety_warning(tmp_path, capsys):
    """Safety distance above the 6 m spacing: warned; below it: silent.  The minimum is the true minimum."""
    path = _variant(tmp_path, "survey_lissajous", "safety_distance = 3.0", "safety_distance = 6.5")
    out = tmp_path / "out"
    assert main(["run", str(path), "--engine", "reference", "--stop-time", "30", "--out", str(out), "--quiet", "--plot"]) == 0
    err = capsys.readouterr().err
    assert "auvsync: warning: auv1 and auv2 came closer than the safety distance 6.5 m" in err
    summary = json.loads((out / "summary.json").read_text())
    from auvsync_orchestrator.results.store import load_results

    data = load_results(out).to_records(index=False)
    d = np.hypot(data["auv1.x"] - data["auv2.x"], data["auv1.y"] - data["auv2.y"])
    assert summary["final"]["min_separation_m"] == pytest.approx(d.min(), abs=1e-9)
    assert summary["final"]["min_separation_time_s"] == pytest.approx(data["time"][np.argmin(d)])
    assert summary["final"]["min_separation_pair"] == ["auv1", "auv2"]
    # one warning of the run itself; the pre-flight predicted it from the paths (6 m apart abreast) and its warning comes first
    run_warnings = [w for w in summary["warnings"] if not w.startswith("preflight")]
    assert summary["safety_distance_m"] == 6.5 and len(run_warnings) == 1
    assert [f["kind"] for f in summary["preflight"] if f["severity"] == "warning"] == ["separation"]
    assert summary["warnings"][0].startswith("preflight [separation]")
    assert summary["preflight"][0]["numbers"]["distance_min_m"] == pytest.approx(6.0, abs=0.01)
    assert (out / "distances.png").stat().st_size > 10_000
    quiet = tmp_path / "quiet"
    assert main(["run", "survey_lissajous", "--engine", "reference", "--stop-time", "30", "--out", str(quiet), "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert json.loads((quiet / "summary.json").read_text())["warnings"] == []


def test_closest_approach_finds_a_crossing():
    """Two vehicles on one figure eight, half a lap apart: they meet at the crossing, and the minimum says so."""
    from dataclasses import replace

    sc = load_scenario("survey_lissajous")
    lissajous = _base(sc.vehicles[0].path)
    a = replace(sc.vehicles[0], path=lissajous, x0=0.0, y0=0.0, psi0=math.atan2(2 * lissajous.B, lissajous.A), lambda0=0.0)
    b = replace(a, name="auv2", x0=0.0, y0=0.0, psi0=math.atan2(-2 * lissajous.B, -lissajous.A), lambda0=math.pi)
    sc = replace(sc, vehicles=(a, b), sync=None)
    res = simulate(sc, 2.0, 0.01)
    closest = closest_approach(res, sc)
    assert closest["min_separation_m"] < 1e-9 and closest["min_separation_time_s"] == 0.0
    assert pairwise_distances(res, sc)[1][-1, 0] > 2.5  # they pass through each other's crossing and part


BAD = {
    "one waypoint": ("survey_waypoints", "points = [[0.0, 0.0], [40.0, 0.0], [40.0, 30.0], [80.0, 30.0], [80.0, -10.0], [120.0, -10.0]]",
                     "points = [[0.0, 0.0]]", "vehicles[0].path.points: a waypoints path needs at least 2 points, got 1"),
    "turn radius too large": ("survey_waypoints", "turn_radius = 6.0", "turn_radius = 25.0",
                              "vehicles[0].path.turn_radius: turn_radius = 25.0 m is too large for the leg from points[1] to points[2]"),
    "waypoint not a pair": ("survey_waypoints", "[40.0, 30.0], [80.0, 30.0]", "[40.0, 30.0, 1.0], [80.0, 30.0]",
                            "vehicles[0].path.points[2]: must be an [x, y] pair"),
    "negative turn radius": ("survey_waypoints", "turn_radius = 6.0", "turn_radius = -6.0", "vehicles[0].path.turn_radius: must be > 0"),
    "zero lanes": ("survey_lawnmower", "lanes = 6", "lanes = 0", "vehicles[0].path.lanes: must be >= 1"),
    "lanes too close": ("survey_lawnmower", "lane_spacing = 10.0       # m", "lane_spacing = 8.0 # m",
                        "vehicles[0].path.turn_radius: turn_radius = 5.0 m needs lane_spacing >= 2 turn_radius"),
    "offset past the turn centre": ("survey_lawnmower", "offset = 2.0              # m: left", "offset = 5.0 # m: left", "vehicles[0].path: offset path"),
    "spline of 2 points": ("survey_spline", "points = [[0, 0], [20, 5], [40, -3], [60, 10], [80, 0], [100, 8], [120, -5], [140, 3], [160, 12], [180, 0]]",
                           "points = [[0, 0], [20, 5]]", "vehicles[0].path.points: a spline path needs at least 3 points, got 2"),
    "repeated spline point": ("survey_spline", "[40, -3], [60, 10]", "[40, -3], [40, -3]", "vehicles[0].path.points: points[3] repeats points[2]"),
    "lissajous frequency": ("survey_lissajous", "a = 1", "a = 0", "vehicles[0].path.a: must be an integer in 1..500"),
    "lissajous amplitude": ("survey_lissajous", "A = 40.0                  # m", "A = 0.0", "vehicles[0].path.A: must be > 0"),
    "unknown survey field": ("survey_lawnmower", "side = 1                  # next", "sidee = 1 # next",
                             "vehicles[0].path.sidee: unknown field (did you mean 'side'?)"),
    "bad safety distance": ("survey_lissajous", "safety_distance = 3.0", "safety_distance = -3.0", "sync.safety_distance: must be > 0"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_survey_input_exits_2_naming_the_field(case, tmp_path, capsys):
    name, old, new, expected = BAD[case]
    path = _variant(tmp_path, name, old, new)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--engine", "reference", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert expected in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_survey_scenarios_are_built_in(capsys):
    assert main(["scenarios"]) == 0
    listed = capsys.readouterr().out
    kinds = {"survey_lawnmower": "waypoints", "survey_waypoints": "waypoints", "survey_spline": "spline", "survey_lissajous": "lissajous"}
    for name, kind in kinds.items():
        assert re.search(rf"^{name} ", listed, re.M)  # a row of the table starts with its name
        assert all(_base(v.path).kind == kind for v in load_scenario(name).vehicles)
