"""A run ended early: by SIGINT/SIGTERM (:mod:`auvsync_orchestrator.common.interrupts`) or by the watchdog (:mod:`.watchdog`).

SIGINT/SIGTERM end the run at the end of the current step (in the C loop,
of the current block of steps: about ``BLOCK_SECONDS`` of them), as a
:class:`RunInterrupted`; a call that outlives ``fmu_timeout`` is ended by the
watchdog, as an :class:`FmuTimeoutError` that names the call.  Each carries
the results recorded so far.
"""

from __future__ import annotations

from ..common.errors import FmuTimeoutError, RunInterrupted
from .calls import Loaded

#: what the watchdog's slot holds while the values move between the FMUs
EXCHANGING = "the exchange of values between the FMUs (fmi2GetReal/fmi2SetReal)"


def python_fmu_on_main_thread():
    """The instance name of the pythonfmu slave whose code the main thread is running, or None."""
    import sys
    import threading

    frame = sys._current_frames().get(threading.main_thread().ident)
    while frame is not None:
        slave = frame.f_locals.get("self")
        name = getattr(slave, "instance_name", None)
        if isinstance(name, str) and hasattr(slave, "do_step"):
            return name
        frame = frame.f_back
    return None


def timeout_error(slot, waited, live, loaded, timeout) -> FmuTimeoutError:
    """The error for a hung call (called by the watchdog's thread); partial results from the rows recorded so far.

    ``slot``: the watchdog's [instance or phase, step]; ``live``: the run's
    state (times, rows, how to make the partial results); ``loaded``: the
    run's instances; ``timeout``: the watchdog's [s].
    """
    what, k = slot
    exchanging = isinstance(what, str) and "exchange" in what
    if not isinstance(what, Loaded):  # between FMU calls of ours: a Python FMU's frame on the main thread says which one
        name = python_fmu_on_main_thread()
        what = next((x for x in loaded if x.name == name), what)
    times = live.get("times")
    t = float(times[min(max(k, 0) + (1 if exchanging else 0), len(times) - 1)]) if times is not None else None
    doing = "fmi2GetReal/fmi2SetReal (the exchange of values)" if exchanging else live.get("call", "a call")
    call = f"FMU instance {what.name!r} ({what.md.modelName}): {doing}" if isinstance(what, Loaded) else (what or "an FMU call")
    at = f" at t = {t:g} s" if t is not None else ""
    err = FmuTimeoutError(
        f"{call}{at} did not return within --fmu-timeout {timeout:g} s (waited {waited:.1f} s); the run was ended",
        instance=what.name if isinstance(what, Loaded) else None, time=t,
    )
    if live.get("pending") is not None:  # rows the C loop recorded in the block it is stuck in
        live["pending"]()
    rows = live.get("rows", 0)
    if rows and live.get("partial") is not None:
        err.partial = live["partial"](rows)
    return err


def stopped(stop, watchdog, partial, t):
    """The exception for a run ended by a signal or by the watchdog (whatever the FMU made of it)."""
    if stop.signum is not None:
        return RunInterrupted(stop.signum, partial, float(partial.time[-1]) if partial is not None else None)
    err = watchdog.fired if watchdog is not None and watchdog.fired is not None else FmuTimeoutError(f"an FMU call timed out at t = {t:g} s")
    err.partial = partial
    return err


def ended_early(stop, watchdog) -> bool:
    """Whether a signal or the watchdog ended the run (an FMU error then is what the FMU made of it)."""
    return stop.signum is not None or (watchdog is not None and watchdog.fired is not None)
