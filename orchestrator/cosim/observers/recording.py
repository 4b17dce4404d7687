"""Recording: the recorded outputs read into one row per communication point and handed to the results sink.

Results are recorded at t_0 and after every step (or at the communication
points a results sink asks for, see :mod:`auvsync_orchestrator.results`), once the
inputs of that communication point are set, so that a row holds every
recorded output at the same t_k.  Each row passes the divergence check
(:mod:`.divergence`) once it is written: a diverged row is written, then
reported.  Without a sink every row is kept in memory (a ``MemorySink``).
"""

from __future__ import annotations

import ctypes
import time as _time

import numpy as np

from ...results.store import MemorySink, Results
from ..calls import Ready, integer_getter
from .divergence import DivergenceCheck

#: the output types recorded: Real, and the Integer ones (counters, enumerations) as doubles
RECORDED_TYPES = ("Real", "Integer", "Enumeration")


def recorded_outputs(md) -> list:
    """The outputs of a model description in the order they are recorded: its Real outputs, then its Integer ones
    (each in model-description order), so that one fmi2GetReal and one Integer read fill one instance's columns."""
    outs = [v for v in md.modelVariables if v.causality == "output" and v.type in RECORDED_TYPES]
    return [v for v in outs if v.type == "Real"] + [v for v in outs if v.type != "Real"]


def reader(x, outs, into):
    """The prepared read of outputs ``outs`` of ``x`` (all Real, or all Integer) into the doubles ``into``."""
    n = len(outs)
    vrs = (ctypes.c_uint * n)(*[v.valueReference for v in outs])
    if outs[0].type == "Real":
        return Ready(x, "fmi2GetReal of the recorded outputs", x.c_get, vrs, n, into)
    ready = Ready(x, "reading the recorded Integer outputs", integer_getter(x, vrs, n, into), vrs, n, into, plain=True)
    if x.fmi == 2:  # the C loop's own fmi2GetInteger (no Python callback per row); the same values, converted alike
        ready.integers = (x.fmu._functions["fmi2GetInteger"], (ctypes.c_int * n)())
    return ready


def recorders(loaded, record):
    """The recorded outputs: their names, a row buffer, and the reads per instance that write into that row.

    ``record``: the refs to record (None: every Real and Integer output,
    instances in order, outputs in :func:`recorded_outputs` order).
    """
    names, outs_of = [], []
    wanted = None if record is None else set(record)
    for x in loaded:
        outs = recorded_outputs(x.md)
        if wanted is not None:
            outs = [v for v in outs if f"{x.name}.{v.name}" in wanted]
        if outs:
            outs_of.append((x, outs, len(names)))
            names.extend(f"{x.name}.{v.name}" for v in outs)
    row = np.empty(len(names))
    calls = []
    for x, outs, start in outs_of:
        for group in ([v for v in outs if v.type == "Real"], [v for v in outs if v.type != "Real"]):
            if group:
                into = (ctypes.c_double * len(group)).from_buffer(row, 8 * start)  # the FMU writes into the row
                calls.append(reader(x, group, into))
                start += len(group)
    return names, row, calls


class Recording:
    """The rows of one run on their way to ``sink`` (None: kept in memory), each through the divergence check.

    ``live``: the run's state shared with the watchdog; ``live["rows"]`` is
    one past the last communication point handed on.  ``wall0``: when the
    run started (``perf_counter``), for the wall time of the Results.
    """

    def __init__(self, names, times, sink, step_size, divergence_limit, live, wall0):
        self.names, self.times, self.sink, self.live, self.wall0 = names, times, sink, live, wall0
        self.out = sink if sink is not None else MemorySink()
        wanted = self.out.open(names, times)
        n = len(times)
        #: whether the row of each communication point is recorded
        self.record_at = np.ones(n, dtype=bool) if wanted is None else np.isin(np.arange(n), wanted)
        self.recorded = np.flatnonzero(self.record_at)
        self.check = DivergenceCheck(names, step_size, divergence_limit)

    def block_out(self, steps, ts, block) -> None:
        """Rows a block of the C loop recorded: to the sink and through the check, as the Python loop passes them."""
        bad = self.check.rows(ts, block)
        m = len(ts) if bad is None else bad[0] + 1  # a diverged row is written, then reported
        self.hand_on(steps[:m], ts[:m], block[:m])
        if bad is not None:
            raise bad[1]

    def hand_on(self, steps, ts, block) -> None:
        """Rows to the sink (as a block if it takes blocks), and ``live["rows"]`` past the last one it got."""
        out, live = self.out, self.live
        write_block = getattr(out, "write_block", None)
        if write_block is not None:
            write_block(steps, ts, block)
        else:
            for j in range(len(ts)):
                out.write(int(steps[j]), float(ts[j]), block[j])
                live["rows"] = int(steps[j]) + 1
        live["rows"] = int(steps[-1]) + 1

    def take_rows(self, c_loop) -> None:
        """From the watchdog's thread, while the main thread hangs in the C loop: its rows so far, to the sink."""
        if not c_loop.lock.acquire(timeout=1.0):  # the main thread hangs while handing rows on: they are its
            return
        try:
            n = c_loop.n_rows.value
            if n:
                steps = c_loop.row_steps[:n]
                self.hand_on(steps, self.times[steps], c_loop.rows[:n])
                c_loop.n_rows.value = 0
        finally:
            c_loop.lock.release()

    def kept(self, rows):
        """(times, values) of the rows recorded among the first ``rows`` communication points (with a sink: no values)."""
        if self.sink is None:
            return self.out.kept()
        return self.times[self.recorded[self.recorded < rows]], None

    def partial(self, rows):
        """The rows recorded among the first ``rows`` communication points (with a sink: their times only), or None."""
        if not rows:
            return None
        kept_times, kept_values = self.kept(rows)
        return Results(self.names, kept_times.copy(), None if kept_values is None else kept_values.copy(),
                       _time.perf_counter() - self.wall0, 0.0, rows - 1)

    def results(self, n_steps, fmu_time=0.0, transfer_time=0.0, record_time=0.0, loop_time=0.0) -> Results:
        """The Results of a run that completed its ``n_steps`` steps."""
        kept_times, kept_values = self.kept(n_steps + 1)
        return Results(self.names, kept_times, kept_values, _time.perf_counter() - self.wall0, fmu_time, n_steps, transfer_time,
                       record_time, loop_time)
