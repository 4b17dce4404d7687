"""Run a campaign's pending runs on Dask and record each one as it finishes.

Without a scheduler address (``--scheduler`` or Dask's own
``DASK_SCHEDULER_ADDRESS``) a ``LocalCluster`` of N single-threaded worker
processes is started (N = the machine's cores by default) and closed at the
end; with one, the runs go to that cluster (its workers need this package
installed and the FMU folder at the same path, e.g. on a shared file
system).  Each task is :func:`.execute.execute_run`, which never raises for
a failed run.

A LocalCluster listens on 127.0.0.1 only: its scheduler, workers, nannies
and dashboard (the dashboard on a free port unless ``dashboard_address``
says otherwise; None: no dashboard).  A running scheduler is trusted with
everything: whoever controls it runs code in the workers and in this
client.  Reach one you do not run on this machine over ``tls://`` with a
certificate (``security``: a ``distributed.Security``; by default Dask's
``distributed.comm.tls.*`` configuration) or through an SSH tunnel.  A task whose worker dies is resubmitted by Dask's scheduler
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


#: where a LocalCluster listens: this machine only
LOOPBACK = "127.0.0.1"
#: a LocalCluster's dashboard by default: this machine only, a free port
DASHBOARD = f"{LOOPBACK}:0"


def tls_security(ca_file: str, cert: str, key: str | None = None):
    """The ``distributed.Security`` of a client that talks to a ``tls://`` scheduler with this CA, certificate and key."""
    from distributed import Security

    return Security(tls_ca_file=str(ca_file), tls_client_cert=str(cert), tls_client_key=None if key is None else str(key),
                    require_encryption=True)


def is_plain_remote(address: str) -> bool:
    """Whether ``address`` is a scheduler on another machine reached over plain TCP (neither encrypted nor authenticated)."""
    import ipaddress

    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, location = parse_address(address, strict=False)
    if scheme != "tcp":  # tls://, or a transport that does not leave the machine (inproc://)
        return False
    host = parse_host_port(location, 0)[0] if location else ""
    if host == "localhost":
        return False
    try:
        return not ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name
        return True


def _listening(scheduler) -> list:
    """``host:port`` of every socket the (in-process) scheduler's dashboard is bound to."""
    from distributed.comm.utils import get_tcp_server_addresses

    server = getattr(scheduler, "http_server", None)
    if server is None:
        return []
    return [f"[{a[0]}]:{a[1]}" if ":" in a[0] else f"{a[0]}:{a[1]}" for a in get_tcp_server_addresses(server)]


def scheduler_address(explicit: str | None) -> str | None:
    if explicit:
        return explicit
    import dask

    return dask.config.get("scheduler-address", None) or None


def run_campaign(plan, out_dir, fmu_dir, workers: int | None = None, scheduler: str | None = None,
                 fresh: bool = False, events: Events | None = None, dashboard_address: str | None = DASHBOARD,
                 security=None) -> Outcome:
    """Run every pending run of ``plan`` into ``out_dir``; returns the counts (Ctrl-C: ``interrupted``).

    ``dashboard_address``: where a LocalCluster's dashboard listens (None: none); ``security``: a
    ``distributed.Security`` for the connection to ``scheduler`` (None: Dask's configuration).
    """
    from dask.distributed import Client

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
    address = scheduler_address(scheduler)
    cluster = None
    # a LocalCluster's runs share one scratch folder, removed at the end (with what a killed worker left there)
    scratch_root = None if address else tempfile.mkdtemp(prefix="auvsync-campaign-")
    try:
        if address:
            client = Client(address, timeout="30s", security=security)
        else:
            cluster = _local_cluster(workers, len(pending), dashboard_address)
            client = Client(cluster)
            if dashboard_address is not None:
                outcome.dashboard_listens = _listening(cluster.scheduler)
        try:
            outcome.dashboard = (client.dashboard_link or None) if address or outcome.dashboard_listens else None
        except Exception:  # no dashboard (bokeh missing)
            outcome.dashboard = None
        outcome.scheduler = client.scheduler.address
        events.started(outcome, len(pending))
        feed = _Feed(client, plan, pending, fmu_dir, hashes, scratch_root, store, outcome, events)
        try:
            feed.run(window=max(4 * len(client.scheduler_info().get("workers", {})), SUBMITTED))
        except KeyboardInterrupt:
            outcome.interrupted = True
            client.cancel(list(feed.in_flight.values()))
        finally:
            feed.batch.flush()  # the records of the runs that finished, whatever ended the campaign
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
        if scratch_root is not None:
            shutil.rmtree(scratch_root, ignore_errors=True)
        events.closed()
    return outcome


def _local_cluster(workers: int | None, n_pending: int, dashboard_address: str | None):
    """A LocalCluster of single-threaded worker processes on the loopback (at most one per pending run)."""
    import dask
    from dask.distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    # without a dashboard the scheduler still starts its HTTP server (/info, /health...): no pages, a free loopback port
    quiet = dashboard_address is None
    with dask.config.set({"distributed.scheduler.http.routes": []} if quiet else {}):
        return LocalCluster(n_workers=min(n, n_pending), threads_per_worker=1, processes=True, host=LOOPBACK,
                            dashboard_address=dashboard_address, worker_dashboard_address=None,
                            scheduler_kwargs={"dashboard": False, "dashboard_address": DASHBOARD} if quiet else None,
                            silence_logs=logging.ERROR)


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
