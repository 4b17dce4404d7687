"""Where the features meet: every built-in scenario through every combination that should work.

Each feature has its own tests; this module tries them together, as a user
would: every built-in scenario (plus two of the sea's: a networked fleet in a
Gauss-Markov current with the estimator, and a survey path under actuator
limits) through

* the co-simulation under Gauss-Seidel and under Jacobi, and the reference engine;
* ``--jobs 2`` (fleets), ``--format csv`` and ``--output-interval``;
* ``--plot`` on each kind of run (every saved figure's axes must hold data);
* a 2-run campaign (a few scenarios here, all in the long profile).

What is equal by construction is asserted equal, bit for bit: ``--jobs`` and
the serial master make the same FMI calls on the same values; CSV (``%.17g``)
and Parquet both round-trip a double; ``--output-interval`` keeps a subset of
the same rows; a campaign's run is ``auvsync run`` on the same scenario.
What is not equal by construction is bounded: the reference engine (an
adaptive solver) against the co-simulation, Jacobi (a one-step delay on
every connection) against Gauss-Seidel.  The bounds were set from measured
differences with a margin of about 4x; a wrong implementation (an input not
wired, a wrong delay, a dropped parameter) misses them by orders of magnitude.

Profiles: the default runs every scenario to t = 3 s (``make test``), draws four of
them, runs the reference engine, Jacobi and ``--jobs 2`` on three and a campaign on one; ``AUVSYNC_SEAMS=long``
(``make seams-long``, and ``make test-long``) every scenario through every seam
to t = 30 s, with a campaign on each.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from importlib import resources
from pathlib import Path

import matplotlib.figure
import numpy as np
import pytest

from auvsync_orchestrator.campaign.records import CampaignDir
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.results.store import load_results
from auvsync_orchestrator.scenario import builtin_names, load_scenario

LONG = os.environ.get("AUVSYNC_SEAMS", "short") == "long"
HORIZON = 30.0 if LONG else 3.0

#: Max position difference [m] over the horizon: the reference engine against the co-simulation
#: (Gauss-Seidel), and Jacobi against the reference.  Measured at 3 s: reference 2.7e-3 m (line),
#: Jacobi 0.15 m (line: the controller's first command reaches the vehicle one step late) and 0.68 m
#: (the fleet in a current with the estimator), first order in the step: 0.34 m at h/2, 0.18 m at h/4.
REFERENCE_BOUND = 0.05 if LONG else 0.01
#: In a current, the paper's law (and the estimator's, while its estimate converges) commands torques up to
#: 3.4e3 N m in the first seconds (no actuator limits here): the engines then differ by 0.031 m at 3 s, and
#: by 0.0073 m and 0.0018 m at h/2 and h/4 (second order in the step: the same solution, discretised).
REFERENCE_BOUND_FOR = {"sea_acoustic_current": 0.5 if LONG else 0.1}
JACOBI_BOUND = 4.0 if LONG else 1.5
#: Jacobi in a current, at 30 s: 12.0 m, 4.5 m and 1.7 m at h, h/2 and h/4 (it converges; the torques of the
#: law in a current make the one-step delay costly), where Gauss-Seidel is within 0.046 m of the reference.
JACOBI_BOUND_FOR = {"sea_acoustic_current": 20.0 if LONG else 1.5}

SEA_EXTRA = {
    # a networked fleet in a Gauss-Markov current, the law with the current estimator
    "sea_acoustic_current": ("case1_acoustic", """
[environment.current]
model = "gauss_markov"
speed = 0.2
direction = 1.0
mu = 0.05
sigma = 0.02
speed_max = 0.4
seed = 5
"""),
    # a survey path under the REMUS 100's actuator limits and lags
    "sea_spline_limits": ("survey_spline", """
[vehicle_model.limits]
preset = "REMUS100"
"""),
}
#: Appended to [controller] (created when the base scenario has none).
SEA_CONTROLLER = {"sea_acoustic_current": 'current_compensation = "estimate"\n'}

NAMES = builtin_names() + sorted(SEA_EXTRA)
CAMPAIGN_NAMES = NAMES if LONG else ["sea_acoustic_current"]
#: the seams that run a scenario again in another way (the reference engine, two processes): every scenario
#: in the long profile; in the short one a single vehicle, a fleet and a survey pair (the networked and the sea
#: scenarios run in every other seam, and in the campaign)
AGAIN_NAMES = NAMES if LONG else ["line", "case2", "survey_lissajous"]
#: the scenarios whose Gauss-Seidel run is drawn (--plot): every one in the long profile; in the short one those
#: above and the network's figures (triggered broadcasts).  The figures cost more than a 3 s run.
PLOT_NAMES = NAMES if LONG else AGAIN_NAMES + ["case1_triggered"]


def _base(name: str) -> tuple:
    """The flags of the scenario's Gauss-Seidel run, which the other seams compare with."""
    return ("--plot",) if name in PLOT_NAMES else ()


def _builtin_text(name: str) -> str:
    return resources.files("auvsync_orchestrator.scenario").joinpath("builtin", f"{name}.toml").read_text(encoding="utf-8")


def _scenario_arg(name: str, folder: Path) -> str:
    """A built-in's name, or the path of a sea variant written from its base scenario's TOML."""
    if name not in SEA_EXTRA:
        return name
    base, extra = SEA_EXTRA[name]
    text = _builtin_text(base)
    if name in SEA_CONTROLLER:
        if "[controller]" in text:
            text = text.replace("[controller]", "[controller]\n" + SEA_CONTROLLER[name], 1)
        else:
            extra += "\n[controller]\n" + SEA_CONTROLLER[name]
    path = folder / f"{name}.toml"
    path.write_text(text + "\n" + extra, encoding="utf-8")
    load_scenario(str(path))  # a variant the scenario rules reject is this module's mistake
    return str(path)


class Figures:
    """Every figure saved during a run, with the data artists of each of its axes."""

    def __init__(self):
        self.saved = {}

    def record(self, fig, path):
        counts = [len(ax.lines) + len(ax.collections) + len(ax.patches) + len(ax.images) for ax in fig.axes]
        self.saved[Path(str(path)).name] = counts


@pytest.fixture(scope="module")
def runs(tmp_path_factory, fmu_dir):
    """``runs(name, *flags)``: the out folder, exit code, stderr and figures of ``auvsync run`` (once per arguments)."""
    root = tmp_path_factory.mktemp("seams")
    done = {}

    def run(name, *flags, capsys=None):
        key = (name, flags)
        if key not in done:
            out = root / f"{name}-{len(done)}"
            figures = Figures()
            original = matplotlib.figure.Figure.savefig

            def savefig(fig, path, *args, **kwargs):
                figures.record(fig, path)
                return original(fig, path, *args, **kwargs)

            matplotlib.figure.Figure.savefig = savefig
            try:
                fmus = [] if "reference" in flags else ["--fmus", str(fmu_dir)]  # (run refuses --fmus without FMUs)
                code = main(["run", _scenario_arg(name, root), "--out", str(out), "--stop-time", str(HORIZON),
                             "--quiet", *fmus, *flags])
            finally:
                matplotlib.figure.Figure.savefig = original
            done[key] = (out, code, figures)
        return done[key]

    return run


def _is_fleet(name: str, folder: Path) -> bool:
    return load_scenario(_scenario_arg(name, folder)).fleet


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _positions(df) -> list:
    return [c for c in df.columns if c.endswith(".x") or c.endswith(".y")]


def _max_position_gap(a, b) -> float:
    assert np.array_equal(a["time"].to_numpy(), b["time"].to_numpy())
    return max(float(np.max(np.abs(a[c].to_numpy() - b[c].to_numpy()))) for c in _positions(a))


def _finite_finals(summary: dict) -> None:
    for key, value in summary["final"].items():
        for x in value if isinstance(value, list) else [value]:
            assert not isinstance(x, float) or math.isfinite(x), (key, value)


def _assert_figures_hold_data(figures: Figures, fleet: bool) -> None:
    assert figures.saved, "no figure saved"
    expected = {"trajectories.png", "speeds.png", "tracking_errors.png"}
    if fleet:
        expected |= {"coordinates.png", "sync_errors.png"}
    assert expected <= set(figures.saved), sorted(figures.saved)
    for name, counts in figures.saved.items():
        assert counts and all(n > 0 for n in counts), f"{name}: axes without data artists {counts}"


# ---------------------------------------------------------------------------------------------------------------
# the co-simulation (Gauss-Seidel), with figures


@pytest.mark.parametrize("name", NAMES)
def test_gauss_seidel_runs_and_plots(name, runs, tmp_path):
    out, code, figures = runs(name, *_base(name))
    assert code == 0
    summary = _summary(out)
    assert summary["status"] == "completed" and summary["master"] == "gauss-seidel"
    _finite_finals(summary)
    df = load_results(out)
    h = summary["step_size"]
    assert len(df) == round(HORIZON / h) + 1 and df["time"].iloc[-1] == pytest.approx(HORIZON, abs=1e-9)
    if name not in PLOT_NAMES:
        assert not figures.saved and not list(out.glob("*.png"))  # drawn only when asked
        return
    _assert_figures_hold_data(figures, _is_fleet(name, tmp_path))
    if (out / "network_events.csv").exists():
        assert any(n.startswith("network_") for n in figures.saved)


# ---------------------------------------------------------------------------------------------------------------
# the reference engine and Jacobi: bounded differences


@pytest.mark.parametrize("name", AGAIN_NAMES)
def test_reference_engine_agrees_with_the_cosimulation(name, runs, tmp_path):
    out, code, figures = runs(name, "--engine", "reference", "--plot")
    assert code == 0
    assert _summary(out)["engine"] == "reference"
    gap = _max_position_gap(load_results(out), load_results(runs(name, *_base(name))[0]))
    assert gap < REFERENCE_BOUND_FOR.get(name, REFERENCE_BOUND), gap
    _assert_figures_hold_data(figures, _is_fleet(name, tmp_path))


#: Jacobi on case2 at the scenario's 0.01 s step diverges (t = 1.17 s: the one-step delay in the torque loop,
#: with vehicle 3 starting 42 m off its path); at 0.005 s it follows Gauss-Seidel.
JACOBI_STEP = {"case2": "0.005"}


@pytest.mark.parametrize("name", AGAIN_NAMES)
def test_jacobi_is_a_one_step_delay_not_another_system(name, runs):
    flags = ("--master", "jacobi") + (("--step", JACOBI_STEP[name]) if name in JACOBI_STEP else ())
    out, code, _ = runs(name, *flags)
    assert code == 0
    assert _summary(out)["master"] == "jacobi"
    jac = load_results(out)
    ref = load_results(runs(name, "--engine", "reference", "--plot")[0])
    if name in JACOBI_STEP:  # rows at the finer step: compare at the reference's times
        jac = jac.iloc[:: round(0.01 / float(JACOBI_STEP[name]))].reset_index(drop=True)
    gap = _max_position_gap(jac, ref)
    assert 1e-9 < gap < JACOBI_BOUND_FOR.get(name, JACOBI_BOUND), gap  # not Gauss-Seidel (a real delay), not another system


def test_jacobi_at_too_large_a_step_fails_cleanly_naming_the_step(runs, capsys):
    out, code, _ = runs("case2", "--master", "jacobi")
    assert code == 1
    summary = _summary(out)
    assert summary["status"] == "failed" and summary["error"]["kind"] == "divergence"
    assert summary["error"]["instance"] == "auv3_ctrl" and "step size" in summary["error"]["message"]
    assert len(load_results(out)) > 50  # the rows before the divergence are kept


# ---------------------------------------------------------------------------------------------------------------
# equal by construction: --jobs, --format csv, --output-interval


@pytest.mark.parametrize("name", AGAIN_NAMES)
def test_jobs_2_gives_the_serial_results_bit_for_bit(name, runs, tmp_path):
    if not _is_fleet(name, tmp_path):
        out, code, _ = runs(name, "--jobs", "2")
        assert code == 2  # refused: one vehicle has nothing to spread
        return
    out, code, figures = runs(name, "--jobs", "2", "--plot")
    assert code == 0
    serial = runs(name, *_base(name))[0]
    a, b = load_results(out), load_results(serial)
    assert list(a.columns) == list(b.columns)
    assert np.array_equal(a.to_numpy(), b.to_numpy())
    sa, sb = _summary(out), _summary(serial)
    assert sa["final"] == sb["final"]
    assert ("network" in sa) == ("network" in sb)
    if "network" in sb:
        assert sa["network"] == sb["network"]  # per-link block included
        assert (out / "network_events.csv").read_bytes() == (serial / "network_events.csv").read_bytes()
    _assert_figures_hold_data(figures, True)
    assert sorted(figures.saved) == sorted(runs(name, *_base(name))[2].saved)


@pytest.mark.parametrize("name", NAMES)
def test_csv_holds_the_parquet_values(name, runs):
    out, code, _ = runs(name, "--format", "csv")
    assert code == 0 and (out / "results.csv").is_file()
    a, b = load_results(out), load_results(runs(name, *_base(name))[0])
    assert list(a.columns) == list(b.columns) and np.array_equal(a.to_numpy(), b.to_numpy())
    assert _summary(out)["final"] == _summary(runs(name, *_base(name))[0])["final"]


@pytest.mark.parametrize("name", NAMES)
def test_output_interval_keeps_a_subset_of_the_same_rows(name, runs):
    out, code, _ = runs(name, "--output-interval", "0.1")
    assert code == 0
    full = load_results(runs(name, *_base(name))[0])
    part = load_results(out)
    assert len(part) == round(HORIZON / 0.1) + 1
    rows = np.searchsorted(full["time"].to_numpy(), part["time"].to_numpy())
    assert np.array_equal(full["time"].to_numpy()[rows], part["time"].to_numpy())
    assert np.array_equal(full.to_numpy()[rows], part.to_numpy())
    fa, fb = _summary(out)["final"], _summary(runs(name, *_base(name))[0])["final"]
    for key in ("u", "u_d", "cross_track_abs_max", "along_track_abs_max", "heading_error_abs_max", "sync_error_abs_max"):
        assert fa.get(key) == fb.get(key), key  # the final row is recorded at any interval


# ---------------------------------------------------------------------------------------------------------------
# a campaign over each kind of scenario


def _cli(argv, env=None):
    done = subprocess.run([sys.executable, "-m", "auvsync_orchestrator", *argv], capture_output=True, text=True, timeout=600,
                          env=None if env is None else dict(os.environ, **env))
    print(done.stdout, done.stderr)
    return done.returncode


@pytest.mark.parametrize("name", CAMPAIGN_NAMES)
def test_a_two_run_campaign_records_every_run_ok(name, runs, tmp_path, fmu_dir):
    scenario = _scenario_arg(name, tmp_path)
    spec = tmp_path / "spec.toml"
    metrics = ["final.cross_track_abs_max", "final.u[0]", "wall_time_s"]
    spec.write_text(f"""
[campaign]
scenario = {json.dumps(scenario)}
stop_time = {HORIZON}
repetitions = 2
seed = 3
timeout_s = 300
[design]
method = "grid"
[parameters]
[metrics]
names = {json.dumps(metrics)}
""")
    out = tmp_path / "campaign"
    assert _cli(["campaign", "run", str(spec), "--out", str(out), "--workers", "2", "--fmus", str(fmu_dir), "--quiet"]) == 0
    records = [r for _, r in sorted(CampaignDir(out).records().items())]  # (the record batches' Parquet files)
    assert len(records) == 2
    assert [r["status"] for r in records] == ["ok", "ok"], [r.get("error") for r in records]
    assert records[0]["seed"] != records[1]["seed"]
    alone = _summary(runs(name, *_base(name))[0])
    text = Path(scenario).read_text() if name in SEA_EXTRA else _builtin_text(name)
    random = "[network]" in text or "gauss_markov" in text  # the tables a campaign seeds per run
    for r in records:
        assert r["summary"]["stop_time"] == pytest.approx(HORIZON)
        if not random:  # a deterministic scenario: the campaign's run is `auvsync run` on the same scenario
            assert r["summary"]["final"] == alone["final"]
        else:  # seeded differently from the built-in, the same system: close to the lone run
            assert r["metrics"]["final.u[0]"] == pytest.approx(alone["final"]["u"][0], abs=0.2)
