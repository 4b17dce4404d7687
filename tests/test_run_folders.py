"""A run's folder loses nothing: refusals touch nothing, foreign files are refused, stopped runs keep a full summary.

* every refusal of ``auvsync run`` (exit 2) comes before anything in ``--out`` is changed;
* a run names what it writes in ``manifest.json``; the next run removes exactly that, and refuses
  (exit 2, naming it) a file it would write that no manifest names;
* every way a run stops (SIGINT, SIGTERM, divergence, an FMU error, a failed step, the watchdog)
  leaves a summary with ``final``, the metrics and ``status``, which ``auvsync.load`` and
  ``auvsync report`` read;
* the folder stands alone: the scenario as run is in it (``scenario.json``), and ``report``,
  ``load`` and a campaign read that copy from anywhere.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

import auvsync
from auvsync_orchestrator import cli
from auvsync_orchestrator.common.errors import RunInterrupted
from auvsync_orchestrator.results import folder

from .test_faults import (
    ROOT,
    faulty_fmu,  # noqa: F401 - the fault-injection FMU (a fixture)
    run_with_fault,
)


def _snapshot(out: Path) -> dict:
    """Every file below ``out``: its bytes and modification time."""
    return {str(p.relative_to(out)): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(out.rglob("*")) if p.is_file()}


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


# --- refusals -----------------------------------------------------------------------------------


REFUSED = [
    (["--jobs", "2"], "--jobs needs a fleet scenario"),
    (["--jobs", "0"], "--jobs must be a whole number from 2 to the number of vehicles (1), got 0"),
    (["--step", "0.013"], "is not a whole number of steps of --step 0.013 s"),
    (["--stop-time", "1e308"], "more than 1e+08"),
    (["--output-interval", "0.015"], "--output-interval 0.015 s must be a whole multiple of the step"),
    (["--fmu-timeout", "1e308"], "--fmu-timeout must be at most"),
]


def test_every_refusal_leaves_the_earlier_run_as_it_was(fmu_dir, tmp_path, capsys):
    out = tmp_path / "keep"
    assert cli.main(["run", "circle", "--stop-time", "0.5", "--out", str(out), "--fmus", str(fmu_dir), "--quiet"]) == 0
    before = _snapshot(out)
    assert {"summary.json", "scenario.json", "manifest.json"} <= set(before) and any(k.startswith("results.parquet") for k in before)
    capsys.readouterr()
    for extra, words in REFUSED:
        code = cli.main(["run", "circle", "--stop-time", "0.5", "--out", str(out), "--fmus", str(fmu_dir), "--quiet", *extra])
        err = capsys.readouterr().err
        assert code == 2, (extra, err)
        assert words in err and len(err.strip().splitlines()) == 1, (extra, err)
        assert _snapshot(out) == before, extra


# --- foreign files and the manifest --------------------------------------------------------------


def test_a_file_the_run_would_write_that_no_run_wrote_is_refused_and_kept(fmu_dir, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    (out / "results.csv").write_text("my,own\n1,2\n")
    (out / "trajectories.png").write_bytes(b"my figure")
    mine = _snapshot(out)
    args = ["run", "circle", "--stop-time", "0.5", "--out", str(out), "--fmus", str(fmu_dir), "--quiet"]
    assert cli.main(args + ["--plot"]) == 2
    err = capsys.readouterr().err
    assert f"{out / 'trajectories.png'}: the run would write this file" in err and len(err.strip().splitlines()) == 1, err
    assert cli.main(args + ["--format", "csv"]) == 2
    assert f"{out / 'results.csv'}: the run would write this file" in capsys.readouterr().err
    assert _snapshot(out) == mine
    # a run that writes none of those names: it runs, and leaves them be
    assert cli.main(args) == 0
    manifest = json.loads((out / "manifest.json").read_text())["files"]
    assert set(manifest) == {"results.parquet", "summary.json", "scenario.json"}
    assert {k: v for k, v in _snapshot(out).items() if k in mine} == mine
    assert {p.name for p in out.iterdir()} == set(mine) | set(manifest) | {"manifest.json"}
    # the next run removes exactly what the manifest names: the user's files stay
    assert cli.main(args[:-1] + ["--no-results-file", "--quiet"]) == 0
    assert {p.name for p in out.iterdir()} == set(mine) | {"summary.json", "scenario.json", "manifest.json"}
    assert {k: v for k, v in _snapshot(out).items() if k in mine} == mine


def test_a_manifest_cannot_name_files_outside_its_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (tmp_path / "precious.txt").write_text("keep")
    (out / ".hidden").write_text("keep")
    (out / "manifest.json").write_text(json.dumps({"files": ["../precious.txt", "/etc/passwd", ".hidden", "..", "summary.json"]}))
    (out / "summary.json").write_text("{}")
    folder.claim(out, ["summary.json"])
    assert (tmp_path / "precious.txt").read_text() == "keep" and (out / ".hidden").read_text() == "keep"
    assert not (out / "summary.json").exists()
    assert json.loads((out / "manifest.json").read_text())["files"] == ["summary.json"]
    (out / "manifest.json").write_text("[1, 2")
    with pytest.raises(folder.FolderError, match=r"manifest.json: not a run's manifest"):
        folder.check(out, ["summary.json"])


def test_a_folder_of_an_earlier_version_is_cleared_as_before(tmp_path):
    """summary.json of a run and no manifest: the files such a run wrote are its."""
    out = tmp_path / "old"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"status": "completed", "engine": "cosim", "scenario": "circle"}))
    (out / "results.csv").write_text("time\n0\n")
    (out / "speeds.png").write_bytes(b"png")
    (out / "notes.txt").write_text("mine")
    folder.claim(out, folder.run_files("parquet", False))
    assert {p.name for p in out.iterdir()} == {"notes.txt", "manifest.json"}


def test_report_html_joins_the_manifest_and_goes_with_the_next_run(fmu_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["run", "line", "--stop-time", "0.5", "--out", str(out), "--fmus", str(fmu_dir), "--quiet"]) == 0
    assert cli.main(["report", str(out)]) == 0
    assert "report.html" in json.loads((out / "manifest.json").read_text())["files"]
    assert cli.main(["run", "line", "--stop-time", "0.5", "--out", str(out), "--fmus", str(fmu_dir), "--quiet"]) == 0
    assert not (out / "report.html").exists()
    capsys.readouterr()


# --- every way a run stops: a full summary ------------------------------------------------------------


def _assert_full_summary(out: Path, status: str, fleet: bool) -> dict:
    """The summary of a stopped run has what a completed one has, from the rows kept; load and report read it."""
    s = _summary(out)
    assert s["status"] == status and "summary_error" not in s, s.get("summary_error")
    assert s["rows"] >= 1 and s["time_reached"] == pytest.approx(s["stop_time"])
    assert s["stop_time"] < s["requested_stop_time"]
    for key in ("u", "u_d", "cross_track_abs_max", "along_track_abs_max", "heading_error_abs_max"):
        assert key in s["final"], key
    assert s["vehicles"] and len(s["final"]["u"]) == len(s["vehicles"]) == s["n_vehicles"]
    assert s["steps"] == round(s["time_reached"] / s["step_size"]) and s["wall_time_s"] > 0.0
    if fleet:
        assert "sync_error_abs_max" in s["final"] and "sync_error_rms_tail" in s["final"] and "consensus" in s
    loaded = auvsync.load(out)
    assert loaded.status == status and len(loaded.results) == s["rows"]
    assert loaded.results.index[-1] == pytest.approx(s["time_reached"])
    assert cli.main(["report", str(out)]) == 0, "report refused a stopped run's folder"
    return s


@pytest.mark.parametrize("sig, engine", [(signal.SIGINT, "cosim"), (signal.SIGTERM, "cosim"), (signal.SIGTERM, "reference")])
def test_an_interrupted_run_writes_a_full_summary(sig, engine, fmu_dir, tmp_path, capsys):
    """The signal is sent by the run's own progress callback, part-way (as a user's Ctrl-C or a scheduler's SIGTERM)."""
    out = tmp_path / "out"

    sent = []

    def progress(done, total):
        if done >= 0.3 * total and not sent:  # (the co-simulation counts steps, the reference engine seconds)
            sent.append(done)
            os.kill(os.getpid(), sig)  # (once: a second signal forces the stop)

    with pytest.raises(RunInterrupted):
        auvsync.run("case1_acoustic", stop_time=20, out=out, engine=engine, progress=progress,
                    **({"fmus": fmu_dir} if engine == "cosim" else {}))
    s = _assert_full_summary(out, "interrupted", fleet=True)
    assert s["signal"] == sig.name and 1.0 < s["time_reached"] < 20.0
    assert "network" in s and s["network"]["transmissions_total"] >= 1  # the packets up to the stop, from the event log
    capsys.readouterr()


def test_a_diverged_run_writes_a_full_summary(fmu_dir, tmp_path, capsys):
    text = (ROOT / "orchestrator" / "scenario" / "builtin" / "case1.toml").read_text()
    path = tmp_path / "diverge.toml"
    path.write_text(text.replace("k3 = 2.0", "k3 = 5000.0").replace("k4 = 1.0", "k4 = 5000.0"))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--fmus", str(fmu_dir), "--stop-time", "1", "--quiet"]) == 1
    s = _assert_full_summary(out, "failed", fleet=True)
    assert s["error"]["kind"] == "divergence"
    capsys.readouterr()


@pytest.mark.parametrize("fault, kind", [("error", "fmu"), ("raise", "fmu"), ("hang", "timeout")],
                         ids=["failed-step", "fmu-error", "watchdog"])
def test_a_failed_run_writes_a_full_summary(fault, kind, faulty_fmu, fmu_dir, tmp_path, monkeypatch, capsys):  # noqa: F811
    from auvsync_orchestrator import run

    monkeypatch.setattr(run, "system", run.system)  # restored after the test
    run_with_fault.add_saboteur(faulty_fmu, fault, 1.0)
    out = tmp_path / "out"
    code = cli.main(["run", "line", "--stop-time", "2", "--step", "0.01", "--quiet", "--out", str(out), "--fmus", str(fmu_dir),
                     "--fmu-timeout", "1"])
    assert code == 1, capsys.readouterr().err
    s = _assert_full_summary(out, "failed", fleet=False)
    assert s["error"]["kind"] == kind and s["error"]["instance"] == "saboteur"
    assert s["time_reached"] == pytest.approx(1.0)
    # the vehicle ran for 1 s at ~1 m/s along the line: its final speed is a real figure, not a placeholder
    assert 0.5 < s["final"]["u"][0] < 1.5
    capsys.readouterr()


# --- the folder stands alone ---------------------------------------------------------------------


def test_the_folder_stands_alone_with_its_scenario(fmu_dir, tmp_path, monkeypatch, capsys):
    """A CLI run of a scenario file started in one folder; the file then gone, report and load from another folder."""
    start = tmp_path / "start"
    start.mkdir()
    text = (ROOT / "orchestrator" / "scenario" / "builtin" / "case1.toml").read_text()
    (start / "mine.toml").write_text(text.replace("k3 = 2.0", "k3 = 2.5"))
    monkeypatch.chdir(start)
    assert cli.main(["run", "mine.toml", "--stop-time", "1", "--out", "run", "--fmus", str(fmu_dir), "--quiet"]) == 0
    (start / "mine.toml").unlink()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    run_dir = start / "run"
    kept = json.loads((run_dir / "scenario.json").read_text())
    assert kept["name"] == "mine" and kept["document"]["gains"]["k3"] == 2.5
    loaded = auvsync.load(run_dir)
    assert loaded.scenario_spec.gains.k3 == 2.5
    assert cli.main(["report", str(run_dir)]) == 0
    page = (run_dir / "report.html").read_text()
    assert "could not be loaded again" not in page and "trajectories.png" in page
    # a campaign over the run's folder varies the scenario it kept
    spec = elsewhere / "c.toml"
    spec.write_text(f'[campaign]\nscenario = "{run_dir}"\nstop_time = 1.0\n[parameters]\n"gains.k3" = [2.5, 3.0]\n')
    from auvsync_orchestrator.campaign.design import scenario_data
    from auvsync_orchestrator.campaign.spec import load_spec

    campaign_spec = load_spec(spec)
    name, base = scenario_data(campaign_spec.scenario)
    assert name == "mine" and base["gains"]["k3"] == 2.5
    capsys.readouterr()


def test_the_api_writes_the_same_scenario_file_as_the_cli(fmu_dir, tmp_path):
    s = auvsync.load_scenario("line").replace({"vehicles[0].u0": np.float64(0.8)})
    r = auvsync.run(s, stop_time=np.float64(0.5), out=tmp_path / "api", fmus=fmu_dir)
    kept = json.loads((r.out / "scenario.json").read_text())
    assert kept["document"]["vehicles"][0]["u0"] == 0.8 and type(kept["document"]["vehicles"][0]["u0"]) is float
    assert auvsync.load(r.out).scenario == s
    assert cli.main(["run", "line", "--stop-time", "0.5", "--out", str(tmp_path / "cli"), "--fmus", str(fmu_dir), "--quiet"]) == 0
    cli_kept = json.loads((tmp_path / "cli" / "scenario.json").read_text())
    assert set(cli_kept) == set(kept) and cli_kept["origin"] == "built-in:line"


# --- the API's own checks ------------------------------------------------------------------------


BAD_API = [
    ({"stop_time": 1e308}, r"stop_time 1e\+308 s in steps of experiment.step_size .* more than 1e\+08"),
    ({"stop_time": 0.505}, r"stop_time 0.505 s is not a whole number of steps of experiment.step_size 0.01 s"),
    ({"stop_time": "5"}, r"stop_time must be a number of seconds, got '5' \(str\)"),
    ({"stop_time": True}, r"stop_time must be a number of seconds, got True \(bool\)"),
    ({"step_size": np.bool_(True)}, r"step_size must be a number of seconds"),
    ({"plot": "no"}, r"plot must be True or False, got 'no' \(str\)"),
    ({"animate": 1}, r"animate must be True or False, got 1 \(int\)"),
    ({"results_file": "yes"}, r"results_file must be True or False"),
    ({"jobs": 2}, r"jobs needs a fleet scenario"),
    ({"jobs": 2.0}, r"jobs must be an integer"),
    ({"fmu_timeout": 1e308}, r"fmu_timeout must be at most"),
    ({"engine": ["cosim"]}, r"engine must be one of"),
    ({"progress": 5}, r"progress must be a function"),
]


@pytest.mark.parametrize("kwargs, message", BAD_API, ids=[next(iter(k)) + "=" + repr(next(iter(k.values()))) for k, _ in BAD_API])
def test_the_api_refuses_bad_arguments_in_its_own_words_before_it_runs(kwargs, message, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(auvsync.RunOptionError, match=message):
        auvsync.run("line", out=out, fmus=tmp_path / "no-fmus", **kwargs)
    assert not out.exists() or not any(out.iterdir())


def test_numpy_numbers_are_numbers(fmu_dir, tmp_path):
    r = auvsync.run("line", stop_time=np.float32(0.5), step_size=np.float64(0.01), output_interval=np.float64(0.1),
                    out=tmp_path, fmus=fmu_dir, fmu_timeout=np.int64(60))
    assert r.status == "completed" and r.summary["stop_time"] == pytest.approx(0.5) and len(r.results) == 6


def test_a_failing_progress_callback_is_reported_after_the_summary(fmu_dir, tmp_path):
    calls = []

    def progress(done, total):
        calls.append(done)
        if done >= 10:
            raise ZeroDivisionError("my callback")

    with pytest.raises(auvsync.ProgressCallbackError, match="ZeroDivisionError: my callback") as info:
        auvsync.run("line", stop_time=2, out=tmp_path, fmus=fmu_dir, progress=progress)
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    ran = info.value.run
    assert ran.status == "completed" and ran.summary["stop_time"] == pytest.approx(2.0) and len(ran.results) == 201
    assert _summary(tmp_path)["status"] == "completed" and calls[-1] >= 10 and calls.count(calls[-1]) == 1


def test_stopped_errors_still_carry_the_rows_kept(fmu_dir, tmp_path):
    """(what the CLI says on stderr: the rows up to the stop)"""
    sent = []

    def progress(done, total):
        if done >= 50 and not sent:
            sent.append(done)
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(RunInterrupted) as info:
        auvsync.run("line", stop_time=5, out=tmp_path, fmus=fmu_dir, progress=progress)
    assert info.value.partial is not None and len(info.value.partial.time) == _summary(tmp_path)["rows"] > 40


# --- smaller defects of a run ---------------------------------------------------------------------


def test_no_results_file_says_what_it_writes_and_the_old_spelling_works(fmu_dir, tmp_path, capsys):
    import contextlib
    import io

    text = io.StringIO()
    with contextlib.redirect_stdout(text), contextlib.suppress(SystemExit):
        cli.main(["run", "--help"])
    help_text = " ".join(text.getvalue().split())
    assert "--no-results-file write no results file" in help_text and "network_events.csv only" in help_text
    assert "--no-results-csv deprecated spelling of --no-results-file" in help_text
    for flag in ("--no-results-file", "--no-results-csv"):
        out = tmp_path / flag.strip("-")
        assert cli.main(["run", "case1_acoustic", "--stop-time", "2", "--out", str(out), "--fmus", str(fmu_dir), "--quiet", flag]) == 0
        assert {p.name for p in out.iterdir()} == {"summary.json", "scenario.json", "network_events.csv", "manifest.json"}
        assert _summary(out)["network"]["transmissions_total"] >= 1
    capsys.readouterr()


def test_fmu_step_time_is_measured_in_every_process_of_a_jobs_run(fmu_dir, tmp_path, capsys):
    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    for out, jobs in ((serial, "1"), (parallel, "2")):
        assert cli.main(["run", "case1", "--stop-time", "5", "--out", str(out), "--fmus", str(fmu_dir), "--quiet", "--jobs", jobs]) == 0
    one, two = _summary(serial), _summary(parallel)
    assert one["final"] == two["final"]  # the same run
    # the time inside doStep, summed over the processes: of the same order as the serial run's (the same calls)
    assert 0.0 < two["fmu_step_time_s"] and 0.2 < two["fmu_step_time_s"] / one["fmu_step_time_s"] < 5.0
    capsys.readouterr()


def test_the_extraction_folders_of_dead_processes_are_removed_at_the_next_start(tmp_path, monkeypatch):
    import subprocess
    import sys
    import tempfile

    from auvsync_orchestrator.common import tempdirs

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    left = scratch / f"auvsync_fmu_{dead.pid}-abc123"  # a SIGKILLed run's extracted FMU
    (left / "binaries").mkdir(parents=True)
    native = scratch / f"auvsync-native-{dead.pid}-xyz"
    native.mkdir()
    alive = scratch / f"auvsync_fmu_{os.getppid()}-def456"  # a process that still runs
    alive.mkdir()
    other = scratch / "auvsync_fmu_notapid"
    other.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    monkeypatch.setattr(tempdirs, "_SWEPT", set())
    made = Path(tempdirs.make("auvsync_fmu_"))
    try:
        assert made.name.startswith(f"auvsync_fmu_{os.getpid()}-") and made.parent == scratch
        assert not left.exists() and not native.exists()
        assert alive.is_dir() and other.is_dir() and made.is_dir()
        assert tempdirs.sweep_dead(str(scratch)) == []  # nothing more: ours and the living's stay
    finally:
        tempdirs.forget(str(made))
