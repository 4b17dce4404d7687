"""Honest reports (issue 15, section 6): settling, a reused --out folder, FMU builds, the progress bar, benchmarks."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from auvsync_orchestrator import cli
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.results.network import sync_metrics
from auvsync_orchestrator.run import RUN_FILES
from auvsync_orchestrator.scenario.preflight_network import SETTLED

ROOT = Path(__file__).resolve().parent.parent


def _write_toml(data: dict, path: Path) -> Path:
    import tomli_w

    path.write_text(tomli_w.dumps(data))
    return path


def _builtin(name: str) -> dict:
    return tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text())


# --- settling -----------------------------------------------------------------------------


def test_settling_time_is_the_last_time_above_the_bound_and_none_when_still_above():
    t = np.linspace(0.0, 10.0, 101)
    decaying = np.exp(-t)  # below 1e-2 after t = ln 100 = 4.6 s
    assert sync_metrics(t, decaying)["sync_settling_time_s"] == pytest.approx(4.6)
    assert sync_metrics(t, np.full_like(t, 0.5 * SETTLED))["sync_settling_time_s"] == 0.0  # settled from the start
    assert sync_metrics(t, np.full_like(t, 0.3))["sync_settling_time_s"] is None  # never below
    back_up = np.where(t < 9.95, decaying, 1.0)  # settled once, above again at the end: not settled
    assert sync_metrics(t, back_up)["sync_settling_time_s"] is None


def test_a_run_that_never_settles_reports_null_and_says_not_settled(tmp_path, fmu_dir, capsys):
    """Every packet lost: each vehicle stays at its band's midpoint and the fleet never synchronises."""
    data = _builtin("case1_acoustic")
    data["network"]["loss"] = {"model": "bernoulli", "p": 1.0}
    path = _write_toml(data, tmp_path / "deaf.toml")
    out = tmp_path / "out"
    assert main(["run", str(path), "--stop-time", "4", "--out", str(out), "--fmus", str(fmu_dir), "--quiet"]) == 0
    console = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final"]["sync_settling_time_s"] is None
    assert summary["final"]["sync_error_abs_max"] > 10 * SETTLED
    assert "not settled" in console and "settled at" not in console


# --- a reused --out folder ------------------------------------------------------------------


def test_a_reused_out_folder_keeps_nothing_of_the_earlier_run_and_everything_foreign(tmp_path, fmu_dir, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "mine").mkdir()
    (out / "mine" / "summary.json").write_text("{}")  # one of the run's names, in a folder of the user's
    foreign = {"notes.txt", "mine"}
    args = ["--out", str(out), "--fmus", str(fmu_dir), "--quiet"]
    assert main(["run", "case1_acoustic", "--stop-time", "2", "--plot", *args]) == 0
    first = {p.name for p in out.iterdir()}
    assert {"network_events.csv", "results.parquet", "summary.json", "network_timeline.png", "trajectories.png"} <= first
    manifest = set(json.loads((out / "manifest.json").read_text())["files"])
    assert first - foreign - {"manifest.json"} == manifest, first ^ manifest  # the manifest names all the run wrote
    assert manifest <= set(RUN_FILES), manifest - set(RUN_FILES)  # (which an earlier version's run wrote too)
    assert main(["run", "case1", "--stop-time", "1", "--format", "csv", *args]) == 0
    second = {p.name for p in out.iterdir()}
    assert second == foreign | {"results.csv", "summary.json", "scenario.json", "manifest.json"}, second
    assert (out / "notes.txt").read_text() == "mine" and (out / "mine" / "summary.json").read_text() == "{}"
    assert json.loads((out / "summary.json").read_text())["scenario"] == "case1"
    capsys.readouterr()


# --- a missing FMU is built, and the run says so -----------------------------------------------


def test_a_missing_fmu_is_built_with_a_message_first(tmp_path, fmu_dir, capsys):
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    for name in ("AuvsyncVehicle.fmu", "AuvsyncController.fmu"):  # the sync FMU of 3 vehicles is missing
        (fmus / name).write_bytes((fmu_dir / name).read_bytes())
    assert main(["run", "circle", "--stop-time", "0.5", "--out", str(tmp_path / "a"), "--fmus", str(fmus), "--quiet"]) == 0
    assert "building" not in capsys.readouterr().err  # one vehicle: nothing to build
    assert main(["run", "case2", "--stop-time", "0.5", "--out", str(tmp_path / "b"), "--fmus", str(fmus), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"auvsync: building AuvsyncSync3.fmu into {fmus} (missing or built from other sources)" in err
    assert err.count("building") == 1 and (fmus / "AuvsyncSync3.fmu").is_file()


# --- the progress bar on a terminal only ---------------------------------------------------


class _Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize("terminal", [False, True])
def test_the_progress_bar_is_drawn_on_a_terminal_only(terminal, tmp_path, fmu_dir, monkeypatch, capsys):
    class Eager(cli.ProgressBar):  # drawn from the first step (the real one waits 2 s)
        def __init__(self, stream):
            super().__init__(stream, delay=0.0)
            self.last = -1.0

    monkeypatch.setattr(cli, "ProgressBar", Eager)
    stream = _Terminal() if terminal else io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    assert main(["run", "circle", "--stop-time", "1", "--out", str(tmp_path), "--fmus", str(fmu_dir)]) == 0
    assert ("\r[" in stream.getvalue()) == terminal, stream.getvalue()[:200]
    capsys.readouterr()


# --- the benchmarks write outside the repository and answer --help ---------------------------


BENCHMARKS = sorted(p for p in (ROOT / "benchmarks").glob("*.py") if p.name != "common.py")


@pytest.mark.parametrize("script", BENCHMARKS, ids=lambda p: p.name)
def test_every_benchmark_answers_help_without_running(script, tmp_path):
    def tree():  # the repository's files, ignored ones too (but pytest's own cache)
        listing = subprocess.run(["git", "status", "--porcelain", "--ignored"], cwd=ROOT, capture_output=True, text=True).stdout
        return [line for line in listing.splitlines() if ".pytest_cache" not in line]

    before = tree()
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path), "PYTHONDONTWRITEBYTECODE": "1"}
    done = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=60, cwd=ROOT, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage:") and "--help" in done.stdout
    assert tree() == before  # nothing written into the repository


def test_benchmarks_build_their_fmus_in_the_user_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from common import tree_fmus
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    where = tree_fmus(ROOT)
    assert where.is_dir() and where.is_relative_to(tmp_path / "auvsync" / "benchmarks") and not where.is_relative_to(ROOT)
    assert tree_fmus(ROOT) == where and tree_fmus(ROOT / "benchmarks") != where  # one folder per tree
    text = "\n".join(p.read_text() for p in BENCHMARKS)
    assert 'ROOT / "fmus"' not in text and 'Path("fmus")' not in text and 'root / "fmus"' not in text


@pytest.mark.parametrize("terminal", [False, True])
def test_the_campaign_progress_bar_is_drawn_on_a_terminal_only(terminal, monkeypatch, capsys):
    from types import SimpleNamespace

    from auvsync_orchestrator.campaign.commands import _Bar

    stream = _Terminal() if terminal else io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    bar = _Bar(quiet=False)
    bar.started(SimpleNamespace(total=3, skipped=0, scheduler=None, dashboard=None), 3)
    bar.finished({"status": "ok"})
    bar.closed()
    assert "campaign: 3 runs" in stream.getvalue()  # the one-line notice is there either way
    assert ("1/3" in stream.getvalue()) == terminal, stream.getvalue()
