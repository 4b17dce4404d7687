"""Long-lived campaign workers: a run in a worker is `auvsync run` byte for byte; a killed worker is replaced.

A worker (auvsync_orchestrator.campaign.worker) runs run after run in one process, its FMU instances reset
between runs.  Its results must be those of the same run in a fresh process, file for file, for the
C and the Python FMUs, after other runs in the same worker; a worker that dies during a run costs
that run only.  The records go to Parquet batches, and a resume runs exactly the runs without one.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path

import pandas as pd
import pytest

from auvsync_orchestrator.campaign.batches import BatchWriter, batch_files, read_batch
from auvsync_orchestrator.campaign.records import CampaignDir
from auvsync_orchestrator.campaign.supervisor import Supervisor
from auvsync_orchestrator.campaign.toml_write import dumps

#: the fields of summary.json that measure the wall clock, not the run: they differ between any two runs
TIME_DEPENDENT = ("wall_time_s", "fmu_step_time_s")
STOP = 10.0


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    """The session's FMU folder: its Python FMUs and the C ones of a fleet of 4 (c/), built on first use under the folder's lock."""
    from auvsync_orchestrator.fmus.system import fmu_paths

    fmu_paths(fmu_dir, 4, impl="c")
    return fmu_dir


def _scenario(folder: Path, k1: float) -> Path:
    """case1_acoustic (a lossy TDMA network: the sync FMU's random streams and event log) with gain k1."""
    data = tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / "case1_acoustic.toml").read_text())
    data["gains"]["k1"] = k1
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"k1_{k1:g}.toml"
    path.write_text(dumps(data), encoding="utf-8")
    return path


def _files(folder: Path) -> dict:
    """Every file of a run's folder (relative path -> bytes), summary.json with its wall-clock figures blanked."""
    out = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        data = path.read_bytes()
        if path.name == "summary.json":
            for key in TIME_DEPENDENT:
                data, n = re.subn(rb'("' + key.encode() + rb'": )[-+0-9.eE]+', rb"\1null", data)
                assert n == 1, (key, n)
        out[path.relative_to(folder).as_posix()] = data
    return out


@pytest.mark.parametrize("impl", ["c", "python"])
def test_a_run_in_a_long_lived_worker_is_auvsync_run_byte_for_byte(impl, fmus, tmp_path):
    first, other = _scenario(tmp_path / "s", 1.0), _scenario(tmp_path / "s", 2.5)

    def args(scenario, out):
        return [str(scenario), "--stop-time", str(STOP), "--out", str(out), "--fmus", str(fmus), "--quiet", "--impl", impl]

    sup = Supervisor()
    try:
        outcomes = [sup.run(args(s, tmp_path / f"worker{k}"), 300) for k, s in enumerate((first, other, first))]
    finally:
        sup.stop()
    assert [o.state for o in outcomes] == ["done"] * 3 and [o.returncode for o in outcomes] == [0] * 3, outcomes
    assert len({o.pid for o in outcomes}) == 1 and [o.started for o in outcomes] == [True, False, False]
    # the third run used the instances of the first two, reset: 3 x 4 vehicles + controllers + the sync FMU
    assert outcomes[0].reply["created"] == 9 and outcomes[2].reply["created"] == 9 and outcomes[2].reply["reused"] == 18
    # the same runs, each in a fresh process: `auvsync run` (through the campaign's one-run child, which ends with os._exit)
    for k, scenario in ((0, first), (1, other)):
        done = subprocess.run([sys.executable, "-m", "auvsync_orchestrator.campaign.child", "--", *args(scenario, tmp_path / f"alone{k}")],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
    alone, alone_other = _files(tmp_path / "alone0"), _files(tmp_path / "alone1")
    assert {"summary.json", "network_events.csv", "scenario.json", "manifest.json"} <= set(alone)
    assert any(name.startswith("results.parquet") for name in alone)
    assert _files(tmp_path / "worker0") == alone
    assert _files(tmp_path / "worker2") == alone  # after another run in the same instances
    assert _files(tmp_path / "worker1") == alone_other
    assert alone["summary.json"] != alone_other["summary.json"]  # (the gain changes the run: the comparison can fail)
    summary = json.loads(alone["summary.json"])
    assert summary["impl"] == impl and summary["network"]["transmissions_total"] > 0


def test_a_run_that_ends_its_worker_ends_only_that_worker(fmus, tmp_path, monkeypatch):
    """A crash, a hang past its timeout and the address-space limit each cost one run; the next run gets a new worker."""
    monkeypatch.setenv("AUVSYNC_TEST_HOOKS", str(tmp_path))
    scenario = _scenario(tmp_path / "s", 1.0)
    args = [str(scenario), "--stop-time", "2", "--out", str(tmp_path / "out"), "--fmus", str(fmus), "--quiet", "--impl", "c",
            "--no-results-file"]
    sup = Supervisor(memory_mb=2048)
    try:
        ok = sup.run(args, 120)
        crashed = sup.run(args, 120, "crash")
        after_crash = sup.run(args, 120)
        start = time.monotonic()
        hung = sup.run(args, 3, "hang")
        waited = time.monotonic() - start
        swollen = sup.run(args, 120, "swell")
        last = sup.run(args, 120)
    finally:
        sup.stop()
    assert ok.state == "done" and ok.returncode == 0
    assert crashed.state == "died" and crashed.returncode == -signal.SIGSEGV and crashed.pid == ok.pid
    assert after_crash.state == "done" and after_crash.started and after_crash.pid != ok.pid
    assert hung.state == "timeout" and hung.returncode == -signal.SIGKILL and 3.0 <= waited < 30
    assert swollen.state == "done" and swollen.returncode == 70 and "MemoryError" in swollen.stderr
    assert last.state == "done" and last.returncode == 0 and last.started and last.pid != swollen.pid
    assert sup.starts == 4 and sup.replaced == 3  # (the swollen worker replied, then left)


def _descendants(root: int) -> dict:
    """pid -> command line of every process below ``root`` (read from /proc)."""
    parents, cmdlines = {}, {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdlines[int(entry.name)] = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")
        except OSError:
            continue
        parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out = {}
    for pid in parents:
        p = pid
        while p in parents and p != root and p > 1:
            p = parents[p]
        if p == root and pid != root:
            out[pid] = cmdlines[pid]
    return out


CAMPAIGN = """
[campaign]
scenario = "case1"
stop_time = 30.0
seed = 5
impl = "c"
timeout_s = 120
[parameters]
"gains.k1" = {{ range = [0.5, 2.0], num = {n} }}
[metrics]
names = ["final.sync_error_abs_max"]
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_worker_killed_mid_campaign_is_replaced_and_its_run_recorded(fmus, tmp_path):
    spec = tmp_path / "kill.toml"
    spec.write_text(CAMPAIGN.format(n=24))
    out = tmp_path / "kill"
    proc = subprocess.Popen([sys.executable, "-m", "auvsync_orchestrator", "campaign", "run", str(spec), "--out", str(out), "--workers", "2",
                             "--fmus", str(fmus), "--quiet", "--no-dashboard"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    victim = None
    deadline = time.monotonic() + 240
    try:
        while victim is None:  # the first worker seen once two are running (each has run or is running a run)
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            workers = [pid for pid, cmd in _descendants(proc.pid).items() if "auvsync_orchestrator.campaign.worker" in cmd]
            if len(workers) == 2:
                time.sleep(2.0)  # a few runs in
                victim = min(workers)
                os.kill(victim, signal.SIGKILL)
            time.sleep(0.05)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    assert "24 runs, 0 skipped (done before), 24 run: crashed 1, ok 23" in stdout, (stdout, stderr)
    records = CampaignDir(out).records()
    assert len(records) == 24
    killed = [r for r in records.values() if r["status"] != "ok"]
    assert len(killed) == 1 and killed[0]["status"] == "crashed" and killed[0]["signal"] == "SIGKILL", killed
    assert killed[0]["worker_pid"] == victim and killed[0]["returncode"] == -signal.SIGKILL
    pids = {r["worker_pid"] for r in records.values() if r["status"] == "ok"}
    new = pids - set(workers)
    assert len(new) == 1 and pids - new <= set(workers)  # one worker replaced the victim; the other ran on
    started = [r for r in records.values() if r["worker_pid"] in new and r["worker_started"]]
    assert len(started) == 1 and started[0]["status"] == "ok"  # started by its first run
    assert all(r["metrics"]["final.sync_error_abs_max"] > 0 for r in records.values() if r["status"] == "ok")


def test_batches_are_whole_and_a_resume_runs_exactly_the_runs_without_a_record(fmus, tmp_path):
    spec = tmp_path / "resume.toml"
    spec.write_text(CAMPAIGN.format(n=8).replace("stop_time = 30.0", "stop_time = 5.0"))
    out = tmp_path / "resume"
    cmd = [sys.executable, "-m", "auvsync_orchestrator", "campaign", "run", str(spec), "--out", str(out), "--workers", "2", "--fmus", str(fmus),
           "--quiet", "--no-dashboard"]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    store = CampaignDir(out)
    records = store.records()
    assert sorted(records) == [f"r{i:06d}" for i in range(8)] and {r["status"] for r in records.values()} == {"ok"}
    table = pd.read_parquet(out / "records")  # every batch, one table: the records and their metric column
    assert sorted(table["run_id"]) == sorted(records) and (table["metrics.final.sync_error_abs_max"] > 0).all()
    # as if the campaign had been killed with the batch of five runs in flight: only three runs recorded
    kept = [records[f"r{i:06d}"] for i in (0, 3, 6)]
    for path in batch_files(store.records_dir):
        path.unlink()
    writer = BatchWriter(store.records_dir, ["final.sync_error_abs_max"])
    for record in kept:
        writer.add(record)
    writer.flush()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "8 runs, 3 skipped (done before), 5 run: ok 5" in again.stdout
    batches = batch_files(store.records_dir)
    assert batches[0].name == "batch-000001.parquet" and read_batch(batches[0]) == kept  # the three kept, untouched
    rerun = [r["run_id"] for path in batches[1:] for r in read_batch(path)]
    assert sorted(rerun) == [f"r{i:06d}" for i in (1, 2, 4, 5, 7)]  # each run without a record, once
    after = store.records()
    assert all(after[r["run_id"]] == r for r in kept)
    for run_id in rerun:  # the same runs again: the same metrics (every run is deterministic)
        assert after[run_id]["metrics"] == records[run_id]["metrics"]
    assert not list(store.records_dir.glob(".*.tmp"))


def test_a_batch_is_written_when_full_or_old_and_never_half(tmp_path):
    now = [0.0]
    writer = BatchWriter(tmp_path, ["m"], runs=3, seconds=10.0, clock=lambda: now[0])
    records = [{"run_id": f"r{i:06d}", "index": i, "status": "ok" if i % 2 == 0 else "failed", "error": None if i % 2 == 0 else "x",
                "elapsed_s": 0.5, "metrics": {"m": float(i)} if i % 2 == 0 else {}, "seed": (1 << 64) - 1} for i in range(5)]
    assert [writer.add(r) for r in records[:2]] == [None, None]
    assert writer.add(records[2]).name == "batch-000001.parquet"  # full
    assert writer.add(records[3]) is None
    now[0] = 10.0
    assert writer.add(records[4]).name == "batch-000002.parquet"  # its first record waited 10 s
    assert writer.flush() is None
    assert [r for p in batch_files(tmp_path) for r in read_batch(p)] == records  # the 64-bit seed too
    table = pd.read_parquet(tmp_path)
    assert list(table["metrics.m"].isna()) == [False, True, False, True, False] and table["metrics.m"].sum() == 6.0
    assert BatchWriter(tmp_path, ["m"]).next_number == 3  # a resumed campaign numbers its batches on
    assert sorted(p.name for p in tmp_path.iterdir()) == ["batch-000001.parquet", "batch-000002.parquet"]


def test_the_worker_of_an_ended_thread_is_stopped_at_the_next_request(tmp_path):
    """A thread that ran runs and ended leaves its worker idle; the next request for a supervisor, from any
    thread, stops it (an in-process pool of threads would otherwise keep one worker per thread it ever had)."""
    import threading

    from auvsync_orchestrator.campaign import supervisor

    got = []
    thread = threading.Thread(target=lambda: got.append(supervisor.supervisor_for(0, str(tmp_path))))
    thread.start()
    thread.join()
    (ended,) = got
    outcome = ended.run(["--help"], timeout_s=120)
    assert outcome.state == "done" and ended.alive(), outcome
    proc, scratch = ended.proc, ended.scratch
    mine = supervisor.supervisor_for(0, str(tmp_path))
    try:
        assert mine is not ended and not ended.alive() and proc.poll() is not None and not Path(scratch).exists()
    finally:
        supervisor.stop_all()


def test_an_fmu_file_is_compared_with_the_sources_once_while_checked_once_and_again_when_it_changes(tmp_path, monkeypatch):
    from auvsync_orchestrator.fmus import build, system

    fmu = tmp_path / build.VEHICLE.file_name
    fmu.write_bytes(b"an FMU file")
    asked = []
    monkeypatch.setattr(build, "is_current", lambda spec, path: asked.append(path) or True)
    monkeypatch.setattr(system, "_FOUND_CURRENT", set())
    for _ in range(3):  # outside: the sources are read at every check
        assert system.fmu_is_current(tmp_path, build.VEHICLE)
    assert len(asked) == 3
    asked.clear()
    with system.sources_checked_once():
        for _ in range(3):
            assert system.fmu_is_current(tmp_path, build.VEHICLE)
        assert len(asked) == 1
        os.utime(fmu, ns=(fmu.stat().st_atime_ns, fmu.stat().st_mtime_ns + 1_000_000))  # the file changed: checked again
        assert system.fmu_is_current(tmp_path, build.VEHICLE) and len(asked) == 2
        fmu.unlink()
        assert not system.fmu_is_current(tmp_path, build.VEHICLE) and len(asked) == 2  # (missing: not current, nothing read)
    fmu.write_bytes(b"an FMU file")
    assert system.fmu_is_current(tmp_path, build.VEHICLE, once=True) and len(asked) == 3  # once=True: the Dask worker's check
    assert system.fmu_is_current(tmp_path, build.VEHICLE, once=True) and len(asked) == 3
    monkeypatch.setattr(build, "is_current", lambda spec, path: asked.append(path) or False)  # a stale FMU is never remembered
    fmu.write_bytes(b"another FMU file")
    with system.sources_checked_once():
        assert not system.fmu_is_current(tmp_path, build.VEHICLE) and not system.fmu_is_current(tmp_path, build.VEHICLE)
    assert len(asked) == 5
