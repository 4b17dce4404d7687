"""The parent's side of a long-lived worker (:mod:`.worker`): start it, hand it runs, watch it, replace it.

A :class:`Supervisor` owns one worker process at a time.  :meth:`~Supervisor.run`
sends one run and waits for its reply up to the run's deadline; whatever
ends the worker instead (a crash, the address-space limit, a kill) is the
outcome of that run only: the worker is reaped, and the next run starts a new
one.  A run past its deadline has the worker's process group killed
(SIGKILL).  Each worker gets a private scratch folder as ``TMPDIR`` (what it
unzips, its FMUs), removed when the worker is replaced or stopped, and its
file descriptors 1 and 2 go to a log file there, whose end since the run
began is that run's ``stderr`` when the worker dies.

:func:`supervisor_for` keeps one supervisor per thread of the process (a Dask
worker runs its tasks in threads), so that every task a thread runs reuses
the same worker; a thread's worker is stopped when the process exits, or
when a supervisor is next asked for after the thread has ended.
"""

from __future__ import annotations

import atexit
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

#: how long a new worker may take to import what it needs before it is ready [s] (before the run's own timeout starts)
START_TIMEOUT_S = 120.0
#: bytes of the log's end kept as the stderr of a run whose worker died
LOG_TAIL = 16_000
#: the environment of a worker: one thread per numerical library, figures never on a screen
THREADS_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


@dataclass
class Outcome:
    """How one run in a worker ended: ``state`` ``done`` (a reply), ``died`` (the worker ended), ``timeout`` or
    ``start-timeout`` (the worker was not ready within :data:`START_TIMEOUT_S`)."""

    state: str
    returncode: int | None
    stderr: str
    #: the reply of a run that ended (None otherwise): returncode, stderr, seconds, reused, created, leaving
    reply: dict | None = None
    #: the worker was started for this run (its start is in the run's time)
    started: bool = False
    #: the worker's process id
    pid: int | None = None


class Supervisor:
    """One long-lived worker process at a time, for runs with this address-space limit and scratch root."""

    def __init__(self, memory_mb: int = 0, scratch_root: str | None = None):
        self.memory_mb, self.scratch_root = int(memory_mb), scratch_root
        self.proc: subprocess.Popen | None = None
        self.scratch: str | None = None
        self._reply_fd: int | None = None
        self._buffer = b""
        self._log = None
        self._start_pid: int | None = None
        #: workers started, and those that ended while running a run (crash, limit, kill, timeout)
        self.starts = 0
        self.replaced = 0

    # --- the worker's life ---------------------------------------------------------------
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def _start(self, deadline: float) -> Outcome | None:
        """Start a worker and wait for its ``ready`` line; an Outcome (died, timeout) when it never got there."""
        root = self.scratch_root if self.scratch_root and Path(self.scratch_root).is_dir() else None
        self.scratch = tempfile.mkdtemp(prefix="auvsync-worker-", dir=root)
        self._log = open(Path(self.scratch) / "worker.log", "w+b")
        read_fd, write_fd = os.pipe()
        cmd = [sys.executable, "-m", "auvsync_orchestrator.campaign.worker", "--reply-fd", str(write_fd), "--memory-mb", str(self.memory_mb)]
        env = dict(os.environ, **THREADS_ENV, TMPDIR=self.scratch)
        try:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=self._log, stderr=self._log, cwd=self.scratch, env=env,
                                         pass_fds=(write_fd,), start_new_session=True)
        finally:
            os.close(write_fd)
        self._reply_fd, self._buffer = read_fd, b""
        self._start_pid = self.proc.pid
        self.starts += 1
        ready = self._read_line(deadline)
        if isinstance(ready, dict) and ready.get("ready"):
            return None
        return self._ended(ready, 0, deadline)

    def stop(self) -> None:
        """End the worker (closing its input ends it; a kill if it does not) and remove its scratch folder."""
        proc, self.proc = self.proc, None
        if proc is not None:
            try:
                proc.stdin.close()
            except OSError:
                pass
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                _kill_group(proc)
                proc.wait()
        if self._reply_fd is not None:
            os.close(self._reply_fd)
            self._reply_fd = None
        if self._log is not None:
            self._log.close()
            self._log = None
        if self.scratch is not None:
            shutil.rmtree(self.scratch, ignore_errors=True)
            self.scratch = None

    # --- one run -----------------------------------------------------------------------------
    def run(self, args: list, timeout_s: float, test_hook: str | None = None) -> Outcome:
        """Run ``auvsync run ARGS`` in the worker (started first if there is none); how it ended.

        ``timeout_s`` is the run's, from the request on: a worker started for the run has
        :data:`START_TIMEOUT_S` for its start besides.
        """
        started = not self.alive()
        if started:
            self.stop()
            failed = self._start(time.monotonic() + START_TIMEOUT_S)
            if failed is not None:
                failed.started, failed.pid = True, self._start_pid
                if failed.state == "timeout":  # (not the run's timeout: it never started)
                    failed.state = "start-timeout"
                return failed
        deadline = time.monotonic() + timeout_s
        pid = self.proc.pid
        offset = self._log.seek(0, os.SEEK_END)
        try:
            self.proc.stdin.write((json.dumps({"args": list(args), "test_hook": test_hook}) + "\n").encode())
            self.proc.stdin.flush()
        except OSError:  # (it died between runs: its input is closed)
            pass
        reply = self._read_line(deadline)
        if isinstance(reply, dict) and "returncode" in reply:
            if reply.get("leaving"):  # the run left the worker in no state for another: it ends, the next run starts a new one
                self.replaced += 1
                self.stop()
            return Outcome("done", reply["returncode"], reply.get("stderr", ""), reply, started, pid)
        outcome = self._ended(reply, offset, deadline)
        outcome.started, outcome.pid = started, pid
        return outcome

    def _ended(self, reply, offset: int, deadline: float) -> Outcome:
        """The worker did not reply: it died, or its time ran out (killed now); reaped, its log's end kept."""
        timed_out = reply == "timeout"
        if timed_out:
            _kill_group(self.proc)
        try:
            returncode = self.proc.wait(timeout=max(1.0, deadline - time.monotonic()) if not timed_out else 30)
        except subprocess.TimeoutExpired:  # (its reply pipe closed, the process not yet gone)
            _kill_group(self.proc)
            returncode = self.proc.wait()
        self._log.flush()
        self._log.seek(offset)
        tail = self._log.read()[-LOG_TAIL:].decode("utf-8", "replace")
        self.replaced += 1
        self.stop()
        return Outcome("timeout" if timed_out else "died", returncode, tail)

    def _read_line(self, deadline: float):
        """The next JSON line on the reply pipe; "timeout" past the deadline, None at its end (the worker is gone)."""
        while b"\n" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                return "timeout"
            ready, _, _ = select.select([self._reply_fd], [], [], left)
            if not ready:
                continue
            chunk = os.read(self._reply_fd, 1 << 16)
            if not chunk:
                return None
            self._buffer += chunk
        line, _, self._buffer = self._buffer.partition(b"\n")
        try:
            return json.loads(line)
        except ValueError:
            return None


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


_BY_THREAD: dict = {}
_LOCK = threading.Lock()


def supervisor_for(memory_mb: int, scratch_root: str | None) -> Supervisor:
    """This thread's supervisor for runs with this memory limit and scratch root (a new one when either changed).

    The workers it retires (this thread's, for other limits; those of threads that have ended, which would
    otherwise idle until the process exits) are stopped after the lock is released: a stop may wait for a
    worker's exit, and other threads need the lock meanwhile."""
    key = threading.get_ident()
    with _LOCK:
        alive = {t.ident for t in threading.enumerate()}
        retired = [_BY_THREAD.pop(k) for k in [k for k in _BY_THREAD if k not in alive]]
        sup = _BY_THREAD.get(key)
        if sup is not None and (sup.memory_mb, sup.scratch_root) != (int(memory_mb), scratch_root):
            retired.append(sup)
            sup = None
        if sup is None:
            sup = _BY_THREAD[key] = Supervisor(memory_mb, scratch_root)
    for old in retired:
        old.stop()
    return sup


@atexit.register
def stop_all() -> None:
    """Stop every worker of this process (at its exit; a campaign's end in this process)."""
    with _LOCK:
        sups = list(_BY_THREAD.values())
        _BY_THREAD.clear()
    for sup in sups:
        sup.stop()
