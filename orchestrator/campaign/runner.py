"""Run a campaign's pending runs on Dask and record each one as it finishes.

The runs go to a LocalCluster on the loopback or to a running scheduler's
workers (:func:`.cluster.connected`: which one, and what it exposes).  Each
task is :func:`.execute.execute_run`, which never raises for a failed run.
A task whose worker dies is resubmitted by Dask's scheduler
(``distributed.scheduler.allowed-failures``, 3 by default) and recorded as
``lost`` after that; nothing else is retried.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from .cluster import DASHBOARD, connected
from .records import CampaignDir, file_sha256


@dataclass
class Outcome:
    total: int
    skipped: int
    ran: int = 0
    counts: dict = field(default_factory=dict)
    interrupted: bool = False
    dashboard: str | None = None
    #: the addresses the LocalCluster's dashboard is bound to, read from its sockets ("host:port")
    dashboard_listens: list = field(default_factory=list)
    scheduler: str | None = None


class Events:
    """What the runner reports (the CLI draws a progress bar from it); every method is optional."""

    def started(self, outcome: Outcome, pending: int) -> None: ...

    def finished(self, record: dict) -> None: ...

    def closed(self) -> None: ...


def fmu_hashes(plan, fmu_dir: Path) -> dict:
    """Build any FMU the plan needs that is missing or stale (once, here, not racing in the workers); hash them."""
    from ..fmus.system import fmu_paths

    paths = fmu_paths(fmu_dir, plan.n_vehicles if plan.fleet else None, impl=plan.spec.impl)
    return {Path(p).relative_to(fmu_dir).as_posix(): file_sha256(p) for p in paths.values()}


def task_for(plan, run, fmu_dir: Path, fmus: dict | None = None) -> dict:
    """What a worker needs for one run (plain data); ``fmus``: file name -> sha256 (default: hashed here)."""
    spec = plan.spec
    hooks = {"crash": spec.test_crash_runs, "hang": spec.test_hang_runs, "lose-worker-once": spec.test_lost_worker_runs}
    hook = next((name for name, runs in hooks.items() if run.index in runs), None)
    return {
        "index": run.index, "run_id": run.run_id, "point": run.point, "repetition": run.repetition, "seed": run.seed,
        "parameters": run.parameters, "scenario": run.scenario, "scenario_name": plan.scenario_name,
        "fmu_dir": str(Path(fmu_dir).resolve()), "engine": spec.engine, "impl": spec.impl, "timeout_s": spec.timeout_s,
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


def run_campaign(plan, out_dir, fmu_dir, workers: int | None = None, scheduler: str | None = None,
                 fresh: bool = False, events: Events | None = None, dashboard_address: str | None = DASHBOARD,
                 security=None) -> Outcome:
    """Run every pending run of ``plan`` into ``out_dir``; returns the counts (Ctrl-C: ``interrupted``).

    ``dashboard_address``: where a LocalCluster's dashboard listens (None: none); ``security``: a
    ``distributed.Security`` for the connection to ``scheduler`` (None: Dask's configuration).
    """
    events = events or Events()
    store = CampaignDir(out_dir)
    hashes = fmu_hashes(plan, fmu_dir)
    store.prepare(plan, hashes, fresh=fresh)
    finished = store.finished()
    pending = [k for k in range(len(plan.runs)) if f"r{k:06d}" not in finished]  # (indices: the runs are made as they go)
    outcome = Outcome(total=len(plan.runs), skipped=len(plan.runs) - len(pending))
    if not pending:
        events.started(outcome, 0)
        events.closed()
        return outcome
    try:
        with connected(scheduler, workers, len(pending), dashboard_address, security) as conn:
            client = conn.client
            outcome.scheduler, outcome.dashboard, outcome.dashboard_listens = conn.scheduler, conn.dashboard, conn.dashboard_listens
            events.started(outcome, len(pending))
            feed = _Feed(client, plan, pending, fmu_dir, hashes, conn.scratch_root, store, outcome, events)
            try:
                feed.run(window=max(4 * len(client.scheduler_info().get("workers", {})), SUBMITTED))
            except KeyboardInterrupt:
                outcome.interrupted = True
                client.cancel(list(feed.in_flight.values()))
            finally:
                feed.batch.flush()  # the records of the runs that finished, whatever ended the campaign
    finally:
        events.closed()
    return outcome


#: the least number of runs submitted ahead of those finished (4 per worker when there are more workers)
SUBMITTED = 16


class _Feed:
    """The pending runs, made and submitted a window at a time, and recorded as they finish.

    The first records are written as soon as the first runs end, whatever the campaign's size; a
    run whose design point the scenario refuses (:attr:`.design.Run.invalid`) is recorded as
    failed, with the refusal, without a process.
    """

    def __init__(self, client, plan, pending, fmu_dir, hashes: dict, scratch_root, store, outcome, events):
        self.client, self.plan, self.pending = client, plan, iter(pending)
        self.fmu_dir, self.hashes, self.scratch_root = fmu_dir, hashes, scratch_root
        self.store, self.outcome, self.events = store, outcome, events
        self.batch = store.batch_writer(plan.metrics)
        self.in_flight: dict = {}  # future key -> future
        self.tasks: dict = {}  # future key -> task

    def _submit_next(self, done) -> bool:
        """Submit the next pending run (recording the refused ones on the way); False when none is left."""
        from .execute import execute_run

        for index in self.pending:
            run = self.plan.runs[index]
            task = dict(task_for(self.plan, run, self.fmu_dir, self.hashes), scratch_root=self.scratch_root)
            if run.invalid:
                self._record(_infrastructure_record(task, "failed", run.invalid))
                continue
            fut = self.client.submit(execute_run, task, key=f"auvsync-{run.run_id}-{uuid.uuid4().hex[:8]}", pure=False, retries=0)
            self.tasks[fut.key], self.in_flight[fut.key] = task, fut
            done.add(fut)
            return True
        return False

    def _record(self, record: dict) -> None:
        self.batch.add(record)
        self.outcome.ran += 1
        self.outcome.counts[record["status"]] = self.outcome.counts.get(record["status"], 0) + 1
        self.events.finished(record)

    def run(self, window: int) -> None:
        from dask.distributed import as_completed

        done = as_completed()
        for _ in range(window):
            if not self._submit_next(done):
                break
        for fut in done:
            self.in_flight.pop(fut.key, None)
            record = _record_of(fut, self.tasks.pop(fut.key))
            if record is not None:
                self._record(record)
            self._submit_next(done)


def _record_of(fut, task: dict) -> dict | None:
    """The record of a finished future (a task that raised or lost its worker: an infrastructure record); None: cancelled."""
    from dask.distributed import KilledWorker

    if fut.status == "error":
        exc = fut.exception()
        if isinstance(exc, KilledWorker):
            return _infrastructure_record(task, "lost", f"worker lost while running (Dask gave up): {exc}")
        return _infrastructure_record(task, "error", f"{type(exc).__name__}: {exc}")
    if fut.status == "cancelled":
        return None
    return fut.result()
