"""The coordinator of the parallel master: this process's share, the workers, the barriers, the results sink."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import queue
import threading
import time as _time
from multiprocessing import shared_memory

import numpy as np

from ...common.errors import ABSURD, CoSimulationError, FmuTimeoutError, RunInterrupted
from ...common.interrupts import ForcedStop, stop_on_signals
from ...results.store import Results
from ..execution import Execution
from ..master import check_steps
from ..observers.progress import progress_of
from ..observers.recording import Recording
from ..watchdog import FmuTimeout, Watchdog
from .shares import N_COLS, SyncShare, record_names
from .worker import worker, worker_error

#: how long the workers may take to start, beyond --fmu-timeout [s] (they import numpy and fmpy and load their FMUs)
STARTUP_S = 120.0

#: what the coordinator is doing, for the watchdog's message (slot[0]; slot[1] is the step)
_PHASES = ("stepping its FMUs or exchanging values", "waiting for the worker processes (an FMU call of theirs)")


def run_parallel(scenario, fmus, stop_time, step_size, jobs, start_time=0.0, progress=None, sink=None, event_log=None,
                 fmu_timeout=None, on_abandon=None, divergence_limit=ABSURD) -> Results:
    """The Gauss-Seidel co-simulation of a fleet scenario on ``jobs`` processes (see :mod:`auvsync_orchestrator.cosim.parallel`).

    As :meth:`CoSimulation.run`: ``event_log`` (the sync FMU's packet events),
    ``fmu_timeout`` and ``on_abandon`` (the watchdog, on the coordinator: a
    step of any process that does not end within ``fmu_timeout`` s ends the
    run), the divergence check of every recorded row, SIGINT/SIGTERM at the
    end of the current step (:class:`RunInterrupted`); each error carries the
    rows handed to the sink so far.
    """
    if not scenario.fleet:
        raise ValueError("--jobs needs a fleet scenario (vehicles with a [sync] block)")
    n = len(scenario.vehicles)
    if not (isinstance(jobs, int) and 2 <= jobs <= n):
        raise ValueError(f"--jobs must be a whole number from 2 to the number of vehicles ({n}), got {jobs!r}")
    n_steps = int(round((stop_time - start_time) / step_size))
    if n_steps < 1 or abs(start_time + n_steps * step_size - stop_time) > 1e-9 * max(1.0, abs(stop_time)):
        raise ValueError(f"stop time {stop_time} is not a whole number of steps of {step_size} from {start_time}")
    check_steps(n_steps, step_size, stop_time)
    wall0 = _time.perf_counter()
    times = start_time + step_size * np.arange(n_steps + 1)
    run = _Coordinator(scenario, fmus, jobs, times, sink, event_log, fmu_timeout, on_abandon, divergence_limit, wall0)
    loop_time = run.run(stop_time, progress_of(progress, n_steps))
    return run.recording.results(n_steps, fmu_time=run.fmu_time, loop_time=loop_time)


class _Coordinator:
    """One parallel run: this process's share (with the sync FMU), the workers and what they share."""

    def __init__(self, scenario, fmus, jobs, times, sink, event_log, fmu_timeout, on_abandon, divergence_limit, wall0):
        from ...fmus.system import system

        n = len(scenario.vehicles)
        self.jobs, self.times, self.n_steps, self.fmu_timeout, self.wall0 = jobs, times, len(times) - 1, fmu_timeout, wall0
        self.step_size = float(times[1] - times[0])
        self.share = SyncShare(scenario, fmus, list(range(0, n, jobs)), with_sync=True, event_log=event_log)
        instances, connections, fixed, signals = system(scenario, fmus)
        columns = record_names(Execution(instances, connections, fixed, signals=signals))  # checks the whole system once
        self.columns = columns
        self.recording = Recording(columns, times, sink, self.step_size, divergence_limit, {}, wall0)
        self.watchdog = None if fmu_timeout is None else Watchdog(fmu_timeout, self.timed_out, on_abandon)
        self.slot = [_PHASES[0], -1] if self.watchdog is None else self.watchdog.slot
        self.slot[0] = _PHASES[0]
        ctx = mp.get_context("spawn")
        self.blocks = [shared_memory.SharedMemory(create=True, size=8 * n * N_COLS), shared_memory.SharedMemory(create=True, size=8 * len(columns)),
                       shared_memory.SharedMemory(create=True, size=8 * jobs)]  # the time in doStep of each process [s]
        self.exchange = np.ndarray((n, N_COLS), dtype=np.float64, buffer=self.blocks[0].buf)
        self.row = np.ndarray((len(columns),), dtype=np.float64, buffer=self.blocks[1].buf)
        self.barrier = ctx.Barrier(jobs)
        self.errors = ctx.Queue()
        worker_wait = None if fmu_timeout is None else 2.0 * fmu_timeout + 30.0
        self.procs = [ctx.Process(target=worker, daemon=True,
                                  args=(scenario, fmus, list(range(j, n, jobs)), times, self.recording.record_at, columns,
                                        [b.name for b in self.blocks], self.barrier, self.errors, worker_wait))
                      for j in range(1, jobs)]
        self.written = []  # communication points handed to the sink
        self.pending = None  # the row recorded at the last exchange, complete once every process passed the next barrier
        self.t_now = float(times[0])
        self.fmu_time = 0.0  # in every process's doStep calls, summed [s]

    def partial(self):
        written = self.written
        return Results(self.columns, self.times[written], None, _time.perf_counter() - self.wall0, 0.0, written[-1]) if written else None

    def timed_out(self, slot, waited):
        """The watchdog's error (from its thread)."""
        t = float(self.times[min(max(slot[1], 0), self.n_steps)])
        return FmuTimeoutError(f"--jobs {self.jobs}: the communication step at t = {t:g} s did not end within --fmu-timeout "
                               f"{self.fmu_timeout:g} s (waited {waited:.1f} s) while the coordinator was {slot[0]}; the run was ended",
                               self.partial(), time=t)

    def wait(self, limit=None):
        """At the barrier with the workers; a worker's failure raised as it was raised there."""
        self.slot[0] = _PHASES[1]
        try:
            self.barrier.wait(limit)
        except threading.BrokenBarrierError:
            try:
                item = self.errors.get(timeout=30.0 if limit is None else 2.0)
            except queue.Empty:
                if limit is not None:
                    raise FmuTimeoutError(f"--jobs {self.jobs}: the worker processes did not start (Python, their FMUs, the "
                                          f"initialisation) within {limit:g} s (--fmu-timeout {self.fmu_timeout:g} s + {STARTUP_S:g} s)") from None
                raise CoSimulationError("a worker process stopped without saying why") from None
            raise worker_error(item) from None
        self.slot[0] = _PHASES[0]

    def hand_over(self):
        k = self.pending
        if k is not None:
            t = float(self.times[k])
            self.recording.out.write(k, t, self.row)
            self.written.append(k)
            self.pending = None
            self.recording.check(t, self.row)  # as the serial master: the diverged row is written, then reported

    def exchange_step(self, k, record, limit=None):
        # (no local name for the shared arrays: a traceback holding one would keep _close from releasing the memory)
        share = self.share
        share.send_up(self.exchange)
        self.wait(limit)
        self.hand_over()  # the workers write the next row only after the second barrier
        share.exchange(self.exchange, float(self.times[k]))
        self.wait()
        share.take_down(self.exchange)
        if record and self.recording.record_at[k]:
            share.record(self.row)
            self.pending = k

    def run(self, stop_time, progress) -> float:
        """The run, its workers stopped and its shared memory released however it ends; the stepping loop's wall time."""
        try:
            with stop_on_signals() as stop, contextlib.ExitStack() as watching:
                try:
                    loop_time = self._steps(stop, watching, stop_time, progress)
                except (FmuTimeout, ForcedStop, CoSimulationError) as err:
                    self.barrier.abort()
                    failure = self._failed(err, stop)
                    if failure is None:
                        raise
                    raise failure from None
                except BaseException:
                    self.barrier.abort()
                    raise
                if stop.signum is not None:
                    self.barrier.abort()
                    raise RunInterrupted(stop.signum, self.partial(), float(self.times[self.written[-1]]) if self.written else None)
        finally:
            self._close()
        return loop_time

    def _steps(self, stop, watching, stop_time, progress) -> float:
        share, times, slot, watchdog = self.share, self.times, self.slot, self.watchdog
        for p in self.procs:
            p.start()
        share.start(float(times[0]), stop_time, self.columns)
        # the workers start (spawn, imports, FMUs) in about a second, more on a busy machine: a limit of their own,
        # then the watchdog on every step
        self.exchange_step(0, False, None if self.fmu_timeout is None else self.fmu_timeout + STARTUP_S)
        if watchdog is not None:
            watching.enter_context(watchdog)
        share.exit_init()
        self.exchange_step(0, True)
        loop0 = _time.perf_counter()
        for k in range(self.n_steps):
            if stop.signum is not None:
                break
            slot[1] = k
            self.t_now = float(times[k])
            share.step(self.t_now, self.step_size)
            self.exchange_step(k + 1, True)
            if progress is not None:
                progress.after_step(k)
        slot[1] = self.n_steps
        if stop.signum is None:
            self.wait()  # every worker has recorded the last row (and its time in doStep)
            self.hand_over()
            share.terminate()
            self.fmu_time = share.fmu_time + float(np.ndarray((self.jobs,), dtype=np.float64, buffer=self.blocks[2].buf)[1:].sum())
        return _time.perf_counter() - loop0

    def _failed(self, err, stop):
        """What the run raises for a failure, a timeout or an interrupt seen in its steps."""
        watchdog = self.watchdog
        if watchdog is not None and watchdog.fired is not None:  # whatever the hung call made of the watchdog's signal
            return watchdog.fired
        if stop.signum is not None:
            return RunInterrupted(stop.signum, self.partial(), float(self.times[self.written[-1]]) if self.written else None)
        if isinstance(err, CoSimulationError):
            err.partial = self.partial()
            if err.time is None:
                err.time = self.t_now
            return err
        return None  # raised as it is

    def _close(self):
        for p in self.procs:
            if p.pid is None:  # never started (a failed start is the error being raised)
                continue
            p.join(timeout=30.0)
            if p.is_alive():
                p.terminate()
        self.share.free()
        self.exchange = self.row = None
        for b in self.blocks:
            b.close()
            b.unlink()
