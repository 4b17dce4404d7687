"""End to end: built-in scenarios in both engines, co-simulation against the reference."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from auvsync_core.ops import array_ops
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.reference.engine import simulate
from auvsync_orchestrator.results.store import load_results
from auvsync_orchestrator.run import RunSettings, run_cosim, run_scenario
from auvsync_orchestrator.scenario import load_scenario

SINGLE = ["line", "circle", "polynomial"]


@pytest.fixture(scope="module")
def references():
    return {name: simulate(load_scenario(name), load_scenario(name).experiment.stop_time, 0.01) for name in SINGLE}


def check_converged(summary):
    f = summary["final"]
    assert f["cross_track_abs_max"] < 0.01
    assert f["along_track_abs_max"] < 0.01
    assert f["heading_error_abs_max"] < 0.01
    assert all(abs(u - ud) < 1e-3 for u, ud in zip(f["u"], f["u_d"]))


@pytest.mark.parametrize("name", SINGLE)
@pytest.mark.parametrize("engine", ["cosim", "reference"])
def test_builtin_scenario_converges(name, engine, fmu_dir, tmp_path):
    sc = load_scenario(name)
    _, summary = run_scenario(sc, RunSettings(engine=engine), tmp_path, fmu_dir)
    check_converged(summary)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    for key in ("scenario", "engine", "master", "n_vehicles", "stop_time", "step_size", "wall_time_s", "final"):
        assert key in on_disk
    assert on_disk["stop_time"] == pytest.approx(sc.experiment.stop_time)
    header = list(load_results(tmp_path).columns)
    assert header[:3] == ["time", "auv1_ctrl.F", "auv1_ctrl.Gamma"] or "auv1.x" in header
    # the start really is 5 m off the path (at its closest point) with a heading error of at least pi/4
    v = sc.vehicles[0]
    lam = np.linspace(v.lambda0 - 30.0, v.lambda0 + 30.0, 60001)
    pts = v.path.at(lam, array_ops())
    dist = np.hypot(pts.x - v.x0, pts.y - v.y0)
    i = int(np.argmin(dist))
    assert dist[i] == pytest.approx(5.0, abs=1e-3)
    assert abs(math.remainder(v.psi0 - pts.psi_F[i], 2 * math.pi)) >= math.pi / 4 - 1e-3


def test_jacobi_master_converges_too(fmu_dir):
    res = run_cosim(load_scenario("circle"), fmu_dir, "jacobi", 80.0, 0.01)
    assert abs(res.column("auv1_ctrl.y_e")[-1]) < 0.01
    gs = run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", 80.0, 0.01)
    # a one-step delay changes the transient by O(h), not more
    d = np.hypot(res.column("auv1.x") - gs.column("auv1.x"), res.column("auv1.y") - gs.column("auv1.y"))
    assert 1e-5 < d.max() < 0.05


@pytest.mark.parametrize("name", ["circle", "polynomial"])
def test_cosimulation_converges_to_the_reference(name, fmu_dir, references):
    sc = load_scenario(name)
    ref = references[name]
    T = sc.experiment.stop_time
    diffs = {}
    for h in (0.04, 0.02, 0.01):
        res = run_cosim(sc, fmu_dir, "gauss-seidel", T, h)
        k = int(round(h / 0.01))
        d = np.hypot(res.column("auv1.x") - ref.column("auv1.x")[::k], res.column("auv1.y") - ref.column("auv1.y")[::k])
        diffs[h] = d.max()
    assert diffs[0.01] < 0.02
    assert diffs[0.04] > diffs[0.02] > diffs[0.01]
    # first-order hold of the commands and Adams-Bashforth for the virtual target:
    # second order in h (a zero-order hold, or Euler for the target, gives 1)
    order = math.log2(diffs[0.02] / diffs[0.01])
    assert 1.7 < order < 2.6, diffs


def test_zero_order_hold_is_first_order(fmu_dir, references):
    """Leaving F_dot, Gamma_dot unconnected (command_hold = 0) falls back to a zero-order hold."""
    from auvsync_orchestrator import run as run_mod
    from auvsync_orchestrator.cosim.master import CoSimulation

    sc = load_scenario("circle")
    fmus = run_mod.fmu_paths(fmu_dir)
    diffs = {}
    for h in (0.02, 0.01):
        instances, connections, fixed, _ = run_mod.system(sc, fmus)
        instances = [replace(i, parameters={**i.parameters, "command_hold": 0}) if i.name.endswith("_ctrl") else i for i in instances]
        connections = [c for c in connections if not c.source.endswith("_dot")]
        fixed.update({"auv1.F_dot": 0.0, "auv1.Gamma_dot": 0.0})
        res = CoSimulation(instances, connections, fixed).run(80.0, h)
        k = int(round(h / 0.01))
        ref = references["circle"]
        diffs[h] = np.hypot(res.column("auv1.x") - ref.column("auv1.x")[::k], res.column("auv1.y") - ref.column("auv1.y")[::k]).max()
    assert 0.8 < math.log2(diffs[0.02] / diffs[0.01]) < 1.4, diffs


@pytest.mark.parametrize("name", SINGLE)
def test_V2_decays_monotonically_along_the_reference(name, references):
    r = references[name]

    def col(v):
        return r.column(f"auv1_ctrl.{v}")

    V2 = 0.5 * (col("s_e") ** 2 + col("y_e") ** 2 + (col("psi_e") - col("delta")) ** 2 + (r.column("auv1.r") - col("r_d")) ** 2)
    increase = np.diff(V2)
    assert increase.max() <= 1e-8 * (1.0 + V2[:-1]).max()
    assert V2[-1] < 1e-8 * V2[0]
    assert V2[0] > 10.0


BAD = {
    "unknown path type": ('type = "circle"', 'type = "spiral"', "vehicles[0].path.type"),
    "negative gain": ("k2 = 1.0", "k2 = -1.0", "gains.k2"),
    "missing field": ("x0 = 0.0              # m\ny0 = -5.0", "y0 = -5.0", "vehicles[0].x0: missing"),
    "misspelt field": ("lambda0 = -5.0", "lamda0 = -5.0", "vehicles[0].lamda0: unknown field (did you mean 'lambda0'?)"),
    "non-finite number": ("R = 10.0", "R = nan", "vehicles[0].path.R"),
    "bad master": ('master = "gauss-seidel"', 'master = "seidel"', "experiment.master"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_scenarios_exit_2_with_one_message(case, tmp_path, capsys):
    from importlib import resources

    text = (resources.files("auvsync_orchestrator.scenario") / "builtin" / "circle.toml").read_text()
    old, new, expected = BAD[case]
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    code = main(["run", str(bad), "--out", str(tmp_path / "out"), "--engine", "reference"])
    err = capsys.readouterr().err
    assert code == 2
    assert expected in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_unknown_scenario_name_suggests(capsys):
    assert main(["run", "circel"]) == 2
    assert "did you mean 'circle'" in capsys.readouterr().err


def test_cli_run_writes_results(tmp_path, fmu_dir, capsys):
    code = main(["run", "line", "--out", str(tmp_path), "--stop-time", "2", "--step", "0.02", "--master", "jacobi", "--fmus", str(fmu_dir)])
    assert code == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["master"] == "jacobi" and s["step_size"] == 0.02 and s["stop_time"] == pytest.approx(2.0)
    assert len(load_results(tmp_path)) == 101
