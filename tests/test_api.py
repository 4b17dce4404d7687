"""``import auvsync``: run, load, load_scenario + replace, campaign, against the CLI's own results.

Short horizons (2-20 s of simulated time) keep every test to seconds.  The
co-simulation's results are compared exactly between the API and the CLI
and between ``jobs=1`` and ``jobs=2``: the same FMI calls on equal inputs.
"""

from __future__ import annotations

import ast
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import auvsync
from auvsync_orchestrator import cli
from auvsync_orchestrator.api import options, runs
from auvsync_orchestrator.run import RUN_FILES
from auvsync_orchestrator.scenario import builtin_text

ROOT = Path(__file__).resolve().parent.parent
#: the summary's entries that time the run (they differ between any two runs)
TIMINGS = {"wall_time_s", "fmu_step_time_s"}


def _same_summary(a: dict, b: dict) -> None:
    assert {k: v for k, v in a.items() if k not in TIMINGS} == {k: v for k, v in b.items() if k not in TIMINGS}


def test_import_auvsync_from_a_folder_outside_the_repository(tmp_path):
    """The one-liner of the issue, from a folder that is not the repository: a run of 501 rows into ./runs/."""
    code = ("import auvsync; r = auvsync.run('circle', stop_time=5); print(len(r.results), r.summary['final']); "
            "print(r.out)")
    env = {k: v for k, v in os.environ.items() if k != options.FMU_DIR_ENV}
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    first, out = done.stdout.strip().splitlines()
    rows, final = first.split(" ", 1)
    assert int(rows) == 501  # 0 to 5 s in steps of 0.01 s
    final = ast.literal_eval(final)  # (the repr of a dict of floats, lists and strings)
    assert final["u"] == [pytest.approx(1.0, abs=0.05)] and 0 < final["cross_track_abs_max"] < 1.0
    out = Path(out)
    assert out.parent == tmp_path / "runs" and out.name.startswith("circle-")
    assert (out / "summary.json").is_file() and (out / "results.parquet").is_dir() and (out / "scenario.json").is_file()
    assert not (ROOT / "runs").exists()


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_run_then_load_gives_the_same_run(fmt, tmp_path, fmu_dir):
    r = auvsync.run("line", stop_time=3, out=tmp_path / "a", fmus=fmu_dir, format=fmt, output_interval=0.05)
    assert r.out == tmp_path / "a" and r.status == "completed"
    assert r.results.index.name == "time" and len(r.results) == 61 and r.results.index[-1] == pytest.approx(3.0)
    assert {"auv1.x", "auv1.u", "auv1_ctrl.y_e"} <= set(r.results.columns) and "time" not in r.results.columns
    loaded = auvsync.load(tmp_path / "a")
    pd.testing.assert_frame_equal(loaded.results, r.results, check_exact=True)
    assert loaded.summary == r.summary == json.loads((tmp_path / "a" / "summary.json").read_text())
    assert loaded.scenario == r.scenario and loaded.scenario.source == "built-in:line"
    assert "line [cosim, gauss-seidel] completed, t = 3 s" in repr(loaded) and str(tmp_path / "a") in repr(loaded)
    # the results the summary reads: its final cross-track error is the recorded column's last |y_e|
    assert abs(r.results["auv1_ctrl.y_e"].iloc[-1]) == pytest.approx(r.summary["final"]["cross_track_abs_max"], rel=1e-12)


def test_a_run_without_results_file_keeps_its_rows_in_memory(tmp_path, fmu_dir):
    r = auvsync.run("circle", stop_time=2, out=tmp_path, fmus=fmu_dir, results_file=False)
    assert len(r.results) == 201 and not (tmp_path / "results.parquet").exists()
    with pytest.raises(auvsync.NotARunError, match="kept no results file"):
        _ = auvsync.load(tmp_path).results


def test_load_refuses_what_is_not_a_run(tmp_path):
    with pytest.raises(auvsync.NotARunError, match="no such folder"):
        auvsync.load(tmp_path / "nowhere")
    with pytest.raises(auvsync.NotARunError, match=r"not a run folder \(no summary.json"):
        auvsync.load(tmp_path)
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(auvsync.NotARunError, match="not a readable summary"):
        auvsync.load(tmp_path)
    (tmp_path / "summary.json").write_text('{"a": 1}')
    with pytest.raises(auvsync.NotARunError, match="not the summary of a run"):
        auvsync.load(tmp_path)
    (tmp_path / "f").write_text("x")
    with pytest.raises(auvsync.NotARunError, match="not a folder"):
        auvsync.load(tmp_path / "f")


def _toml_error(tmp_path, old: str, new: str) -> str:
    """The message of the built-in case1_acoustic with one line of its TOML changed, loaded from a file."""
    text = builtin_text("case1_acoustic")
    assert old in text
    path = tmp_path / "changed.toml"
    path.write_text(text.replace(old, new))
    with pytest.raises(auvsync.ScenarioError) as err:
        auvsync.load_scenario(path)
    return str(err.value)


def test_replace_is_validated_as_a_toml_file_is(tmp_path):
    base = auvsync.load_scenario("case1_acoustic")
    assert base["network.slot"] == 5.0 and base["vehicles[*].rho"] == [5.0, 10.0, 15.0, 20.0]
    for change, old, new, words in (
        ({"network.slot": -1.0}, "slot = 5.0 ", "slot = -1.0 ", "network.slot: must be > 0, got -1.0"),
        ({"network.slot": 4.0}, "slot = 5.0 ", "slot = 4.0 ", "network.slot: 4 s cannot hold one packet"),
        ({"network.slott": 6.0}, "slot = 5.0 ", "slott = 6.0 ", "network.slott: unknown field (did you mean 'slot'?)"),
        ({"vehicles[2].path.R": 0.0}, "R = 15.0 ", "R = 0.0 ", "vehicles[2].path.R: must be > 0"),
    ):
        with pytest.raises(auvsync.ScenarioError) as err:
            base.replace(change)
        assert words in str(err.value)
        assert str(err.value) == _toml_error(tmp_path, old, new)  # word for word what a TOML file gets
    with pytest.raises(auvsync.ScenarioError, match=r"network.loss.p: a probability must lie in \[0, 1\], got 1.5"):
        base.replace(network={"loss": {"p": 1.5}})
    with pytest.raises(auvsync.ScenarioError, match=r"replace 'vehicles\[7\].u0': index 7 is out of range; vehicles has 4"):
        base.replace({"vehicles[7].u0": 1.0})
    with pytest.raises(KeyError, match="network.payload"):
        base["network.payload"]


def test_replace_changes_a_copy_nested_tables_merged(tmp_path):
    base = auvsync.load_scenario("case1_acoustic")
    changed = base.replace({"network.slot": 8.0}, network={"loss": {"p": 0.1}}, experiment={"stop_time": 30.0})
    assert base.spec.network.slot == 5.0 and base["network.loss.p"] == 0.2  # the original is not changed
    assert changed.spec.network.slot == 8.0 and changed["network.loss"] == {"model": "bernoulli", "p": 0.1}
    assert changed["network.mac"] == "tdma" and changed.spec.experiment.stop_time == 30.0  # the rest of the tables kept
    assert changed.source == "built-in:case1_acoustic + replace(network, experiment, network.slot)"
    every = base.replace({"vehicles[*].u0": 1.5})
    assert [v.u0 for v in every.spec.vehicles] == [1.5] * 4
    assert auvsync.load_scenario(changed.to_json(tmp_path / "s.json")) == changed
    with pytest.raises(auvsync.ScenarioError, match="no built-in scenario of that name .did you mean 'case1'"):
        auvsync.load_scenario("cas1")


def test_run_options_are_checked_and_named(tmp_path, fmu_dir):
    out = tmp_path / "out"
    for kwargs, words in (
        ({"jobs": 2, "master": "jacobi"}, "jobs runs the gauss-seidel master only, not master jacobi"),
        ({"engine": "reference", "fmus": fmu_dir}, "fmus is for engine cosim"),
        ({"engine": "reference", "fmu_timeout": 3.0}, "fmu_timeout is for engine cosim"),
        ({"stop_time": -1.0}, "stop_time must be a positive finite number, got -1.0"),
        ({"step_size": math.inf}, "step_size must be a positive finite number"),
        ({"engine": "euler"}, "engine must be one of ['cosim', 'reference'], got 'euler'"),
        ({"format": "xlsx"}, "format must be one of ['parquet', 'csv']"),
        ({"results_file": False, "format": "csv"}, "format needs the results file, which results_file=False leaves out"),
    ):
        with pytest.raises(auvsync.RunOptionError) as err:
            auvsync.run("line", out=out, **kwargs)
        assert words in str(err.value), err.value
    assert not out.exists()  # nothing run, nothing written
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(auvsync.RunOptionError, match="out .*file: not a folder"):
        auvsync.run("line", out=a_file, fmus=fmu_dir)
    with pytest.raises(auvsync.RunOptionError, match=r"^output_interval 0.015 s must be a whole multiple of the step 0.01 s$"):
        auvsync.run("line", out=out, fmus=fmu_dir, output_interval=0.015)  # (the pipeline's check, in the API's words)
    with pytest.raises(auvsync.ScenarioError, match="no built-in scenario"):
        auvsync.run("no-such-scenario", out=out)
    with pytest.raises(TypeError):
        auvsync.run("line", stop=3)  # an unknown option is a Python error, not ignored


def test_networked_run_with_two_jobs_equals_one_job(tmp_path, fmu_dir):
    s = auvsync.load_scenario("case1_acoustic").replace({"network.slot": 4.5})
    one = auvsync.run(s, stop_time=20, out=tmp_path / "one", fmus=fmu_dir, output_interval=0.1)
    two = auvsync.run(s, stop_time=20, out=tmp_path / "two", fmus=fmu_dir, output_interval=0.1, jobs=2)
    pd.testing.assert_frame_equal(one.results, two.results, check_exact=True)
    assert one.summary["network"] == two.summary["network"] and one.summary["network"]["transmissions_total"] > 0
    assert one.summary["source"] == "built-in:case1_acoustic + replace(network.slot)"
    assert (tmp_path / "two" / "network_events.csv").read_text() == (tmp_path / "one" / "network_events.csv").read_text()
    error = one.sync_error()
    assert error.iloc[-1] == pytest.approx(one.summary["final"]["sync_error_abs_max"], rel=1e-12)
    assert error.iloc[0] > 0.5 > error.iloc[-1] > 0  # the fleet starts apart and closes in (4 circles, s_e0 = 5 m)
    loaded = auvsync.load(tmp_path / "two")
    assert loaded.scenario.spec.network.slot == 4.5  # the changed scenario, from the folder's scenario.json
    paths = loaded.plot(tmp_path / "figures")
    assert {p.name for p in paths} >= {"sync_errors.png", "network_timeline.png", "network_sync.png"}
    assert all(p.stat().st_size > 1000 for p in paths)


def test_api_and_cli_give_the_same_run(tmp_path, fmu_dir, capsys):
    code = cli.main(["run", "case1_acoustic", "--stop-time", "10", "--quiet", "--out", str(tmp_path / "cli"), "--fmus", str(fmu_dir)])
    assert code == 0
    assert "network (tdma)" in capsys.readouterr().out
    api = auvsync.run("case1_acoustic", stop_time=10, out=tmp_path / "api", fmus=fmu_dir)
    from_cli = auvsync.load(tmp_path / "cli")
    pd.testing.assert_frame_equal(api.results, from_cli.results, check_exact=True)
    _same_summary(api.summary, from_cli.summary)
    # the CLI keeps the scenario as the API does, in one format
    kept = {d: json.loads((tmp_path / d / runs.SCENARIO_FILE).read_text()) for d in ("cli", "api")}
    assert kept["cli"] == kept["api"] and from_cli.scenario == api.scenario
    assert from_cli.scenario.source == "built-in:case1_acoustic"
    reference = auvsync.run("case1_acoustic", stop_time=10, out=tmp_path / "ref", engine="reference")
    assert reference.summary["engine"] == "reference" and reference.summary["master"] is None
    # the oracle: the reference engine's ODE and the co-simulation agree to the step's accuracy
    assert reference.summary["final"]["u"] == pytest.approx(api.summary["final"]["u"], abs=2e-3)


def test_plot_writes_the_figures_of_run_plot(tmp_path, fmu_dir):
    auvsync.run("line", stop_time=2, out=tmp_path, fmus=fmu_dir, plot=True)
    names = {p.name for p in tmp_path.glob("*.png")}
    assert {"trajectories.png", "speeds.png", "tracking_errors.png"} <= names
    again = auvsync.load(tmp_path).plot(tmp_path / "again")
    assert {p.name for p in again} == names and all(p.parent == tmp_path / "again" for p in again)


def test_where_the_fmus_and_the_results_go(tmp_path, monkeypatch):
    monkeypatch.delenv(options.FMU_DIR_ENV, raising=False)
    assert options.default_fmu_dir() == ROOT / "fmus"  # a source checkout: the CLI's folder
    monkeypatch.setattr(options, "is_checkout", lambda: False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    if sys.platform not in ("win32", "darwin"):
        assert options.default_fmu_dir() == tmp_path / "cache" / "auvsync" / "fmus"
    monkeypatch.setenv(options.FMU_DIR_ENV, str(tmp_path / "mine"))
    assert options.default_fmu_dir() == tmp_path / "mine"
    first, second = options.default_out("line", tmp_path), options.default_out("line", tmp_path)
    assert first.parent == second.parent == tmp_path / "runs" and second != first and first.is_dir() and second.is_dir()
    assert first.name.startswith("line-") and len(first.name) == len("line-YYYYmmdd-HHMMSS")
    assert runs.SCENARIO_FILE in RUN_FILES  # cleared by the next run into that folder


def test_fmus_are_built_on_first_use_outside_a_checkout(tmp_path, monkeypatch):
    monkeypatch.delenv(options.FMU_DIR_ENV, raising=False)
    monkeypatch.setattr(options, "is_checkout", lambda: False)
    monkeypatch.setattr(options, "cache_dir", lambda: tmp_path / "cache")
    r = auvsync.run("line", stop_time=2, out=tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "cache" / "fmus").glob("*.fmu")) == ["AuvsyncController.fmu", "AuvsyncVehicle.fmu"]
    assert len(r.results) == 201


CAMPAIGN = """
[campaign]
scenario = "line"
stop_time = 2.0
seed = 3
[design]
method = "grid"
[parameters]
"gains.k1" = [0.5, 2.0]
[metrics]
names = ["final.along_track_abs_max"]
"""


def test_campaign_through_the_api_matches_single_runs(tmp_path, fmu_dir):
    spec = tmp_path / "c.toml"
    spec.write_text(CAMPAIGN)
    code = ("import json, sys, auvsync; c = auvsync.campaign(sys.argv[1], workers=1, fmus=sys.argv[2]); "
            "print(json.dumps(c.results[['gains.k1', 'status', 'final.along_track_abs_max']].to_dict(orient='records'))); print(c.out)")
    done = subprocess.run([sys.executable, "-c", code, str(spec), str(fmu_dir)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    table, out = done.stdout.strip().splitlines()[-2:]
    assert Path(out) == tmp_path / "runs" / "campaign-c" and (Path(out) / "summary.md").is_file()
    rows = json.loads(table)
    assert [r["gains.k1"] for r in rows] == [0.5, 2.0] and all(r["status"] == "ok" for r in rows)
    base = auvsync.load_scenario("line")
    for row in rows:
        single = auvsync.run(base.replace({"gains.k1": row["gains.k1"]}), stop_time=2.0, out=tmp_path / "single", fmus=fmu_dir)
        assert row["final.along_track_abs_max"] == single.summary["final"]["along_track_abs_max"]
    assert rows[0]["final.along_track_abs_max"] > 10 * rows[1]["final.along_track_abs_max"]  # k1: the along-track gain
    with pytest.raises(auvsync.CampaignError, match="workers must be an integer >= 1"):
        auvsync.campaign(spec, workers=0)


def test_a_scenario_from_a_dict_or_a_validated_spec_runs(tmp_path, fmu_dir):
    from auvsync_orchestrator.scenario import load_scenario as load_spec

    data = auvsync.load_scenario("line").data
    data["experiment"]["stop_time"] = 1.0
    mine = auvsync.Scenario.from_dict(data, name="my_line")
    assert mine.source == "dict:my_line" and "my_line" in repr(mine)
    by_dict = auvsync.run(mine, out=tmp_path / "dict", fmus=fmu_dir)
    by_spec = auvsync.run(load_spec("line"), stop_time=1.0, out=tmp_path / "spec", fmus=fmu_dir)
    pd.testing.assert_frame_equal(by_dict.results, by_spec.results, check_exact=True)
    assert by_dict.summary["scenario"] == "my_line" and len(by_dict.results) == 101
    assert not (tmp_path / "spec" / runs.SCENARIO_FILE).exists()  # a validated spec is not a document to keep
    with pytest.raises(auvsync.ScenarioError, match="experiment.stop_time: must be > 0"):
        auvsync.Scenario.from_dict({**data, "experiment": {**data["experiment"], "stop_time": 0}})
    with pytest.raises(TypeError, match="scenario must be a built-in name, a path or a Scenario"):
        auvsync.run(42)


def test_a_loaded_run_animates_as_the_cli_does(tmp_path):
    """Run.animate of a loaded run writes the GIF run --animate writes: 240 frames over 12 s, the fleet moving."""
    from PIL import Image

    import auvsync

    run = auvsync.run("case2", stop_time=4, out=tmp_path / "run")
    written = auvsync.load(run.out).animate(tmp_path / "anim", mp4=False)
    assert [p.name for p in written] == ["fleet.gif"]
    with Image.open(written[0]) as gif:
        frames = gif.n_frames
        durations = []
        for k in range(frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
        gif.seek(0)
        first = gif.convert("RGB").tobytes()
        gif.seek(frames - 1)
        last = gif.convert("RGB").tobytes()
    assert frames >= 150 and 10_000 <= sum(durations) <= 20_000
    assert first != last
