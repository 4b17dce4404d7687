"""Run a campaign's pending runs on Dask and record each one as it finishes.

Without a scheduler address (``--scheduler`` or Dask's own
``DASK_SCHEDULER_ADDRESS``) a ``LocalCluster`` of N single-threaded worker
processes is started (N = the machine's cores by default) and closed at the
end; with one, the runs go to that cluster (its workers need this package
installed and the FMU folder at the same path, e.g. on a shared file
system).  Each task is :func:`.execute.execute_run`, which never raises for
a failed run.  A task whose worker dies is resubmitted by Dask's scheduler
(``distributed.scheduler.allowed-failures``, 3 by default) and recorded as
``lost`` after that; nothing else is retried.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
import uuid
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from .records import CampaignDir, file_sha256


@dataclass
class Outcome:
    total: int
    skipped: int
    ran: int = 0
    counts: dict = field(default_factory=dict)
    interrupted: bool = False
    dashboard: str | None = None
    scheduler: str | None = None


class Events:
    """What the runner reports (the CLI draws a progress bar from it); every method is optional."""

    def started(self, outcome: Outcome, pending: int) -> None: ...

    def finished(self, record: dict) -> None: ...

    def closed(self) -> None: ...


def fmu_hashes(plan, fmu_dir: Path) -> dict:
    """Build any FMU the plan needs that is missing or stale (once, here, not racing in the workers); hash them."""
    from ..run import fmu_paths

    paths = fmu_paths(fmu_dir, plan.n_vehicles if plan.fleet else None)
    return {Path(p).name: file_sha256(p) for p in paths.values()}


def task_for(plan, run, fmu_dir: Path, fmus: dict | None = None) -> dict:
    """What a worker needs for one run (plain data); ``fmus``: file name -> sha256 (default: hashed here)."""
    spec = plan.spec
    hooks = {"crash": spec.test_crash_runs, "hang": spec.test_hang_runs, "lose-worker-once": spec.test_lost_worker_runs}
    hook = next((name for name, runs in hooks.items() if run.index in runs), None)
    return {
        "index": run.index, "run_id": run.run_id, "point": run.point, "repetition": run.repetition, "seed": run.seed,
        "parameters": run.parameters, "scenario": run.scenario, "scenario_name": plan.scenario_name,
        "fmu_dir": str(Path(fmu_dir).resolve()), "engine": spec.engine, "timeout_s": spec.timeout_s,
        "memory_mb": spec.memory_mb, "metrics": list(plan.metrics), "test_hook": hook,
        "campaign": plan.spec_hash[:16],
        "fmus": fmus if fmus is not None else fmu_hashes(plan, fmu_dir), "fleet_size": plan.n_vehicles if plan.fleet else None,
    }


def _infrastructure_record(task: dict, status: str, error: str) -> dict:
    now = datetime.now(timezone.utc).isoformat(timespec="milliseconds")
    record = {k: task[k] for k in ("index", "run_id", "point", "repetition", "seed", "parameters")}
    record.update(status=status, error=error, returncode=None, signal=None, metrics={}, summary=None, preflight=None, host=None,
                  worker=None, started_at=None, finished_at=now, elapsed_s=None)
    return record


def scheduler_address(explicit: str | None) -> str | None:
    if explicit:
        return explicit
    import dask

    return dask.config.get("scheduler-address", None) or None


def run_campaign(plan, out_dir, fmu_dir, workers: int | None = None, scheduler: str | None = None,
                 fresh: bool = False, events: Events | None = None) -> Outcome:
    """Run every pending run of ``plan`` into ``out_dir``; returns the counts (Ctrl-C: ``interrupted``)."""
    from dask.distributed import Client, KilledWorker, LocalCluster, as_completed

    events = events or Events()
    store = CampaignDir(out_dir)
    hashes = fmu_hashes(plan, fmu_dir)
    store.prepare(plan, hashes, fresh=fresh)
    finished = store.finished()
    pending = [r for r in plan.runs if r.run_id not in finished]
    outcome = Outcome(total=len(plan.runs), skipped=len(plan.runs) - len(pending))
    if not pending:
        events.started(outcome, 0)
        events.closed()
        return outcome
    address = scheduler_address(scheduler)
    cluster = None
    futures = []
    # a LocalCluster's runs share one scratch folder, removed at the end (with what a killed worker left there)
    scratch_root = None if address else tempfile.mkdtemp(prefix="auvsync-campaign-")
    try:
        if address:
            client = Client(address, timeout="30s")
        else:
            n = workers or os.cpu_count() or 1
            cluster = LocalCluster(n_workers=min(n, len(pending)), threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
            client = Client(cluster)
        try:
            outcome.dashboard = client.dashboard_link
        except Exception:  # no dashboard (bokeh missing)
            outcome.dashboard = None
        outcome.scheduler = client.scheduler.address
        events.started(outcome, len(pending))
        tasks = {}
        from .execute import execute_run

        for run in pending:
            task = dict(task_for(plan, run, fmu_dir, hashes), scratch_root=scratch_root)
            fut = client.submit(execute_run, task, key=f"auvsync-{run.run_id}-{uuid.uuid4().hex[:8]}", pure=False, retries=0)
            tasks[fut.key] = task
            futures.append(fut)
        try:
            for fut in as_completed(futures):
                task = tasks[fut.key]
                if fut.status == "error":
                    exc = fut.exception()
                    if isinstance(exc, KilledWorker):
                        record = _infrastructure_record(task, "lost", f"worker lost while running (Dask gave up): {exc}")
                    else:
                        record = _infrastructure_record(task, "error", f"{type(exc).__name__}: {exc}")
                elif fut.status == "cancelled":
                    continue
                else:
                    record = fut.result()
                store.write_record(record)
                outcome.ran += 1
                outcome.counts[record["status"]] = outcome.counts.get(record["status"], 0) + 1
                events.finished(record)
        except KeyboardInterrupt:
            outcome.interrupted = True
            client.cancel(futures)
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
        if scratch_root is not None:
            shutil.rmtree(scratch_root, ignore_errors=True)
        events.closed()
    return outcome
