"""A watchdog that ends an FMU call which does not return (``--fmu-timeout``).

A hung FMU call cannot be cancelled from Python directly: the master's
thread is inside a C function (fmi2DoStep, ...), and for a pythonfmu FMU
inside the FMU's Python code, running under the GIL on that same thread.
What works, measured with the hanging test FMU (``tests/faulty``):

1. The master marks each FMU call it makes (a slot holding the instance and
   the step number: two stores per call, no system call).  A watchdog thread
   samples the slot every ``timeout / 4`` s; when it has not changed for
   ``timeout`` s, the call is hung.
2. The watchdog sends SIGALRM to the main thread (``pthread_kill``).  Our
   handler raises :class:`FmuTimeout`.  A Python FMU that sleeps, waits or
   loops in Python code gets the exception where it is (Python runs handlers
   between bytecodes, and ``time.sleep`` is woken by the signal), its C layer
   returns fmi2Error, and the master ends the run with a
   :class:`~auvsync_orchestrator.common.errors.FmuTimeoutError` and the partial results.
3. A call blocked in native code that no signal interrupts never runs the
   handler.  After a grace period the watchdog gives up on the main thread:
   it hands the error (with the partial results) to ``on_abandon`` - the
   run writes its files there, within :data:`WRITE_BUDGET_S` - removes the process's temporary folders
   (:mod:`auvsync_orchestrator.common.tempdirs`) and ends the process with ``os._exit(1)``.
4. Native code that holds the GIL starves every Python thread, this one
   too; ``faulthandler.dump_traceback_later``, re-armed by the watchdog
   while the run makes progress, then ends the process from C after
   ``2 * timeout + grace`` s with the threads' tracebacks on stderr (the
   results in memory are lost in that case).  Steps 3 and 4 end the process,
   so they are armed only when the caller gives ``on_abandon`` (the CLI does;
   a library caller without it gets steps 1 and 2).
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
import time

from ..common import tempdirs

#: the time ``on_abandon`` has to write the run's files (the summary of the rows kept) before the C-level fallback
#: ends the process anyway [s]
WRITE_BUDGET_S = 60.0


class FmuTimeout(BaseException):
    """Raised in the main thread by the watchdog's signal (BaseException: an FMU's ``except Exception`` does not swallow it)."""


class Watchdog:
    """Watches the slot ``[instance or phase, step index]`` the master writes before each FMU call."""

    def __init__(self, timeout: float, describe, on_abandon=None, grace: float | None = None):
        """``describe(slot) -> FmuTimeoutError`` builds the error; ``on_abandon(error)`` runs before the process ends."""
        if not (timeout > 0.0 and timeout < float("inf")):
            raise ValueError(f"the FMU timeout must be a positive number of seconds, got {timeout!r}")
        self.timeout = float(timeout)
        self.grace = float(grace) if grace is not None else min(max(2.0, self.timeout), 10.0)
        self.slot = [None, -1]
        self.describe = describe
        self.on_abandon = on_abandon
        self.fired = None  # the FmuTimeoutError, once the watchdog has fired
        self.acknowledged = threading.Event()  # the master has seen the timeout and ended the run
        self._stop = threading.Event()
        self._thread = None
        self._main = threading.main_thread().ident
        self._previous = None
        self._armed_c = False

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGALRM, self._raise)
        self._thread = threading.Thread(target=self._watch, name="auvsync-fmu-watchdog", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self.acknowledged.set()
        if self._thread is not None:
            self._thread.join()
        if self._armed_c:
            faulthandler.cancel_dump_traceback_later()
        if self._previous is not None:
            signal.signal(signal.SIGALRM, self._previous)
        return False

    def _raise(self, signum, frame):
        if self.fired is not None:
            raise FmuTimeout(str(self.fired))

    def _watch(self):
        period = max(0.01, self.timeout / 4.0)
        seen = (None, None)
        since = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            current = (id(self.slot[0]), self.slot[1])
            if current != seen:
                seen, since = current, now
                if self.on_abandon is not None:
                    self._arm_c()
                continue
            if now - since < self.timeout:
                continue
            self.fired = self.describe(list(self.slot), now - since)
            if self._previous is not None:
                signal.pthread_kill(self._main, signal.SIGALRM)
            if self.acknowledged.wait(self.grace):
                return
            # the main thread did not come back: write what is known and end the process
            if self.on_abandon is not None:
                if self._armed_c:  # this thread runs, so the GIL is free: the files get a deadline of their own
                    self._arm_c(WRITE_BUDGET_S)
                try:
                    self.on_abandon(self.fired)
                finally:
                    tempdirs.remove_all()  # the extracted FMUs (the hung call's binary stays mapped)
                    os._exit(1)
            return

    def _arm_c(self, after: float | None = None):
        try:
            faulthandler.dump_traceback_later(after or 2.0 * self.timeout + self.grace, exit=True, file=sys.__stderr__ or sys.stderr)
        except (OSError, ValueError, AttributeError):  # no stderr with a file descriptor (e.g. captured): no C-level fallback
            return
        self._armed_c = True
