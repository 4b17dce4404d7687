"""The paper's Case 1 and Case 2 in both engines, fleet checks and bad fleet scenarios."""

import json
import math

import numpy as np
import pytest

from auvsync_core.consensus import lyapunov_VS
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.results.summary import along_path_positions
from auvsync_orchestrator.run import RunSettings, run_cosim, run_scenario
from auvsync_orchestrator.scenario import load_scenario, ring_fleet


class _Runs(dict):
    """(case, engine) -> (scenario, results, summary, folder), each run when a test first asks for it.

    `make test` asks only for the co-simulations: the reference engine over the whole of case1 and
    case2 (about four minutes) is the long profile's (tests/conftest.py LONG_TESTS)."""

    def __init__(self, tmp_path_factory, fmu_dir):
        super().__init__()
        self.tmp_path_factory, self.fmu_dir = tmp_path_factory, fmu_dir

    def __missing__(self, key):
        name, engine = key  # engine: cosim (the Python FMUs), cosim-c (their C twins) or reference
        sc = load_scenario(name)
        folder = self.tmp_path_factory.mktemp(f"{name}_{engine}")
        settings = RunSettings(engine="cosim", impl="c") if engine == "cosim-c" else RunSettings(engine=engine)
        self[key] = (sc, *run_scenario(sc, settings, folder, self.fmu_dir), folder)
        return self[key]


@pytest.fixture(scope="module")
def runs(tmp_path_factory, fmu_dir):
    return _Runs(tmp_path_factory, fmu_dir)


@pytest.mark.parametrize("engine", ["cosim-c", "cosim", "reference"])
def test_case1_reaches_the_papers_final_state(runs, engine):
    _, _, summary, folder = runs[("case1", engine)]
    f = summary["final"]
    assert f["u"] == pytest.approx([1.0, 2.0, 3.0, 4.0], rel=0.01)
    assert f["u_d"] == pytest.approx([1.0, 2.0, 3.0, 4.0], rel=1e-3)
    assert f["sync_error_abs_max"] < 1e-3
    assert f["cross_track_abs_max"] < 0.01
    assert json.loads((folder / "summary.json").read_text())["final"]["sync_error_abs_max"] == f["sync_error_abs_max"]


@pytest.mark.parametrize("engine", ["cosim-c", "cosim", "reference"])
def test_case2_formation_phases(runs, engine):
    sc, _, summary, _ = runs[("case2", engine)]
    f = summary["final"]
    assert all(abs(u - 1.0) < 0.01 for u in f["u"])
    assert f["cross_track_abs_max"] < 0.01
    phases = summary["phases"]
    assert [p["t_start"] for p in phases] == [0.0, 100.0, 200.0]
    assert [p["t_end"] for p in phases] == [100.0, 200.0, 300.0]
    assert all(p["formation_error_abs_max"] < 0.05 for p in phases)


def test_case2_formations_are_really_different(runs):
    """Triangle: the tip 5 m ahead along the path; in-line: abreast (a check that cannot pass by standing still)."""
    sc, res, _, _ = runs[("case2", "cosim-c")]
    pos = along_path_positions(res, sc)
    row = {t: int(round(t / sc.experiment.step_size)) for t in (95.0, 195.0, 295.0)}
    for t, lead in ((95.0, 5.0), (195.0, 0.0), (295.0, 5.0)):
        k = row[t]
        assert pos[k, 0] - pos[k, 1] == pytest.approx(lead, abs=0.05)
        assert pos[k, 0] - pos[k, 2] == pytest.approx(lead, abs=0.05)
        d12 = math.hypot(res.column("auv1.x")[k] - res.column("auv2.x")[k], res.column("auv1.y")[k] - res.column("auv2.y")[k])
        assert d12 > 3.9  # the lateral spacing of 4 m is kept


def _position_gap(a, b, n: int = 4) -> float:
    """The largest distance between the same vehicle in two runs of case1 [m], over every sample and vehicle."""
    return max(np.hypot(a.column(f"auv{i}.x") - b.column(f"auv{i}.x"), a.column(f"auv{i}.y") - b.column(f"auv{i}.y")).max()
               for i in range(1, n + 1))


def test_case1_cosimulation_matches_the_fleet_reference(runs):
    _, cos, _, _ = runs[("case1", "cosim")]
    _, ref, _, _ = runs[("case1", "reference")]
    assert _position_gap(cos, ref) < 0.05


def test_case1_cosimulation_matches_the_reference_over_its_first_30_s(fmu_dir, tmp_path):
    """The long profile compares all 450 s; the first 30 s hold the approach to the paths, where the engines differ most."""
    sc = load_scenario("case1")
    got = {engine: run_scenario(sc, RunSettings(engine=engine, stop_time=30.0), tmp_path / engine, fmu_dir)[0] for engine in ("cosim", "reference")}
    cos, ref = got["cosim"], got["reference"]
    assert cos.time[-1] == ref.time[-1] == pytest.approx(30.0)
    assert _position_gap(cos, ref) < 0.05
    moved = np.hypot(cos.column("auv4.x")[-1] - cos.column("auv4.x")[0], cos.column("auv4.y")[-1] - cos.column("auv4.y")[0])
    assert moved > 10.0  # not two fleets standing still
    s_hat = np.column_stack([ref.column(f"sync.s_hat_{i}") for i in range(1, 5)])
    V = np.array([lyapunov_VS(row, sc.sync.graph) for row in s_hat])
    assert V[-1] < V[0]


@pytest.mark.golden
def test_VS_does_not_increase_once_every_vehicle_is_on_its_path(runs):
    sc, ref, _, _ = runs[("case1", "reference")]
    names = [v.name for v in sc.vehicles]
    on_path = np.all(
        [(np.abs(ref.column(f"{n}_ctrl.y_e")) < 1e-4) & (np.abs(ref.column(f"{n}_ctrl.s_e")) < 1e-4) & (np.abs(ref.column(f"{n}_ctrl.psi_e")) < 1e-4) for n in names],
        axis=0,
    )
    start = int(np.argmax(on_path))
    assert on_path[start:].all() and ref.time[start] < 100.0
    s_hat = np.column_stack([ref.column(f"sync.s_hat_{i}") for i in range(1, 5)])
    V = np.array([lyapunov_VS(row, sc.sync.graph) for row in s_hat[start:]])
    assert np.diff(V).max() <= 1e-12 * V.max()
    assert V[-1] < 1e-4 * V[0]


def test_32_vehicles_on_a_ring_cosimulate(fmu_dir):
    sc = ring_fleet(32, 3.0)
    res = run_cosim(sc, fmu_dir, "gauss-seidel", 3.0, 0.01)
    assert res.values.shape[0] == 301 and np.isfinite(res.values).all()
    # every vehicle turned towards its line and the speed commands stay in the band
    for i in range(1, 33):
        assert abs(res.column(f"v{i}_ctrl.y_e")[-1]) < 0.8
        assert 0.5 <= res.column(f"sync.u_d_{i}")[-1] <= 1.5


def _write_variant(tmp_path, name, old, new):
    from importlib import resources

    text = (resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text()
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


BAD_FLEET = {
    "disconnected graph": ("case1", "edges = [[1, 2], [2, 3], [2, 4], [3, 4]]", "edges = [[1, 2], [3, 4]]",
                           "not connected; its components are [[1, 2], [3, 4]]"),
    "asymmetric adjacency": ("case1", "edges = [[1, 2], [2, 3], [2, 4], [3, 4]]",
                             "adjacency = [[0, 1, 0, 0], [1, 0, 1, 1], [0, 1, 0, 1], [0, 0, 1, 0]]", "not symmetric"),
    "adjacency entry beyond the floats": ("case1", "edges = [[1, 2], [2, 3], [2, 4], [3, 4]]",
                                          f"adjacency = [[0, 1, 0, 0], [1, 0, 1, 1], [0, 1, 0, 1], [0, 1, 1, {'9' * 400}]]",
                                          "sync.adjacency[3][3]: must be a finite number"),
    "u_min >= u_max": ("case2", "speed_band = [0.5, 1.5]   # m/s", "speed_band = [1.5, 0.5]   # m/s",
                       "vehicles[0].speed_band: needs u_min < u_max"),
    "bands break eq. (20)": ("case2", "speed_band = [0.5, 1.5]   # m/s", "speed_band = [0.6, 1.5]   # m/s", "eq. (20)"),
    "count mismatch (adjacency)": ("case1", "edges = [[1, 2], [2, 3], [2, 4], [3, 4]]",
                                   "adjacency = [[0, 1, 0], [1, 0, 1], [0, 1, 0]]", "the vehicle count must match the graph"),
    "count mismatch (edges)": ("case2", "edges = [[1, 2], [2, 3]]", "edges = [[1, 2], [2, 3], [3, 4]]", "names vertex 4, but vertices are 1..3"),
    "missing band": ("case2", "speed_band = [0.5, 1.5]   # m/s", "# no band", "vehicles[0].speed_band: missing"),
}


@pytest.mark.parametrize("case", list(BAD_FLEET))
def test_bad_fleet_scenarios_exit_2(case, tmp_path, capsys):
    name, old, new, expected = BAD_FLEET[case]
    path = _write_variant(tmp_path, name, old, new)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert expected in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_plots_are_written(runs, tmp_path):
    from auvsync_orchestrator.results.figures.fleet import plot_run

    for name in ("case1", "case2"):
        sc, res, _, _ = runs[(name, "cosim")]
        files = plot_run(res, sc, tmp_path / name)
        assert {f.name for f in files} == {"trajectories.png", "coordinates.png", "speeds.png", "sync_errors.png",
                                           "tracking_errors.png", "distances.png"}
        assert all(f.stat().st_size > 20_000 for f in files)
