"""Campaign throughput with long-lived workers: N runs of case1 over 30 s on 2 local workers, C and Python FMUs.

    python benchmarks/campaign_throughput.py [--runs 200] [--python-runs 40] [--impl c python] [--workers 2] [--split-runs 20]

For each implementation, two measurements (figures, not a test: on a shared
machine they move with the load, printed beside them):

1. the campaign: ``run_campaign`` of N runs (``gains.k1`` over 0.5-2; ``--python-runs`` with the
   Python FMUs, whose runs take several times as long) on a
   LocalCluster of ``--workers`` workers, each Dask worker with its
   long-lived run worker; printed: the whole campaign's wall time (cluster
   start included), the runs' span (first run started to last finished),
   runs per second over that span, and the time 10,000 runs would take at
   that rate (plus the cluster start); and the CPU time of the campaign's
   processes (this one, the cluster's, the run workers) per run, which the
   machine's other load does not change, and the rate it would allow on
   ``--workers`` cores of its own;
2. the split of one run, measured in this process: the same runs one after
   another through ``auvsync run`` in one process with its instances reset,
   one parser, the FMU files checked against their sources once and the run
   folders not flushed to disk (what a worker does), with timers around

   * set-up: everything of ``auvsync run`` before the first step and not
     below: its options, the scenario's loading and validation, the
     pre-flight analysis, the FMUs' checks, model descriptions, instance
     reset (or instantiation) and initialisation (the rest of the run's time);
   * stepping: the master's fixed-step loop (``Algorithm.take_steps``: the
     FMU calls, the transfers, the rows the summary needs, in memory);
   * recording: the run's folder (``claim``: its manifest, ``scenario.json``)
     and, on the campaign's side, its record in a Parquet batch;
   * summary: ``summarise`` and ``write_summary``;
   * bookkeeping: the campaign's side of a run in the worker process of Dask
     (the FMU checks, the scenario written as TOML, the request and reply,
     summary.json read back, the run's folder removed), from the records of
     the campaign of 1.: a record's ``elapsed_s`` less its ``run_s``.

The FMUs are built into the benchmarks' cache when missing (C ones too).
"""

from __future__ import annotations

import argparse
import functools
import io
import os
import statistics
import sys
import tempfile
import threading
import time
from contextlib import redirect_stderr, redirect_stdout
from datetime import datetime
from pathlib import Path

from common import tree_fmus, use_tree  # benchmarks/ (this script's folder) is on sys.path

ROOT = Path(__file__).resolve().parent.parent
STOP = 30.0
TARGET_RUNS, TARGET_S = 10_000, 600.0


def _plan(runs: int, impl: str):
    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.spec import parse_spec

    k1 = [0.5 + 1.5 * i / max(runs - 1, 1) for i in range(runs)]  # case1 runs through for k1 in 0.5-2
    return make_plan(parse_spec({"campaign": {"scenario": "case1", "stop_time": STOP, "seed": 1, "impl": impl},
                                 "parameters": {"gains.k1": k1}, "metrics": {"names": ["final.sync_error_abs_max"]}}))


class _TreeCpu:
    """The CPU seconds of this process and all its descendants, sampled every 0.5 s in a thread (a process keeps
    the last sample taken of it): what a campaign costs the machine, whatever else runs on it."""

    def __init__(self):
        import psutil  # (installed with distributed)

        self.root, self.seen, self.stop = psutil.Process(), {}, threading.Event()
        self.thread = threading.Thread(target=self._watch, daemon=True)

    def _sample(self) -> None:
        import psutil

        for p in [self.root, *self.root.children(recursive=True)]:
            try:
                t = p.cpu_times()
                self.seen[(p.pid, p.create_time())] = t.user + t.system
            except psutil.Error:  # (ended meanwhile)
                pass

    def _watch(self) -> None:
        while not self.stop.wait(0.5):
            self._sample()

    def __enter__(self):
        self._sample()
        self.before = sum(self.seen.values())
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join()
        self._sample()
        self.seconds = sum(self.seen.values()) - self.before


def campaign(runs: int, impl: str, workers: int, fmu_dir: Path) -> dict:
    from auvsync_orchestrator.campaign.records import CampaignDir
    from auvsync_orchestrator.campaign.runner import run_campaign

    plan = _plan(runs, impl)
    with tempfile.TemporaryDirectory(prefix="auvsync-throughput-") as tmp:
        load = os.getloadavg()[0]
        start = time.perf_counter()
        with _TreeCpu() as cpu:
            outcome = run_campaign(plan, Path(tmp) / "c", fmu_dir, workers=workers, dashboard_address=None)
        total = time.perf_counter() - start
        records = list(CampaignDir(Path(tmp) / "c").records().values())
    first = min(datetime.fromisoformat(r["started_at"]) for r in records)
    last = max(datetime.fromisoformat(r["finished_at"]) for r in records)
    span = (last - first).total_seconds()
    bookkeeping = [r["elapsed_s"] - r["run_s"] for r in records if r.get("run_s") is not None]
    return {"ran": outcome.ran, "ok": outcome.counts.get("ok", 0), "total_s": total, "span_s": span, "rate": outcome.ran / span,
            "cpu_per_run_s": cpu.seconds / max(outcome.ran, 1),
            "start_s": total - span, "bookkeeping_s": statistics.median(bookkeeping), "load": load,
            "run_s": statistics.median(r["run_s"] for r in records if r.get("run_s") is not None)}


class _Timers:
    """Inclusive wall time spent in wrapped functions, per phase."""

    def __init__(self):
        self.spent: dict = {}

    def wrap(self, owner, name: str, phase: str) -> None:
        fn = getattr(owner, name)

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.spent[phase] = self.spent.get(phase, 0.0) + time.perf_counter() - t

        setattr(owner, name, timed)


def split(runs: int, impl: str, fmu_dir: Path) -> dict:
    """Median seconds per phase of one run, ``runs`` runs through ``auvsync run`` in this process (instances reset)."""
    from auvsync_orchestrator import run as run_module
    from auvsync_orchestrator.api import runs as api_runs
    from auvsync_orchestrator.campaign.batches import BatchWriter
    from auvsync_orchestrator.campaign.execute import run_args
    from auvsync_orchestrator.campaign.toml_write import dumps
    from auvsync_orchestrator.cli import main as cli_main
    from auvsync_orchestrator.cli import make_parser
    from auvsync_orchestrator.common.atomic import scratch_files
    from auvsync_orchestrator.cosim.algorithms.base import Algorithm
    from auvsync_orchestrator.cosim.reuse import InstancePool, reusing_instances
    from auvsync_orchestrator.fmus.system import sources_checked_once

    timers = _Timers()
    timers.wrap(Algorithm, "take_steps", "stepping")
    timers.wrap(api_runs, "claim", "recording")
    timers.wrap(run_module, "summarise", "summary")
    timers.wrap(run_module, "write_summary", "summary")
    plan = _plan(runs + 1, impl)
    rows = []
    parser = make_parser()
    with (tempfile.TemporaryDirectory(prefix="auvsync-split-") as tmp, reusing_instances(InstancePool()), sources_checked_once(),
          scratch_files()):  # (what the worker does: auvsync_orchestrator.campaign.worker.serve)
        batch = BatchWriter(Path(tmp) / "records", ["final.sync_error_abs_max"], runs=1)
        Path(tmp, "records").mkdir()
        for k, run in enumerate(plan.runs):
            task = {"engine": "cosim", "impl": impl, "fmu_dir": str(fmu_dir)}
            scenario = Path(tmp) / f"{k}.toml"
            scenario.write_text(dumps(run.scenario), encoding="utf-8")
            timers.spent = {}
            t = time.perf_counter()
            with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
                code = cli_main(["run", *run_args(task, scenario, Path(tmp) / f"out{k}")], parser)
            whole = time.perf_counter() - t
            if code != 0:
                raise RuntimeError(f"run {k} exited {code}")
            t = time.perf_counter()
            batch.add({"run_id": run.run_id, "index": k, "status": "ok", "metrics": {"final.sync_error_abs_max": 0.0}})
            record_s = time.perf_counter() - t
            spent = dict(timers.spent)
            phases = {"stepping": spent.get("stepping", 0.0), "recording": spent.get("recording", 0.0) + record_s,
                      "summary": spent.get("summary", 0.0)}
            phases["set-up"] = whole - sum(phases.values()) + record_s
            if k:  # (the first run of the process unzips and loads the FMUs: a worker's start, not a run)
                rows.append(phases)
    return {phase: statistics.median(r[phase] for r in rows) for phase in ("set-up", "stepping", "recording", "summary")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=200, help="runs of the campaign (default %(default)s; 10000 for the full figure)")
    p.add_argument("--python-runs", type=int, default=40, help="runs of the campaign with the Python FMUs (default %(default)s)")
    p.add_argument("--impl", nargs="+", default=["c", "python"], choices=["c", "python"])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--split-runs", type=int, default=20, help="runs timed one by one in this process (default %(default)s)")
    p.add_argument("--fmus", type=Path, default=tree_fmus(ROOT), help="FMU folder, built when missing (default: %(default)s)")
    args = p.parse_args(argv)
    from auvsync_orchestrator.fmus.system import fmu_paths

    for impl in args.impl:
        fmu_paths(args.fmus, 4, impl=impl)  # built once, here, before anything is timed
    print(f"campaign throughput: case1 to t = {STOP:g} s, long-lived workers; {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    for impl in args.impl:
        c = campaign(args.runs if impl == "c" else args.python_runs, impl, args.workers, args.fmus)
        s = split(args.split_runs, impl, args.fmus)
        per_run = sum(s.values()) + c["bookkeeping_s"]
        projected = c["start_s"] + TARGET_RUNS / c["rate"]
        print(f"\n{impl} FMUs: {c['ran']} runs ({c['ok']} ok) on {args.workers} workers in {c['total_s']:.1f} s "
              f"(cluster start {c['start_s']:.1f} s, runs {c['span_s']:.1f} s): {c['rate']:.1f} runs/s; load {c['load']:.1f}")
        print(f"  CPU of the campaign's processes (cluster start included): {c['cpu_per_run_s'] * 1e3:.0f} ms a run "
              f"-> {args.workers / c['cpu_per_run_s']:.1f} runs/s on {args.workers} cores of its own")
        print(f"  {TARGET_RUNS} runs: {projected:.0f} s projected ({projected / 60:.1f} min; goal {TARGET_S / 60:.0f} min, "
              f"{TARGET_RUNS / TARGET_S:.1f} runs/s)")
        print(f"  one run (median of {args.split_runs}, one process; auvsync run in a worker {c['run_s'] * 1e3:.1f} ms):")
        print(f"    {'phase':<12} {'ms':>8} {'share':>6}")
        for phase, seconds in (*s.items(), ("bookkeeping", c["bookkeeping_s"])):
            print(f"    {phase:<12} {seconds * 1e3:>8.1f} {seconds / per_run:>6.0%}")
        print(f"    {'total':<12} {per_run * 1e3:>8.1f}   -> {args.workers / per_run:.1f} runs/s on {args.workers} busy cores")
    return 0


if __name__ == "__main__":
    use_tree(ROOT)
    sys.exit(main())
