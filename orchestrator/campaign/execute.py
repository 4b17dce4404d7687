"""Run one campaign run in this thread's long-lived worker process and turn whatever happens into its record.

This is what a Dask worker executes.  The worker (:mod:`.worker`, started and
watched by :mod:`.supervisor`) runs ``auvsync run`` on the run's scenario,
written as TOML into a scratch folder, in its process, one run after
another; the run's ``summary.json`` gives the metrics.  Every outcome is a
record, never an exception:

=========== ==============================================================
status      meaning
=========== ==============================================================
``ok``      exit 0, every metric read from ``summary.json``; a metric that is
            null there (undefined for this run, e.g. ``network.delivery_ratio``
            before any packet arrived) is kept as null and named in the
            record's ``missing_metrics`` (a run that diverged does not exit 0:
            the master's divergence check fails it)
``failed``  a non-zero exit of ``auvsync run`` (the error is the end of its
            stderr), a worker that ended during the run without a signal (a
            ``MemoryError`` under ``memory_mb``, or a worker that could not
            start), a metric path absent from ``summary.json``, or FMUs that
            are not the campaign's (then no run is started)
``crashed`` the worker was killed by a signal during the run (``signal`` names it)
``timeout`` still running after ``timeout_s``: the worker's process group is killed
=========== ==============================================================

A run that ends its worker ends only that worker: the next run starts a new
one.  The run's folder is removed when the run ends; the worker's ``TMPDIR``
(its unzipped FMUs) is its own scratch folder, removed when it is replaced.

Every record also keeps ``preflight``: the run's pre-flight findings
(:mod:`auvsync_orchestrator.scenario.preflight`) from its ``summary.json``, whatever its
status (None when the run wrote no summary).
"""

from __future__ import annotations

import json
import shutil
import signal
import socket
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from .paths import PathError, get_path
from .spec import TEST_HOOKS_ENV, hook_folder
from .supervisor import START_TIMEOUT_S, supervisor_for
from .toml_write import dumps

#: lines of the child's stderr kept in a failed run's record
STDERR_LINES = 20


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _worker_address() -> str | None:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):  # not in a Dask worker
        return None


def read_metrics(summary: dict, names) -> dict:
    """{name: float or None} from a summary (None: null there, the metric is undefined for the run);
    raises ValueError naming a metric that is absent or not a number."""
    out = {}
    for name in names:
        try:
            value = get_path(summary, name)
        except PathError as err:
            raise ValueError(f"metric {name}: {err}") from None
        if value is None:  # summary.json writes an undefined (or non-finite) figure as null
            out[name] = None
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"metric {name}: not a number in summary.json (got {value!r}); index lists, e.g. final.u[0]")
        out[name] = float(value)
    return out


def check_fmus(fmu_dir, expected: dict, fleet_size: int | None, impl: str = "python") -> str | None:
    """Why the FMUs in ``fmu_dir`` are not the campaign's (None when they are); ``impl``: python or c per role.

    Checked before each run starts: a worker that found an FMU missing or
    stale would build it, racing the other runs that load the same file.  An
    FMU file is compared with the FMU sources once in this process, and again
    only when the file changed (:func:`auvsync_orchestrator.fmus.system.sources_checked_once`).
    """
    from ..fmus.build import SPECS, sync_spec
    from ..fmus.cfmu.package import file_name
    from ..fmus.impl import parse_impl
    from ..fmus.system import fmu_is_current

    choice = parse_impl(impl)
    roles = {**SPECS, **({"sync": sync_spec(fleet_size)} if fleet_size else {})}
    for role, spec in roles.items():
        c = choice[role] == "c"
        name = file_name(spec) if c else f"{spec.model_identifier}.fmu"
        path = Path(fmu_dir) / name
        if not path.is_file():
            return f"{path}: missing (the campaign started with it)"
        if expected.get(name) != _sha256(path):
            return f"{path}: changed since the campaign started (its sha256 differs from manifest.json)"
        if not fmu_is_current(fmu_dir, (spec, "c") if c else spec, once=True):  # (sources read once per FMU file)
            return f"{path}: older than the FMU sources (they changed during the campaign); rebuild and start a --fresh campaign"
    return None


#: (path, inode, size, modification time) -> sha256 of the FMU files this process has checked
_HASHED: dict = {}


def _sha256(path: Path) -> str:
    """The sha256 of ``path``, hashed again only when its inode, size or modification time changed since the last check."""
    from .records import file_sha256

    st = path.stat()
    key = (str(path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns)
    if key not in _HASHED:
        _HASHED[key] = file_sha256(path)
    return _HASHED[key]


def read_summary(path: Path):
    """A run's summary.json, read once: (the document, None), or (None, why it could not be read)."""
    try:
        return json.loads(Path(path).read_text()), None
    except (OSError, ValueError) as err:
        return None, str(err)


def preflight_of(summary):
    """The pre-flight findings of a run's summary (a failed or interrupted run writes them too); None without them."""
    findings = summary.get("preflight") if isinstance(summary, dict) else None
    return findings if isinstance(findings, list) else None


def run_args(task: dict, scenario_file: Path, out: Path) -> list:
    """The arguments of ``auvsync run`` for ``task``: its scenario file, into ``out``, without a results file."""
    args = [str(scenario_file), "--out", str(out), "--engine", task["engine"], "--quiet", "--no-results-file"]
    if task["engine"] == "cosim":  # (the reference engine uses no FMUs, and `run` refuses --fmus with it)
        impl = task.get("impl", "python")
        args += ["--fmus", str(task["fmu_dir"]), *(["--impl", impl] if impl != "python" else [])]
    return args


def _hook_of(task: dict):
    """The test hook the run asks for (None: none); a string that is the record's error when it is refused."""
    hook = task.get("test_hook")
    if not hook:
        return None, None
    hooks = hook_folder()
    if hooks is None:  # a task that asks for a test hook on a worker of a normal run
        return None, f"test hook {hook!r} refused: {TEST_HOOKS_ENV} names no folder on this worker"
    if hook == "lose-worker-once":  # TEST ONLY: the first attempt kills its worker, a retry runs normally
        marker = hooks / f"lost-{task['campaign']}-{task['run_id']}"
        hook = None if marker.exists() else "kill-worker"
        marker.touch()
    return hook, None


def execute_run(task: dict) -> dict:
    """Run ``task`` (a dict made by :func:`.runner.task_for`) in this thread's long-lived worker; its record (a dict).

    The worker (:mod:`.worker`, through :mod:`.supervisor`) is started when
    there is none, and replaced after a run that ended it.  The record's
    ``returncode`` is the exit code of ``auvsync run``, or for a run that ended
    its worker, the worker's (negative: the signal); ``worker_pid`` is the
    worker's process id, ``worker_started`` whether it was started for this run, ``run_s`` the wall time of
    ``auvsync run`` in the worker (None when the worker did not reply).
    """
    record = {k: task[k] for k in ("index", "run_id", "point", "repetition", "seed", "parameters")}
    record.update(status=None, error=None, returncode=None, signal=None, metrics={}, missing_metrics=[], summary=None, preflight=None,
                  host=socket.gethostname(), worker=_worker_address(), started_at=_now())
    root = task.get("scratch_root")
    scratch = Path(tempfile.mkdtemp(prefix=f"auvsync-{task['run_id']}-", dir=root if root and Path(root).is_dir() else None))
    start = time.perf_counter()
    try:
        impl = task.get("impl", "python")
        problem = check_fmus(task["fmu_dir"], task["fmus"], task["fleet_size"], impl) if task["engine"] == "cosim" else None
        hook, refused = _hook_of(task)
        if problem or refused:
            record.update(status="failed", error=problem or refused)
            return record
        scenario_file = scratch / f"{task['scenario_name']}.toml"
        scenario_file.write_text(dumps(task["scenario"]), encoding="utf-8")  # (TOML is UTF-8, whatever the locale)
        sup = supervisor_for(task["memory_mb"], root)
        outcome = sup.run(run_args(task, scenario_file, scratch / "out"), task["timeout_s"], hook)
        record.update(returncode=outcome.returncode, worker_pid=outcome.pid, worker_started=outcome.started,
                      run_s=outcome.reply["seconds"] if outcome.reply else None)
        _outcome_into(record, outcome, task, scratch / "out" / "summary.json")
    finally:
        record["elapsed_s"] = time.perf_counter() - start
        record["finished_at"] = _now()
        shutil.rmtree(scratch, ignore_errors=True)
    return record


def _outcome_into(record: dict, outcome, task: dict, summary_path: Path) -> None:
    """The status, error, metrics and summary of a run from how its worker ended and from its summary.json."""
    summary, unread = read_summary(summary_path)
    record["preflight"] = preflight_of(summary)
    tail = "\n".join(outcome.stderr.strip().splitlines()[-STDERR_LINES:])
    code = outcome.returncode
    if outcome.state == "start-timeout":
        record.update(status="failed", error=f"the worker was not ready within {START_TIMEOUT_S:g} s of its start; killed"
                      + (f": {tail}" if tail else ""))
    elif outcome.state == "timeout":
        record.update(status="timeout", error=f"killed after the timeout of {task['timeout_s']:g} s")
    elif code is not None and code < 0:
        sig = signal.Signals(-code)
        record.update(status="crashed", signal=sig.name, error=f"killed by signal {sig.name} ({-code})" + (f"; stderr: {tail}" if tail else ""))
    elif outcome.state == "died":
        record.update(status="failed", error=f"the worker ended (exit code {code}) during the run" + (f": {tail}" if tail else ""))
    elif code != 0:
        record.update(status="failed", error=tail or f"exit code {code}")
    elif summary is None:
        record.update(status="failed", error=unread)
    else:
        record["summary"] = summary
        try:
            metrics = read_metrics(summary, task["metrics"])
        except ValueError as err:
            record.update(status="failed", error=str(err))
            return
        record.update(metrics=metrics, missing_metrics=[k for k, v in metrics.items() if v is None], status="ok")
