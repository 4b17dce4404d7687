"""A fixed-step co-simulation master on ``fmpy.fmi2.FMU2Slave``: one run of an execution by an algorithm.

:class:`CoSimulation` is an :class:`~.execution.Execution` (the instances,
their wiring and their life) that runs: from ``start_time`` to ``stop_time``
with communication step h (time t_k = t_0 + k h, never accumulated), by a
master algorithm of :mod:`.algorithms` (``gauss-seidel`` or ``jacobi``).
Every algorithm starts with the same initialisation: parameters set,
initialisation mode entered, inputs resolved in dependency order,
initialisation mode left, inputs resolved again.  Inputs driven by known
functions of time (``signals``, :mod:`.manipulators`) are set at every t_k
before the connections.  The observers (:mod:`.observers`) record the rows
into the results sink, check each for divergence, and report progress.

When things go wrong: a failing FMU call is a :class:`CoSimulationError`
naming the instance, the call and the time; every recorded row is checked,
in order, once it is written (:class:`~.observers.divergence.DivergenceCheck`);
SIGINT/SIGTERM end the run at the end of the current step, and a call that
outlives ``fmu_timeout`` is ended by :mod:`.watchdog` (:mod:`.stopping`).
Each carries the results recorded so far.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from ..common.errors import ABSURD, MAX_STEPS, CoSimulationError, DivergenceError, RunInterrupted
from ..common.interrupts import ForcedStop, stop_on_signals
from ..fmus.wiring import SystemError_
from ..results.store import Results
from .algorithms import ALGORITHMS, MASTERS
from .calls import run_calls
from .execution import Execution
from .manipulators import signal_writers
from .observers.progress import progress_of
from .observers.recording import Recording, recorders
from .stepping import Steps
from .stopping import ended_early, stopped, timeout_error
from .transfers import in_order
from .watchdog import FmuTimeout, Watchdog

__all__ = ["MASTERS", "MAX_STEPS", "CoSimulation", "CoSimulationError", "SystemError_", "n_steps_of"]



def n_steps_of(start_time: float, stop_time: float, step_size: float) -> int:
    """The number of communication steps from ``start_time`` to ``stop_time``; a ValueError unless whole and at most MAX_STEPS."""
    if not (step_size > 0.0 and math.isfinite(step_size)):
        raise ValueError(f"step size must be a positive number, got {step_size!r}")
    if not (stop_time > start_time and math.isfinite(stop_time)):
        raise ValueError(f"stop time must be a finite number after the start time {start_time}, got {stop_time!r}")
    n_steps = int(round((stop_time - start_time) / step_size))
    if abs(start_time + n_steps * step_size - stop_time) > 1e-9 * max(1.0, abs(stop_time)):
        raise ValueError(f"stop time {stop_time} is not a whole number of steps of {step_size} from {start_time}")
    check_steps(n_steps, step_size, stop_time)
    return n_steps


def check_steps(n_steps: int, step_size: float, stop_time: float) -> None:
    if n_steps > MAX_STEPS:
        raise ValueError(f"{n_steps:.3g} steps of {step_size:g} s to t = {stop_time:g} s: more than {MAX_STEPS:.0e}; use a larger step size")


class CoSimulation(Execution):
    """A wired system of FMU instances, ready to run."""

    _loaded_now: list = []

    def run(self, stop_time: float, step_size: float, master: str = "gauss-seidel", start_time: float = 0.0, progress=None,
            fmu_timeout: float | None = None, on_abandon=None, divergence_limit: float = ABSURD, sink=None) -> Results:
        """Run from ``start_time`` to ``stop_time`` with communication step ``step_size``.

        See the module docstring for what is raised when things go wrong.
        ``master``: the algorithm's name (:data:`MASTERS`);
        ``fmu_timeout`` [s]: end an FMU call that takes longer (None: no watchdog);
        ``on_abandon(error)``: called (from the watchdog's thread) before the process
        ends when a hung call cannot be interrupted; ``divergence_limit``: the
        largest magnitude a recorded output may take; ``progress(k, n_steps)``:
        called now and then with the steps done.

        Without a ``sink`` every row is kept in memory and returned in the
        Results.  With one (see :mod:`auvsync_orchestrator.results`), the rows go to
        it: only the communication points it asks for are read, checked and
        handed over, and the returned Results carry the times of those rows,
        no values (``values`` is None) and the timings.
        """
        if master not in ALGORITHMS:  # (the registry itself: an algorithm added to it is known at once)
            raise ValueError(f"master must be one of {tuple(ALGORITHMS)}, got {master!r}")
        n_steps = n_steps_of(start_time, stop_time, step_size)
        algorithm = ALGORITHMS[master]()
        with stop_on_signals() as stop:
            if fmu_timeout is None:
                return self._run(stop_time, step_size, algorithm, start_time, progress, stop, None, divergence_limit, n_steps, sink)
            watchdog = Watchdog(fmu_timeout, self._timeout_error, on_abandon)
            self._watchdog = watchdog
            with watchdog:
                return self._run(stop_time, step_size, algorithm, start_time, progress, stop, watchdog, divergence_limit, n_steps, sink)

    def _timeout_error(self, slot, waited):
        """The error for a hung call (called by the watchdog's thread)."""
        return timeout_error(slot, waited, self.live, self._loaded_now, self._watchdog.timeout)

    def _run(self, stop_time, step_size, algorithm, start_time, progress, stop, watchdog, divergence_limit, n_steps, sink) -> Results:
        wall0 = _time.perf_counter()
        slot = self.slot = watchdog.slot if watchdog is not None else [None, -1]
        live = self.live = {"rows": 0, "times": None, "partial": None, "call": "instantiate"}
        loaded = self._instantiate_watched(stop, watchdog, start_time)
        steps = Steps(loaded, start_time, step_size, n_steps, stop, watchdog, slot, live, progress_of(progress, n_steps))
        try:
            self._loaded_now = loaded
            self._prepare(steps, algorithm, start_time, stop_time, sink, divergence_limit, wall0)
            self._first_row(steps)
            algorithm.take_steps(steps)
            if stop.signum is not None:
                rows = live["rows"]
                raise RunInterrupted(stop.signum, steps.recording.partial(rows), float(steps.times[rows - 1]))
            slot[0] = "terminate"
            self.terminate(loaded)
        except CoSimulationError as err:
            self.free(loaded)
            raise self._failed(err, steps) from None
        except (FmuTimeout, ForcedStop):
            self.free(loaded)
            raise stopped(stop, watchdog, steps.partial(), steps.phase_t) from None
        except BaseException:
            self.free(loaded)
            raise
        self.free(loaded)
        return steps.recording.results(n_steps, *steps.spent, steps.loop_time)

    def _instantiate_watched(self, stop, watchdog, start_time):
        """The instances; a failure that a signal or the watchdog caused is raised as what ended the run."""
        try:
            self.slot[0] = "instantiation of the FMUs"
            return self.instantiate()
        except (FmuTimeout, ForcedStop):
            raise stopped(stop, watchdog, None, start_time) from None
        except CoSimulationError:
            if ended_early(stop, watchdog):
                raise stopped(stop, watchdog, None, start_time) from None
            raise

    def _prepare(self, steps: Steps, algorithm, start_time, stop_time, sink, divergence_limit, wall0) -> None:
        """Initialise the instances; the algorithm's exchange, the signals, the recording; the inputs of t_0 resolved."""
        loaded, live = steps.loaded, steps.live
        live["call"] = "initialisation"
        steps.slot[0] = "initialisation of the FMUs"
        self.initialise(loaded, start_time, stop_time)
        resolve = in_order(self.staged_transfers(loaded))
        steps.exchange = algorithm.exchange(self, loaded, resolve)
        steps.signals = signal_writers(loaded, self.signals)
        rec_names, steps.row, steps.recorders = recorders(loaded, self.record)
        steps.times = start_time + steps.step_size * np.arange(steps.n_steps + 1)
        recording = steps.recording = Recording(rec_names, steps.times, sink, steps.step_size, divergence_limit, live, wall0)
        live.update(times=steps.times, partial=recording.partial)
        run_calls(resolve)

    @staticmethod
    def _first_row(steps: Steps) -> None:
        """The row of t_0, recorded and checked (if the sink wants it)."""
        recording, live = steps.recording, steps.live
        t0 = float(steps.times[0])
        if recording.record_at[0]:
            run_calls(steps.recorders)
            recording.out.write(0, t0, steps.row)
        live["rows"] = 1
        if recording.record_at[0]:
            recording.check(t0, steps.row)
        live["call"] = "doStep"

    @staticmethod
    def _failed(err: CoSimulationError, steps: Steps):
        """What a failed run raises: the error with its time, a hint of what grew, the partial results."""
        if ended_early(steps.stop, steps.watchdog):
            return stopped(steps.stop, steps.watchdog, steps.partial(), steps.phase_t)
        phase_t = steps.phase_t
        if err.time is None:
            err.time = phase_t
            err.args = (f"{err} (at t = {phase_t:g} s)",)
        if not isinstance(err, DivergenceError) and steps.recording is not None:
            err.args = (str(err) + steps.recording.check.growth_hint(),)
        err.partial = steps.partial()
        return err
