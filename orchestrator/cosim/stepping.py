"""The stepping loop of a fixed communication step: every FMU steps, the signals are set, the values move, a row is recorded.

One communication step k (t_k = t_0 + k h): fmi2DoStep of every instance
over [t_k, t_k+1], in order; the time signals at t_k+1 (:mod:`.manipulators`);
the algorithm's exchange calls; the recorded outputs read into the row, handed
to the sink and checked (:mod:`.observers`).  The prepared calls run from C,
for blocks of steps (:mod:`.native`), or from Python when no C compiler is
found: the same calls in the same order either way.
"""

from __future__ import annotations

import functools
import time as _time

import numpy as np
from fmpy.fmi2 import fmi2True

from . import native
from .calls import CallMark, run_calls
from .stopping import EXCHANGING

#: wall time of one call of the C stepping loop [s]: it checks for SIGINT/SIGTERM (and reports progress) between calls
BLOCK_SECONDS = 0.05


class Steps:
    """What the stepping loop of one run works with, and how far it got.

    Set up by the master (:class:`~.master.CoSimulation`): ``loaded`` (the
    instances, in stepping order), ``signals`` (signal writers), ``exchange``
    (the algorithm's calls after each step), ``recorders`` and ``row`` (the
    recorded outputs' calls and the row they fill), ``recording`` (the
    sink, the divergence check: :class:`~.observers.recording.Recording`),
    ``times``, ``step_size``, ``n_steps``, ``stop`` (its ``signum`` is set by
    SIGINT/SIGTERM), ``watchdog`` (or None), ``slot`` and ``live`` (what the
    watchdog reads), ``progress`` (:class:`~.observers.progress.Progress` or None).

    The loop keeps ``phase_t`` (the communication point the calls in flight
    belong to, for the error messages), ``live["rows"]`` (one past the last
    communication point done), and leaves ``spent`` (seconds in the FMUs'
    steps, in the exchange, in recording) and ``loop_time`` (its wall time,
    its own set-up excluded).
    """

    def __init__(self, loaded, start_time, step_size, n_steps, stop, watchdog, slot, live, progress):
        self.loaded, self.step_size, self.n_steps = loaded, step_size, n_steps
        self.stop, self.watchdog, self.slot, self.live, self.progress = stop, watchdog, slot, live, progress
        self.phase_t = start_time
        self.times = None  # t_0 + k h, k = 0 .. n_steps, once the run is prepared
        self.signals, self.exchange, self.recorders, self.row, self.recording = [], [], [], None, None
        self.spent = (0.0, 0.0, 0.0)
        self.loop_time = 0.0

    def partial(self):
        """The results recorded so far, or None."""
        return None if self.recording is None else self.recording.partial(self.live["rows"])


def fixed_steps(steps: Steps) -> None:
    """Take the n_steps communication steps, in C blocks when the C loop is at hand, else in Python."""
    c_loop = _c_loop(steps)
    loop0 = _time.perf_counter()
    if c_loop is not None:
        _c_blocks(steps, c_loop)
        steps.spent = tuple(c_loop.spent)
        if steps.watchdog is not None:
            steps.watchdog.slot = steps.slot
    else:
        _python_steps(steps)
    steps.loop_time = _time.perf_counter() - loop0


def _c_loop(steps: Steps):
    """The prepared calls handed to the C loop, or None (no steps, no compiler, ``AUVSYNC_C_LOOP=0``)."""
    watchdog = steps.watchdog
    if not (steps.n_steps > 0 and (fn := native.load(release_gil=watchdog is not None)) is not None):
        return None
    loaded, recording = steps.loaded, steps.recording
    steppers = [(x.fmu.native_step(), x.fmu.component, True) if x.fmi == 3 else (x.c_step, x.fmu.component) for x in loaded]
    c_loop = native.CLoop(fn, steppers, steps.signals, steps.exchange, steps.recorders, steps.row, steps.times,
                          recording.record_at.astype(np.uint8), native_of=_native_of)
    if watchdog is not None:  # it samples the C loop's marks instead of the slot
        watchdog.slot = CallMark(c_loop.mark, loaded, EXCHANGING)
        steps.live["pending"] = lambda: recording.take_rows(c_loop)
    return c_loop


def _native_of(x, vrs, sets):
    """None for an FMI 2 instance's call; an FMI 3 one's form for the C loop (auvsync_orchestrator.cosim.fmi3)."""
    return x.fmu.native_plan(vrs, sets) if x.fmi == 3 else None


def _c_blocks(steps: Steps, c_loop) -> None:
    """The steps in blocks of the C loop, each lasting about BLOCK_SECONDS; its rows to the sink after each."""
    perf = _time.perf_counter
    times, live, stop, progress, recording = steps.times, steps.live, steps.stop, steps.progress, steps.recording
    n_steps, step_size = steps.n_steps, steps.step_size
    k = 0
    block = 8  # steps per C call, adapted so that a call lasts about BLOCK_SECONDS (the latency of Ctrl-C)
    while k < n_steps:
        if stop.signum is not None:
            break
        b0 = perf()
        k_end, (failed, index, status) = c_loop.run(k, min(n_steps, k + block), step_size)
        took = perf() - b0
        block = max(1, min(c_loop.block_rows, int(block * BLOCK_SECONDS / took) if took > 0.0 else c_loop.block_rows))
        with c_loop.lock:
            n_rows = c_loop.n_rows.value  # (fewer than the loop recorded if the watchdog took some: it is ending the run)
            if n_rows:
                steps_done = c_loop.row_steps[:n_rows]
                try:
                    recording.block_out(steps_done, times[steps_done], c_loop.rows[:n_rows])
                finally:
                    c_loop.n_rows.value = 0
        live["rows"] = k_end + 1
        if failed != native.FAILED_NONE:
            raise _c_failure(steps, failed, index, status, k_end)
        if progress is not None:
            progress.after_block(k_end)
        k = k_end
        steps.phase_t = float(times[k])


def _c_failure(steps: Steps, failed, index, status, k_end):
    """The error of the call the C loop saw fail in step ``k_end``."""
    if failed == native.FAILED_STEP:
        x = steps.loaded[index]
        t_k = steps.phase_t = float(steps.times[k_end])
        return x.error(f"doStep at t = {t_k:g} s", status, time=t_k)
    steps.phase_t = float(steps.times[k_end + 1])
    calls = {native.FAILED_SIGNAL: steps.signals, native.FAILED_EXCHANGE: steps.exchange, native.FAILED_RECORD: steps.recorders}[failed]
    return calls[index].error(status)


def _python_steps(steps: Steps) -> None:
    """The steps one by one from Python, each call marked in the watchdog's slot."""
    slot, stop, live, progress = steps.slot, steps.stop, steps.live, steps.progress
    step_size, n_steps = steps.step_size, steps.n_steps
    steppers = [(x, functools.partial(x.c_step, x.fmu.component)) for x in steps.loaded]
    signals, exchange, recorders, row = steps.signals, steps.exchange, steps.recorders, steps.row
    out, check = steps.recording.out, steps.recording.check
    t_list, record_list = steps.times.tolist(), steps.recording.record_at.tolist()
    fmu_time = transfer_time = record_time = 0.0
    perf = _time.perf_counter
    phase_t = steps.phase_t
    try:
        for k in range(n_steps):
            if stop.signum is not None:
                break
            t_k = phase_t = t_list[k]
            slot[1] = k
            t0 = perf()
            for x, step in steppers:
                slot[0] = x
                status = step(t_k, step_size, fmi2True)
                if status > 1:
                    raise x.error(f"doStep at t = {t_k:g} s", status, time=t_k)
            t1 = perf()
            fmu_time += t1 - t0
            phase_t = t_list[k + 1]
            slot[0] = EXCHANGING
            for write_signal in signals:
                write_signal(phase_t)
            run_calls(exchange)
            t2 = perf()
            transfer_time += t2 - t1
            if record_list[k + 1]:
                run_calls(recorders)
                out.write(k + 1, phase_t, row)
                live["rows"] = k + 2
                check(phase_t, row)
                record_time += perf() - t2
            live["rows"] = k + 2
            if progress is not None:
                progress.after_step(k)
    finally:
        steps.phase_t = phase_t
        steps.spent = (fmu_time, transfer_time, record_time)
