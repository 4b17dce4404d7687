"""Run one campaign run in a fresh child process and turn whatever happens into its record.

This is what a Dask worker executes.  The child (:mod:`.child`) runs
``auvsync run`` on the run's scenario, written as TOML into a scratch
folder; the child's ``summary.json`` gives the metrics.  Every outcome is a
record, never an exception:

=========== ==============================================================
status      meaning
=========== ==============================================================
``ok``      exit 0, every metric read from ``summary.json``; a metric that is
            null there (undefined for this run, e.g. ``network.delivery_ratio``
            before any packet arrived) is kept as null and named in the
            record's ``missing_metrics`` (a run that diverged does not exit 0:
            the master's divergence check fails it)
``failed``  a non-zero exit (the error is the end of the child's stderr),
            a metric path absent from ``summary.json``, or FMUs that are not
            the campaign's (then no child is started)
``crashed`` the child was killed by a signal (``signal`` names it)
``timeout`` still running after ``timeout_s``: its process group is killed
=========== ==============================================================

The child's ``TMPDIR`` is its scratch folder, removed when the run ends, so
nothing it unpacks outlives it, whichever way it ends.

Every record also keeps ``preflight``: the run's pre-flight findings
(:mod:`orchestrator.scenario.preflight`) from its ``summary.json``, whatever its
status (None when the child wrote no summary).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from .paths import PathError, get_path
from .spec import TEST_HOOKS_ENV, hook_folder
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

    Checked before each child starts: a child that found an FMU missing or
    stale would build it, racing the other runs that load the same file.
    """
    from ..fmus.build import SPECS, sync_spec
    from ..fmus.build import is_current as python_current
    from ..fmus.cfmu.package import file_name
    from ..fmus.cfmu.package import is_current as c_current
    from ..fmus.impl import parse_impl
    from .records import file_sha256

    choice = parse_impl(impl)
    roles = {**SPECS, **({"sync": sync_spec(fleet_size)} if fleet_size else {})}
    for role, spec in roles.items():
        c = choice[role] == "c"
        name = file_name(spec) if c else f"{spec.model_identifier}.fmu"
        path = Path(fmu_dir) / name
        is_current = c_current if c else python_current
        if not path.is_file():
            return f"{path}: missing (the campaign started with it)"
        if expected.get(name) != file_sha256(path):
            return f"{path}: changed since the campaign started (its sha256 differs from manifest.json)"
        if not is_current(spec, path):
            return f"{path}: older than the FMU sources (they changed during the campaign); rebuild and start a --fresh campaign"
    return None


def read_preflight(path: Path):
    """The pre-flight findings of a run's summary.json (a failed or interrupted run writes them too); None without one."""
    try:
        findings = json.loads(Path(path).read_text()).get("preflight")
    except (OSError, ValueError, AttributeError):
        return None
    return findings if isinstance(findings, list) else None


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def execute_run(task: dict) -> dict:
    """Run ``task`` (a dict made by :func:`.runner.task_for`) and return its record (a dict)."""
    record = {k: task[k] for k in ("index", "run_id", "point", "repetition", "seed", "parameters")}
    record.update(status=None, error=None, returncode=None, signal=None, metrics={}, missing_metrics=[], summary=None, preflight=None,
                  host=socket.gethostname(), worker=_worker_address(), started_at=_now())
    root = task.get("scratch_root")
    scratch = Path(tempfile.mkdtemp(prefix=f"auvsync-{task['run_id']}-", dir=root if root and Path(root).is_dir() else None))
    start = time.perf_counter()
    try:
        impl = task.get("impl", "python")
        problem = check_fmus(task["fmu_dir"], task["fmus"], task["fleet_size"], impl) if task["engine"] == "cosim" else None
        if problem:
            record.update(status="failed", error=problem)
            return record
        scenario_file = scratch / f"{task['scenario_name']}.toml"
        scenario_file.write_text(dumps(task["scenario"]), encoding="utf-8")  # (TOML is UTF-8, whatever the locale)
        cmd = [sys.executable, "-m", "orchestrator.campaign.child", "--memory-mb", str(task["memory_mb"])]
        hook = task.get("test_hook")
        hooks = hook_folder() if hook else None
        if hook and hooks is None:  # a task that asks for a test hook on a worker of a normal run
            record.update(status="failed", error=f"test hook {hook!r} refused: {TEST_HOOKS_ENV} names no folder on this worker")
            return record
        if hook == "lose-worker-once":  # TEST ONLY: the first attempt kills its worker, a retry runs normally
            marker = hooks / f"lost-{task['campaign']}-{task['run_id']}"
            hook = None if marker.exists() else "kill-worker"
            marker.touch()
        if hook:
            cmd += ["--test-hook", hook]
        cmd += ["--", str(scenario_file), "--out", str(scratch / "out"), "--engine", task["engine"], "--quiet", "--no-results-file"]
        if task["engine"] == "cosim":  # (the reference engine uses no FMUs, and `run` refuses --fmus with it)
            cmd += ["--fmus", str(task["fmu_dir"]), *(["--impl", impl] if impl != "python" else [])]
        # TMPDIR: what the child unzips (its FMUs) or builds lands in the scratch folder, removed below even when it was killed
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg",
                   TMPDIR=str(scratch))
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=scratch, env=env,
                                start_new_session=True, text=True)
        try:
            _, stderr = proc.communicate(timeout=task["timeout_s"])
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            _, stderr = proc.communicate()
            record.update(status="timeout", error=f"killed after the timeout of {task['timeout_s']:g} s")
        finally:
            if proc.poll() is None:  # interrupted (the worker is shutting down): leave nothing behind
                _kill_group(proc)
                proc.wait()
        record["returncode"] = proc.returncode
        record["preflight"] = read_preflight(scratch / "out" / "summary.json")
        tail = "\n".join(stderr.strip().splitlines()[-STDERR_LINES:])
        if record["status"] is None:
            if proc.returncode < 0:
                sig = signal.Signals(-proc.returncode)
                record.update(status="crashed", signal=sig.name, error=f"killed by signal {sig.name} ({-proc.returncode})"
                              + (f"; stderr: {tail}" if tail else ""))
            elif proc.returncode != 0:
                record.update(status="failed", error=tail or f"exit code {proc.returncode}")
            else:
                summary_path = scratch / "out" / "summary.json"
                try:
                    summary = json.loads(summary_path.read_text())
                    record["summary"] = summary
                    record["metrics"] = read_metrics(summary, task["metrics"])
                    record["missing_metrics"] = [k for k, v in record["metrics"].items() if v is None]
                    record["status"] = "ok"
                except (OSError, ValueError) as err:
                    record.update(status="failed", error=str(err))
    finally:
        record["elapsed_s"] = time.perf_counter() - start
        record["finished_at"] = _now()
        shutil.rmtree(scratch, ignore_errors=True)
    return record
