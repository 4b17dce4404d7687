"""No run leaves its extracted FMUs behind (``auvsync_fmu_*``), whichever way it ends (auvsync_orchestrator.common.tempdirs).

Each case runs ``auvsync`` in its own process with ``TMPDIR`` pointed at a
folder of the test, and counts what is left there.  The interrupted run
waits until its folders exist before it is interrupted, which also shows
that they are made under ``TMPDIR``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from auvsync_orchestrator.common import tempdirs

from .test_faults import FAULTY, RUN, faulty_c_fmu  # noqa: F401 - the C test FMU (its hang in native code)

ROOT = Path(__file__).resolve().parent.parent


def _extracted(tmp: Path) -> list:
    """Every ``auvsync_fmu_*`` folder below ``tmp`` (at any depth: a campaign's scratch folders too)."""
    return sorted(str(p) for p in tmp.rglob("auvsync_fmu_*"))


def _env(tmp: Path, **more) -> dict:
    return dict(os.environ, TMPDIR=str(tmp), **more)


def _auvsync(argv, tmp: Path, **popen):
    return subprocess.run([sys.executable, "-m", "auvsync_orchestrator", *argv], capture_output=True, text=True, timeout=300,
                          env=_env(tmp), cwd=ROOT, **popen)


def test_a_run_and_a_failed_run_remove_their_extracted_fmus(fmu_dir, tmp_path):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    ok = _auvsync(["run", "line", "--stop-time", "2", "--out", str(tmp_path / "ok"), "--fmus", str(fmu_dir), "--quiet"], scratch)
    assert ok.returncode == 0, ok.stderr
    assert _extracted(scratch) == []
    # case2 under Jacobi diverges at t = 1.2 s (see test_native): exit 1 with the rows so far
    failed = _auvsync(["run", "case2", "--master", "jacobi", "--stop-time", "2", "--out", str(tmp_path / "failed"),
                       "--fmus", str(fmu_dir), "--quiet"], scratch)
    assert failed.returncode == 1 and "run failed" in failed.stderr, failed.stderr
    assert (tmp_path / "failed" / "summary.json").is_file()
    assert _extracted(scratch) == []


def test_an_interrupted_run_removes_its_extracted_fmus(fmu_dir, tmp_path):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "auvsync_orchestrator", "run", "case1", "--out", str(tmp_path / "out"),
                             "--fmus", str(fmu_dir), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(scratch), cwd=ROOT)
    deadline = time.monotonic() + 120
    while len(_extracted(scratch)) < 3:  # vehicle, controller, sync: unzipped, so the run is loading or stepping
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    time.sleep(0.5)  # into the stepping loop (an interrupt while loading is a stop too, before the first step)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert _extracted(scratch) == []


def test_the_watchdogs_forced_exit_removes_the_extracted_fmus(faulty_c_fmu, fmu_dir, tmp_path):  # noqa: F811
    """A call hung in native code: the watchdog writes the files and ends the process with os._exit(1)."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    cmd = [sys.executable, str(FAULTY / "run_with_fault.py"), str(faulty_c_fmu), "hang_native", "1.0", "--",
           *RUN, "--out", str(tmp_path / "out"), "--fmus", str(fmu_dir), "--fmu-timeout", "1"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT, env=_env(scratch))
    assert done.returncode == 1 and "did not return" in done.stderr, done.stderr
    assert _extracted(scratch) == []


def test_a_campaign_leaves_no_extraction_folder_and_no_scratch(fmu_dir, tmp_path):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    spec = tmp_path / "two.toml"
    spec.write_text('[campaign]\nscenario = "line"\nstop_time = 2.0\nrepetitions = 2\n')
    done = _auvsync(["campaign", "run", str(spec), "--out", str(tmp_path / "c"), "--workers", "2", "--fmus", str(fmu_dir),
                     "--quiet"], scratch)
    assert done.returncode == 0, done.stderr
    assert "2 run: ok 2" in done.stdout
    assert _extracted(scratch) == [] and list(scratch.glob("auvsync-*")) == []


def test_a_killed_campaign_child_leaves_nothing_either(fmu_dir, tmp_path, monkeypatch):
    """A campaign worker killed by a signal cleans nothing up itself; its TMPDIR is its own scratch folder, which the
    supervisor that started it removes when it finds it dead."""
    import tempfile

    psutil = pytest.importorskip("psutil")
    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.execute import execute_run
    from auvsync_orchestrator.campaign.runner import task_for
    from auvsync_orchestrator.campaign.spec import parse_spec

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))  # where execute_run makes the run's scratch folder
    plan = make_plan(parse_spec({"campaign": {"scenario": "case1", "stop_time": 400.0}}))
    task = task_for(plan, plan.runs[0], fmu_dir)
    records = []
    worker = threading.Thread(target=lambda: records.append(execute_run(task)))
    worker.start()
    try:
        deadline = time.monotonic() + 120
        while len(_extracted(scratch)) < 3:
            assert worker.is_alive() and time.monotonic() < deadline, records
            time.sleep(0.05)
        seen = _extracted(scratch)
        assert all(Path(p).parent.name.startswith("auvsync-worker-") for p in seen), seen  # in the worker's scratch
        children = [c for c in psutil.Process().children() if "auvsync_orchestrator.campaign.worker" in " ".join(c.cmdline())]
        assert len(children) == 1, children  # the run's worker (not, say, multiprocessing's resource tracker)
        children[0].send_signal(signal.SIGKILL)
    finally:
        worker.join(timeout=120)
    assert records and records[0]["status"] == "crashed" and records[0]["signal"] == "SIGKILL", records
    assert _extracted(scratch) == [] and list(scratch.iterdir()) == []


def test_remove_all_removes_only_this_process_folders(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(tempdirs, "_OURS", [])
    mine = Path(tempdirs.make("auvsync_fmu_"))
    (mine / "binaries").mkdir()
    theirs = tmp_path / "auvsync_fmu_parent"  # made before a fork, by the parent
    theirs.mkdir()
    tempdirs._OURS.append((os.getpid() + 1, str(theirs)))
    assert mine.stat().st_mode & 0o777 == 0o700
    tempdirs.remove_all()
    assert not mine.exists() and theirs.is_dir()
    assert tempdirs._OURS == [(os.getpid() + 1, str(theirs))]
