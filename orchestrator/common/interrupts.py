"""Stop a run cleanly on SIGINT (Ctrl-C) and SIGTERM.

Python runs a signal handler in the main thread at the next bytecode it
executes.  During a co-simulation that is very often bytecode of an FMU's
embedded Python (a pythonfmu slave runs in the host's interpreter, on the
master's thread): the default SIGINT handler then raises KeyboardInterrupt
*inside the FMU*, whose C layer reports it as "Fatal py exception
encountered" - an interrupt misreported as an FMU failure.

So, while a run lasts, :func:`stop_on_signals` replaces the handlers of
SIGINT and SIGTERM with one that only records the signal.  The master looks
at :attr:`StopRequest.signum` between communication steps and ends the run
there, with the results so far.  A second signal while the first is pending
(an FMU call that does not return) raises :class:`ForcedStop` where the main
thread is; the master reports that as an interrupt too.  The previous
handlers come back when the run ends.  Outside the main thread (where
Python cannot install handlers) nothing is installed.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class ForcedStop(BaseException):
    """Raised by a second interrupt while the first one waits for the current step to end."""


class StopRequest:
    """The first stop signal received (``signum``), or None."""

    def __init__(self):
        self.signum = None

    def __call__(self, signum, frame):
        if self.signum is not None:
            raise ForcedStop(signum)
        self.signum = signum


@contextmanager
def stop_on_signals(signals=SIGNALS):
    """Record SIGINT/SIGTERM in a :class:`StopRequest` instead of raising, for the duration of the block."""
    stop = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {}
    try:
        for s in signals:
            previous[s] = signal.signal(s, stop)
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
