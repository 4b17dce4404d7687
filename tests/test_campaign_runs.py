"""Campaigns that run: a 2-worker LocalCluster, a real scheduler + 2 workers, crashes, hangs, resume.

Short horizons (case1 to t = 5 s, about 1 s of wall time per run) keep the file to about a minute and a half.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path

import pandas as pd
import pytest

from auvsync_orchestrator.campaign.batches import batch_files, read_batch
from auvsync_orchestrator.campaign.execute import execute_run
from auvsync_orchestrator.campaign.records import CampaignDir
from auvsync_orchestrator.campaign.toml_write import dumps

from .test_campaign_security import stop_processes

K1 = [0.5, 1.0, 2.0, 4.0]
U0 = [1.0, 1.5, 2.0, 3.0]
PHYSICS = ["final.sync_error_abs_max", "final.cross_track_abs_max", "final.heading_error_abs_max"]
GRID = f"""
[campaign]
scenario = "case1"
stop_time = 5.0
seed = 11
timeout_s = 120
[design]
method = "grid"
[parameters]
"gains.k1" = {K1}
"vehicles[*].u0" = {{ range = [1.0, 3.0], num = 4 }}
"vehicles[0].x0" = {{ uniform = [-1.0, 1.0] }}
[metrics]
names = {json.dumps(PHYSICS + ["wall_time_s"])}
"""


def cli(argv, env=None) -> int:
    """``auvsync ARGV`` in its own process (the FMUs and Dask's threads stay out of the test process); its exit code."""
    done = subprocess.run([sys.executable, "-m", "auvsync_orchestrator", *argv], capture_output=True, text=True, timeout=900,
                          env=None if env is None else dict(os.environ, **env))
    print(done.stdout, done.stderr)  # shown by pytest when the test fails
    return done.returncode


def _write(tmp, name, text) -> Path:
    path = Path(tmp) / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def grid_campaign(tmp_path_factory, fmu_dir):
    """The 16-run grid on a 2-worker LocalCluster, reported."""
    tmp = tmp_path_factory.mktemp("campaign")
    spec = _write(tmp, "grid.toml", GRID)
    out = tmp / "local"
    assert cli(["campaign", "run", str(spec), "--out", str(out), "--workers", "2", "--fmus", str(fmu_dir), "--quiet"]) == 0
    assert cli(["campaign", "report", str(out)]) == 0
    return spec, out, pd.read_parquet(out / "results.parquet")


def test_grid_on_a_local_cluster_gives_one_row_per_run_equal_to_auvsync_run(grid_campaign, fmu_dir, tmp_path):
    spec, out, df = grid_campaign
    assert len(df) == 16 and list(df["status"]) == ["ok"] * 16
    assert sorted(zip(df["gains.k1"], df["vehicles[*].u0"].round(12))) == sorted((k, round(u, 12)) for k in K1 for u in (1.0, 5 / 3, 7 / 3, 3.0))
    assert df["vehicles[0].x0"].between(-1.0, 1.0).all() and df["vehicles[0].x0"].nunique() == 16
    assert df["final.sync_error_abs_max"].between(1e-3, 1.0).all()  # 5 s into case1: far from settled, finite
    # every point alone, through `auvsync run` on a scenario file made here from case1's own TOML.  It runs
    # under the campaign's child entry point (the same `auvsync run`, then os._exit): a plain `auvsync run`
    # aborts at interpreter exit now and then after a complete run ("corrupted double-linked list").
    base = tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / "case1.toml").read_text())
    procs = []
    for row in df.to_dict("records"):
        data = json.loads(json.dumps(base))
        data["experiment"]["stop_time"] = 5.0
        data["gains"]["k1"] = float(row["gains.k1"])
        for v in data["vehicles"]:
            v["u0"] = float(row["vehicles[*].u0"])
        data["vehicles"][0]["x0"] = float(row["vehicles[0].x0"])
        alone = tmp_path / row["run_id"]
        alone.mkdir()
        scenario = _write(alone, "point.toml", dumps(data))
        procs.append((row["run_id"], alone, subprocess.Popen(
            [sys.executable, "-m", "auvsync_orchestrator.campaign.child", "--", str(scenario), "--out", str(alone), "--fmus", str(fmu_dir), "--quiet"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)))
        if len(procs) % 2 == 0:
            for _, _, p in procs[-2:]:
                p.wait(timeout=120)
    for run_id, alone, p in procs:
        assert p.wait(timeout=120) == 0, p.stderr.read()
        summary = json.loads((alone / "summary.json").read_text())
        row = df[df.run_id == run_id].iloc[0]
        for name in PHYSICS:
            key = name.split(".", 1)[1]
            assert row[name] == summary["final"][key], (run_id, name)


def test_a_real_scheduler_and_two_workers_give_identical_metrics(grid_campaign, fmu_dir, tmp_path):
    spec, _, local = grid_campaign
    dask_cli = Path(sys.executable).parent / "dask"
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1):
                    break
            except OSError:
                if time.monotonic() > deadline or procs[0].poll() is not None:
                    pytest.fail("the dask scheduler did not start")
                time.sleep(0.2)
        for _ in range(2):
            procs.append(subprocess.Popen([str(dask_cli), "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard", "--host", "127.0.0.1"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        wait = ("import sys; from dask.distributed import Client; c = Client(sys.argv[1], timeout='30s'); "
                "c.wait_for_workers(2, timeout=60); print(len(c.scheduler_info()['workers'])); c.close()")
        assert subprocess.run([sys.executable, "-c", wait, address], capture_output=True, text=True, timeout=120).stdout.strip() == "2"
        out = tmp_path / "cluster"
        assert cli(["campaign", "run", str(spec), "--out", str(out), "--scheduler", address, "--fmus", str(fmu_dir), "--quiet"]) == 0
        assert cli(["campaign", "report", str(out)]) == 0
    finally:
        stop_processes(procs)
    remote = pd.read_parquet(out / "results.parquet")
    assert list(remote["status"]) == ["ok"] * 16
    cols = ["run_id", "seed", "gains.k1", "vehicles[*].u0", "vehicles[0].x0"] + PHYSICS
    pd.testing.assert_frame_equal(remote[cols], local[cols], check_exact=True)
    assert remote["worker"].nunique() == 2 and remote["worker"].str.startswith("tcp://127.0.0.1:").all()  # both workers ran some


def _hooks(tmp_path) -> dict:
    """The environment that enables the spec's test-only fields, with a private folder for their markers."""
    folder = tmp_path / "hooks"
    folder.mkdir()
    return {"AUVSYNC_TEST_HOOKS": str(folder)}


def _spec_hash(spec: Path, hooks: dict) -> str:
    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.spec import load_spec

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("AUVSYNC_TEST_HOOKS", hooks["AUVSYNC_TEST_HOOKS"])
        return make_plan(load_spec(spec)).spec_hash


def test_a_crash_and_a_hang_are_records_and_every_other_run_completes(fmu_dir, tmp_path):
    spec = _write(tmp_path, "faulty.toml", GRID.replace("timeout_s = 120", "timeout_s = 8\ntest_crash_runs = [1]\ntest_hang_runs = [2]")
                  .replace('"vehicles[*].u0" = { range = [1.0, 3.0], num = 4 }\n', "").replace('"vehicles[0].x0" = { uniform = [-1.0, 1.0] }\n', ""))
    out = tmp_path / "faulty"
    start = time.monotonic()
    assert cli(["campaign", "run", str(spec), "--out", str(out), "--workers", "2", "--fmus", str(fmu_dir), "--quiet"], env=_hooks(tmp_path)) == 0
    took = time.monotonic() - start
    records = CampaignDir(out).records()
    assert [records[f"r{i:06d}"]["status"] for i in range(4)] == ["ok", "crashed", "timeout", "ok"]
    crashed, hung = records["r000001"], records["r000002"]
    assert crashed["signal"] == "SIGSEGV" and crashed["returncode"] == -signal.SIGSEGV
    assert 8.0 <= hung["elapsed_s"] < 8.0 + 10.0 and hung["returncode"] == -signal.SIGKILL
    assert took < 60  # the hang cost its timeout, not the campaign
    assert all(records[r]["metrics"]["final.sync_error_abs_max"] > 0 for r in ("r000000", "r000003"))
    assert cli(["campaign", "report", str(out)]) == 0
    failures = pd.read_csv(out / "failures.csv")
    assert list(failures["run_id"]) == ["r000001", "r000002"] and list(failures["status"]) == ["crashed", "timeout"]
    df = pd.read_parquet(out / "results.parquet")
    assert df["final.sync_error_abs_max"].isna().tolist() == [False, True, True, False]


def test_the_memory_limit_applies_to_the_child(fmu_dir):
    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.runner import task_for
    from auvsync_orchestrator.campaign.spec import parse_spec

    plan = make_plan(parse_spec({"campaign": {"scenario": "line", "stop_time": 2.0}}))
    task = task_for(plan, plan.runs[0], fmu_dir)
    assert execute_run(task)["status"] == "ok"
    starved = execute_run(dict(task, memory_mb=120))  # too little address space to import numpy and fmpy
    assert starved["status"] == "failed", starved
    # the limit shows as a failed allocation: MemoryError, a failed mmap, or a thread (the watchdog's) whose stack cannot be mapped
    words = ("memory", "map", "allocate", "resource temporarily unavailable", "can't start new thread")
    assert any(word in starved["error"].lower() for word in words), starved["error"]


def test_interrupt_and_resume_runs_every_run_exactly_once(fmu_dir, tmp_path):
    # runs of 60 s, about a second each in a long-lived worker: the first batch (5 s after the first run) comes well
    # before the 16th run (runs of 20 s took a third of a second: all 16 were done before the first batch)
    spec = _write(tmp_path, "resume.toml", GRID.replace('"vehicles[*].u0" = { range = [1.0, 3.0], num = 4 }', '"vehicles[*].u0" = [1.0, 1.5, 2.0, 3.0]')
                  .replace("stop_time = 5.0", "stop_time = 60.0"))
    out = tmp_path / "resume"
    cmd = [sys.executable, "-m", "auvsync_orchestrator", "campaign", "run", str(spec), "--out", str(out), "--workers", "1",
           "--fmus", str(fmu_dir), "--quiet"]
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    store = CampaignDir(out)
    deadline = time.monotonic() + 120
    while not (store.records_dir.is_dir() and batch_files(store.records_dir)):  # the first batch (BATCH_SECONDS after its first run)
        assert first.poll() is None and time.monotonic() < deadline, first.communicate()
        time.sleep(0.05)
    first.send_signal(signal.SIGINT)
    _, err = first.communicate(timeout=60)
    assert first.returncode == 130, err
    assert "resume" in err
    before = store.records()  # the batches written, and the batch of the runs finished since, written at the interrupt
    assert 1 <= len(before) < 16  # (16 runs: the first batch is written 5 s after the first run)
    assert not list(store.records_dir.glob(".*.tmp"))  # no half-written batch
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"16 runs, {len(before)} skipped (done before), {16 - len(before)} run: ok {16 - len(before)}" in again.stdout
    after = store.records()
    assert sorted(after) == [f"r{i:06d}" for i in range(16)]
    assert all(after[name] == record for name, record in before.items())  # the first part was not run again
    assert sorted(r["run_id"] for path in batch_files(store.records_dir) for r in read_batch(path)) == sorted(after)  # each once
    # a third time runs nothing; a changed spec is refused; --fresh starts over
    files = sorted(p.name for p in store.records_dir.iterdir())
    assert cli(["campaign", "run", str(spec), "--out", str(out), "--fmus", str(fmu_dir), "--quiet"]) == 0
    assert store.records() == after and sorted(p.name for p in store.records_dir.iterdir()) == files
    changed = _write(tmp_path, "resume.toml", spec.read_text().replace("seed = 11", "seed = 12"))
    assert cli(["campaign", "run", str(changed), "--out", str(out), "--fmus", str(fmu_dir), "--quiet"]) == 2
    assert cli(["campaign", "run", str(changed), "--out", str(out), "--fmus", str(fmu_dir), "--quiet", "--workers", "2", "--fresh"]) == 0
    redone = store.records()
    assert len(redone) == 16 and all(r["seed"] != after[name]["seed"] for name, r in redone.items())
    status = subprocess.run([sys.executable, "-m", "auvsync_orchestrator", "campaign", "status", str(out)], capture_output=True, text=True)
    assert "16 of 16 runs done, 0 pending; ok 16, failed 0" in status.stdout
    assert os.path.getsize(out / "manifest.json") > 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["fmus"]) == {"AuvsyncVehicle.fmu", "AuvsyncController.fmu", "AuvsyncSync4.fmu"}
    assert all(len(h) == 64 for h in manifest["fmus"].values()) and manifest["versions"]["dask"]


def test_runs_refuse_fmus_that_are_not_the_campaigns_instead_of_building_them(fmu_dir, tmp_path):
    import shutil

    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.runner import task_for
    from auvsync_orchestrator.campaign.spec import parse_spec

    own = tmp_path / "fmus"
    shutil.copytree(fmu_dir, own)
    plan = make_plan(parse_spec({"campaign": {"scenario": "case1", "stop_time": 1.0}}))
    task = task_for(plan, plan.runs[0], own)
    assert set(task["fmus"]) == {"AuvsyncVehicle.fmu", "AuvsyncController.fmu", "AuvsyncSync4.fmu"}
    with open(own / "AuvsyncSync4.fmu", "ab") as f:
        f.write(b"\0")
    record = execute_run(task)
    assert record["status"] == "failed" and "AuvsyncSync4.fmu: changed since the campaign started" in record["error"]
    (own / "AuvsyncVehicle.fmu").unlink()
    record = execute_run(task)
    assert record["status"] == "failed" and "AuvsyncVehicle.fmu: missing" in record["error"]
    assert not (own / "AuvsyncVehicle.fmu").exists()  # and nothing was built
    assert record["returncode"] is None  # no child was started


def test_a_lost_worker_is_retried_and_its_run_completes(fmu_dir, tmp_path):
    import tempfile

    only_k1 = (GRID.replace('"vehicles[*].u0" = { range = [1.0, 3.0], num = 4 }\n', "")
               .replace('"vehicles[0].x0" = { uniform = [-1.0, 1.0] }\n', "").replace("seed = 11", f"seed = {os.getpid()}"))
    spec = _write(tmp_path, "lost.toml", only_k1.replace("timeout_s = 120", "timeout_s = 120\ntest_lost_worker_runs = [1]"))
    hooks = _hooks(tmp_path)
    marker = tmp_path / "hooks" / f"lost-{_spec_hash(spec, hooks)[:16]}-r000001"
    out = tmp_path / "lost"
    scratch_before = set(Path(tempfile.gettempdir()).glob("auvsync-campaign-*"))
    assert cli(["campaign", "run", str(spec), "--out", str(out), "--workers", "2", "--fmus", str(fmu_dir), "--quiet"], env=hooks) == 0
    assert marker.exists()  # the first attempt of run 1 killed its worker (the marker is in the tests' private folder)
    records = CampaignDir(out).records()
    assert [records[f"r{i:06d}"]["status"] for i in range(4)] == ["ok"] * 4
    assert records["r000001"]["metrics"]["final.sync_error_abs_max"] > 0
    assert set(Path(tempfile.gettempdir()).glob("auvsync-campaign-*")) <= scratch_before  # the killed worker's scratch is gone too


def test_a_failing_and_a_diverging_run_are_failed_records(fmu_dir):
    """Found by the case1 study: with u0 = 0.5 m/s, k1 = 2.5 diverges at t = 0.23 s and k1 = 3 at t = 0.17 s.

    The master's divergence check (or the FMUs) now stops such a run, naming the
    instance, the quantity and the time (before, the first exited 0 with NaN
    metrics and the second failed with a bare math domain error)."""
    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.runner import task_for
    from auvsync_orchestrator.campaign.spec import parse_spec

    plan = make_plan(parse_spec({"campaign": {"scenario": "case1", "stop_time": 1.0},
                                 "parameters": {"gains.k1": [1.0, 2.5, 3.0], "vehicles[*].u0": [0.5]}}))
    ok, diverged, failed = (execute_run(task_for(plan, run, fmu_dir)) for run in plan.runs)
    assert ok["status"] == "ok" and math.isfinite(ok["metrics"]["final.sync_error_abs_max"])
    for record, t in ((diverged, "0.2"), (failed, "0.1")):
        assert record["status"] == "failed" and record["returncode"] == 1, record
        error = record["error"]
        assert "auv1" in error and ("diverged" in error or "finite" in error) and f"t = {t}" in error, error


def test_run_without_results_csv_writes_the_same_summary(fmu_dir, tmp_path):
    common = [sys.executable, "-m", "auvsync_orchestrator.campaign.child", "--", "line", "--stop-time", "2", "--fmus", str(fmu_dir), "--quiet"]
    assert subprocess.run(common + ["--out", str(tmp_path / "with")], timeout=300).returncode == 0
    assert subprocess.run(common + ["--out", str(tmp_path / "without"), "--no-results-csv"], timeout=300).returncode == 0
    written = [p.name for p in (tmp_path / "with").iterdir()]
    assert "results.parquet" in written and sorted(p.name for p in (tmp_path / "without").iterdir()) == ["manifest.json", "scenario.json", "summary.json"]
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("with", "without"))
    assert a["final"] == b["final"] and a["steps"] == b["steps"] == 200


def test_a_run_whose_worker_dask_gives_up_on_is_lost_and_runs_again_on_resume(fmu_dir, tmp_path):
    only_k1 = (GRID.replace('"vehicles[*].u0" = { range = [1.0, 3.0], num = 4 }\n', "")
               .replace('"vehicles[0].x0" = { uniform = [-1.0, 1.0] }\n', "").replace("seed = 11", f"seed = {os.getpid() + 1}"))
    spec = _write(tmp_path, "lost.toml", only_k1.replace("timeout_s = 120", "timeout_s = 120\ntest_lost_worker_runs = [2]"))
    hooks = _hooks(tmp_path)
    out = tmp_path / "lost"
    args = ["campaign", "run", str(spec), "--out", str(out), "--workers", "2", "--fmus", str(fmu_dir), "--quiet"]
    # no retries: the scheduler gives up on a task at its first lost worker
    assert cli(args, env={**hooks, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}) == 1
    records = CampaignDir(out).records()
    status = [records[f"r{i:06d}"]["status"] for i in range(4)]
    # run 2 is lost; so is a run Dask had queued on the same worker when it died, if it had one there then (the
    # scheduler hands a worker more than one run at a time, in an order of its own): at most one of the others,
    # the runs of the other worker all ok
    assert status[2] == "lost" and status.count("ok") >= 2 and set(status) == {"ok", "lost"}, status
    assert all("worker lost" in records[f"r{i:06d}"]["error"] for i in range(4) if status[i] == "lost")
    assert [p.name for p in (tmp_path / "hooks").iterdir()] == [f"lost-{_spec_hash(spec, hooks)[:16]}-r000002"]
    assert cli(args, env=hooks) == 0  # `lost` is not final: the resume runs it again (now without the hook's kill)
    records = CampaignDir(out).records()
    assert [records[f"r{i:06d}"]["status"] for i in range(4)] == ["ok"] * 4


def test_a_scenario_with_an_emoji_runs_in_a_campaign(fmu_dir, tmp_path):
    """Each run's scenario is written back as TOML; an emoji in it used to fail every run (JSON escapes, issue 19)."""
    text = (resources.files("auvsync_orchestrator.scenario") / "builtin" / "line.toml").read_text()
    description = "straight line \U0001F41F\U0001F6A4, \u00e9t\u00e9"
    scenario = _write(tmp_path, "emoji.toml", f"description = {json.dumps(description, ensure_ascii=False)}\n"
                      + "\n".join(line for line in text.splitlines() if not line.startswith("description")) + "\n")
    assert tomllib.loads(scenario.read_text(encoding="utf-8"))["description"] == description
    spec = _write(tmp_path, "emoji-campaign.toml", '[campaign]\nscenario = "emoji.toml"\nstop_time = 2.0\ntimeout_s = 120\n'
                  '[parameters]\n"gains.k1" = [1.0, 2.0]\n[metrics]\nnames = ["final.cross_track_abs_max"]\n')
    out = tmp_path / "emoji"
    assert cli(["campaign", "run", str(spec), "--out", str(out), "--workers", "1", "--fmus", str(fmu_dir), "--quiet"]) == 0
    records = CampaignDir(out).records()
    assert [records[f"r{i:06d}"]["status"] for i in range(2)] == ["ok", "ok"], records
    assert all(math.isfinite(r["metrics"]["final.cross_track_abs_max"]) for r in records.values())
