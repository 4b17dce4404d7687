"""A process-parallel Gauss-Seidel master for fleets (``auvsync run --jobs N``).

pythonfmu runs every FMU instance of a process on that process's GIL, so
parallel stepping needs processes.  The vehicles (a vehicle FMU and its
controller FMU each) are dealt round-robin to ``jobs`` processes: this one,
the coordinator, which also holds the synchronisation FMU and the results
sink, and ``jobs - 1`` spawned workers.  The values that cross processes -
xi, xi_dot, path_ratio, path_ratio_dot of every controller, u_d, u_d_dot of
every vehicle, and the recorded outputs - live in shared memory.  One
communication step, in the serial master's order, so the results are the
serial master's bit for bit:

1. every process steps its FMUs;
2. each process: vehicle state -> controller, controller's xi... -> shared
   memory; barrier;
3. coordinator: time signals and shared memory -> sync inputs, its u_d... ->
   shared memory; barrier;
4. each process: u_d -> controller, commands -> vehicle, recorded outputs
   -> shared memory (the coordinator hands the row to the sink after the
   next step's first barrier).

Measured (64 vehicles, 300 steps, idle 2-core machine, ``--jobs 2``): the
stepping loop takes 0.37 s against 0.63 s in one process (1.7x); spawning
the worker costs about a second, and on a machine whose cores are busy the
parallel run is slower than the serial one.  A worker's failure aborts the barrier
and its message is raised here as a :class:`CoSimulationError`; so is an
interrupt, after which the workers are stopped.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import queue
import shutil
import signal
import threading
import time as _time
from multiprocessing import shared_memory

import numpy as np
from fmpy.fmi2 import fmi2True

from .master import CoSimulation, CoSimulationError, Results, _in_order, _run_calls
from .results import MemorySink

UP = ("xi", "xi_dot", "path_ratio", "path_ratio_dot")  # controller -> sync
DOWN = ("u_d", "u_d_dot")  # sync -> controller
SYNC = "sync"


def _subsystem(instances, connections, fixed, signals, names):
    """The instances in ``names`` with their own connections; inputs fed from outside become fixed (set by the exchange)."""
    inside = [i for i in instances if i.name in names]
    conns = [c for c in connections if c.source.split(".")[0] in names and c.target.split(".")[0] in names]
    own_fixed = {k: v for k, v in fixed.items() if k.split(".")[0] in names}
    outside = set()
    for c in connections:
        if c.target.split(".")[0] in names and c.source.split(".")[0] not in names:
            own_fixed[c.target] = 0.0
            outside.add(c.target)
    own_signals = [(refs, fn) for refs, fn in signals if all(r.split(".")[0] in names for r in refs)]
    return CoSimulation(inside, conns, own_fixed, signals=own_signals, record=[]), outside


def _buffers(x, names):
    n = len(names)
    vrs = (ctypes.c_uint * n)(*[x.vars[v].valueReference for v in names])
    buf = (ctypes.c_double * n)()
    return vrs, n, buf, np.frombuffer(buf, dtype=np.float64)


def _record_names(sim_instances, descriptions):
    """Column names in the serial master's order: instances in order, their Real outputs in model-description order."""
    names = []
    for inst in sim_instances:
        md = descriptions[inst.name]
        names += [f"{inst.name}.{v.name}" for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return names


class _Share:
    """One process's FMUs: its local transfers and its part of the shared-memory exchange."""

    def __init__(self, scenario, fmus, vehicles, with_sync):
        from .run import system

        instances, connections, fixed, signals = system(scenario, fmus)
        names = set()
        for i in vehicles:
            v = scenario.vehicles[i].name
            names |= {v, f"{v}_ctrl"}
        if with_sync:
            names.add(SYNC)
        self.sim, self.outside = _subsystem(instances, connections, fixed, signals, names)
        self.vehicles = vehicles
        self.scenario = scenario

    def start(self, start_time, stop_time, columns):
        sim = self.sim
        self.loaded = sim._instantiate()
        self.by_name = {x.name: x for x in self.loaded}
        by_inst = {i.name: i for i in sim.instances}
        for x in self.loaded:  # as CoSimulation._initialise
            sim._enter_initialisation(x, by_inst[x.name], start_time, stop_time)
        for ref, value in sim.fixed_inputs.items():
            if ref not in self.outside:
                inst, var = ref.split(".")
                x = self.by_name[inst]
                sim._call(x, f"set {ref}", x.fmu.setReal, [x.vars[var].valueReference], [float(value)])
        self.signals = sim._signal_writers(self.loaded)
        # The links to the sync FMU go through the shared-memory exchange, also for the coordinator's own vehicles.
        local = [t for t in sim._transfers(self.loaded, sim._order) if SYNC not in (t.src.name, t.dst.name)]
        self.before = _in_order([t for t in local if t.dst.name.endswith("_ctrl")])
        self.after = _in_order([t for t in local if not t.dst.name.endswith("_ctrl")])
        names = [self.scenario.vehicles[i].name for i in self.vehicles]
        self.up = [(i, self.by_name[f"{v}_ctrl"], *_buffers(self.by_name[f"{v}_ctrl"], UP)) for i, v in zip(self.vehicles, names)]
        self.down = [(i, self.by_name[f"{v}_ctrl"], *_buffers(self.by_name[f"{v}_ctrl"], DOWN)) for i, v in zip(self.vehicles, names)]
        self.steppers = [(x, x.c_step, x.fmu.component) for x in self.loaded]
        self.recorders = []
        for x in self.loaded:
            outs = [v.name for v in x.md.modelVariables if v.causality == "output" and v.type == "Real"]
            first = columns.index(f"{x.name}.{outs[0]}")
            self.recorders.append((x, *_buffers(x, outs), slice(first, first + len(outs))))

    def exit_init(self):
        for x in self.loaded:
            self.sim._call(x, "exitInitializationMode", x.fmu.exitInitializationMode)

    def step(self, t, h):
        for x, step, comp in self.steppers:
            if step(comp, t, h, fmi2True) > 1:
                raise CoSimulationError(x.fail(f"doStep at t = {t:g} s"))

    def send_up(self, exchange):
        _run_calls(self.before)
        for i, x, vrs, n, buf, view in self.up:
            if x.c_get(x.fmu.component, vrs, n, buf) > 1:
                raise CoSimulationError(x.fail("fmi2GetReal"))
            exchange[i, :4] = view

    def take_down(self, exchange):
        for i, x, vrs, n, buf, view in self.down:
            view[:] = exchange[i, 4:6]
            if x.c_set(x.fmu.component, vrs, n, buf) > 1:
                raise CoSimulationError(x.fail("fmi2SetReal"))
        _run_calls(self.after)

    def record(self, row):
        for x, vrs, n, buf, view, cols in self.recorders:
            if x.c_get(x.fmu.component, vrs, n, buf) > 1:
                raise CoSimulationError(x.fail("fmi2GetReal"))
            row[cols] = view

    def free(self):
        self.sim._free(getattr(self, "loaded", []))


class _Sync(_Share):
    """The coordinator's share: its vehicles and the sync FMU."""

    def start(self, start_time, stop_time, columns):
        super().start(start_time, stop_time, columns)
        x = self.by_name[SYNC]
        n = len(self.scenario.vehicles)
        self.sync = x
        self.in_vrs, self.n_in, self.in_buf, self.in_view = _buffers(
            x, [f"{k}_{i}" for i in range(1, n + 1) for k in ("xi", "xi_dot", "ratio", "ratio_dot")])
        self.out_vrs, self.n_out, self.out_buf, self.out_view = _buffers(x, [f"{k}_{i}" for i in range(1, n + 1) for k in DOWN])

    def exchange(self, exchange, t):
        for w in self.signals:
            w(t)
        self.in_view[:] = exchange[:, :4].ravel()
        x = self.sync
        if x.c_set(x.fmu.component, self.in_vrs, self.n_in, self.in_buf) > 1:
            raise CoSimulationError(x.fail("fmi2SetReal"))
        if x.c_get(x.fmu.component, self.out_vrs, self.n_out, self.out_buf) > 1:
            raise CoSimulationError(x.fail("fmi2GetReal"))
        exchange[:, 4:6] = self.out_view.reshape(-1, 2)


def _worker(scenario, fmus, vehicles, times, record_at, columns, names, barrier, errors):
    """A spawned worker: its share of the vehicles, stepped in lock-step with the coordinator."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the coordinator handles interrupts and stops the workers
    blocks = [shared_memory.SharedMemory(name=n) for n in names]
    exchange = np.ndarray((len(scenario.vehicles), 6), dtype=np.float64, buffer=blocks[0].buf)
    row = np.ndarray((len(columns),), dtype=np.float64, buffer=blocks[1].buf)
    share = _Share(scenario, fmus, vehicles, with_sync=False)
    h = float(times[1] - times[0])
    try:
        share.start(float(times[0]), float(times[-1]), columns)

        def exchange_step(k, record):
            share.send_up(exchange)
            barrier.wait()
            barrier.wait()  # the coordinator has written u_d (and handed the last row to its sink)
            share.take_down(exchange)
            if record and record_at[k]:
                share.record(row)

        exchange_step(0, False)  # initialisation mode
        share.exit_init()
        exchange_step(0, True)
        for k in range(len(times) - 1):
            share.step(float(times[k]), h)
            exchange_step(k + 1, True)
        barrier.wait()  # the last row is in shared memory
    except threading.BrokenBarrierError:
        pass  # the coordinator stopped the run
    except BaseException as err:  # noqa: BLE001 - everything goes back to the coordinator
        errors.put(str(err) if isinstance(err, CoSimulationError) else f"worker for vehicles {vehicles}: {err!r}")
        barrier.abort()
    finally:
        share.free()
        exchange = row = None
        for b in blocks:
            b.close()
        for folder in _extracted_folders():  # this process's copies of the FMUs
            shutil.rmtree(folder, ignore_errors=True)
        errors.close()
        errors.join_thread()  # the message (if any) is out
        # Leave without finalising the interpreter: pythonfmu's binaries stay
        # loaded, and a finalisation with them loaded aborts now and then.
        os._exit(0)


def _extracted_folders():
    from . import master

    return list(master._EXTRACTED.values())


def run_parallel(scenario, fmus, stop_time, step_size, jobs, start_time=0.0, progress=None, sink=None) -> Results:
    """The Gauss-Seidel co-simulation of a fleet scenario on ``jobs`` processes (see the module docstring)."""
    if not scenario.fleet:
        raise ValueError("--jobs needs a fleet scenario (vehicles with a [sync] block)")
    n = len(scenario.vehicles)
    if not (isinstance(jobs, int) and 2 <= jobs <= n):
        raise ValueError(f"--jobs must be a whole number from 2 to the number of vehicles ({n}), got {jobs!r}")
    n_steps = int(round((stop_time - start_time) / step_size))
    if n_steps < 1 or abs(start_time + n_steps * step_size - stop_time) > 1e-9 * max(1.0, abs(stop_time)):
        raise ValueError(f"stop time {stop_time} is not a whole number of steps of {step_size} from {start_time}")
    wall0 = _time.perf_counter()
    times = start_time + step_size * np.arange(n_steps + 1)
    coordinator = _Sync(scenario, fmus, list(range(0, n, jobs)), with_sync=True)
    from .run import system

    full = CoSimulation(*system(scenario, fmus)[:3], signals=system(scenario, fmus)[3])  # checks the whole system once
    columns = _record_names(full.instances, {i.name: full._md(i) for i in full.instances})
    out = sink if sink is not None else MemorySink()
    wanted = out.open(columns, times)
    record_at = np.ones(n_steps + 1, dtype=bool) if wanted is None else np.isin(np.arange(n_steps + 1), wanted)
    ctx = mp.get_context("spawn")
    blocks = [shared_memory.SharedMemory(create=True, size=8 * n * 6), shared_memory.SharedMemory(create=True, size=8 * len(columns))]
    exchange = np.ndarray((n, 6), dtype=np.float64, buffer=blocks[0].buf)
    row = np.ndarray((len(columns),), dtype=np.float64, buffer=blocks[1].buf)
    barrier = ctx.Barrier(jobs)
    errors = ctx.Queue()
    procs = [ctx.Process(target=_worker, daemon=True,
                         args=(scenario, fmus, list(range(j, n, jobs)), times, record_at, columns, [b.name for b in blocks], barrier, errors))
             for j in range(1, jobs)]
    written = []  # communication points handed to the sink

    def wait():
        try:
            barrier.wait()
        except threading.BrokenBarrierError:
            try:
                message = errors.get(timeout=30.0)
            except queue.Empty:
                message = "a worker process stopped without saying why"
            raise CoSimulationError(message) from None

    pending = [None]  # the row recorded at the last exchange, complete once every process passed the next barrier

    def hand_over():
        k = pending[0]
        if k is not None:
            out.write(k, float(times[k]), row)
            written.append(k)
            pending[0] = None

    def exchange_step(k, record):
        coordinator.send_up(exchange)
        wait()
        hand_over()  # the workers write the next row only after the second barrier
        coordinator.exchange(exchange, float(times[k]))
        wait()
        coordinator.take_down(exchange)
        if record and record_at[k]:
            coordinator.record(row)
            pending[0] = k

    loop_time = 0.0
    try:
        for p in procs:
            p.start()
        coordinator.start(start_time, stop_time, columns)
        exchange_step(0, False)
        coordinator.exit_init()
        exchange_step(0, True)
        loop0 = _time.perf_counter()
        for k in range(n_steps):
            coordinator.step(float(times[k]), step_size)
            exchange_step(k + 1, True)
            if progress is not None and (k & 63) == 0:
                progress(k + 1, n_steps)
        wait()  # every worker has recorded the last row
        hand_over()
        loop_time = _time.perf_counter() - loop0
    except BaseException as err:
        barrier.abort()
        if isinstance(err, CoSimulationError):
            partial = None
            if written:
                partial = Results(columns, times[written], None, _time.perf_counter() - wall0, 0.0, written[-1])
            raise CoSimulationError(str(err), partial) from None
        raise
    finally:
        for p in procs:
            if p.pid is None:  # never started (a failed start is the error being raised)
                continue
            p.join(timeout=30.0)
            if p.is_alive():
                p.terminate()
        coordinator.free()
        exchange = row = None
        for b in blocks:
            b.close()
            b.unlink()
    kept = times[np.flatnonzero(record_at)]
    values = None
    if sink is None:
        kept, values = out.kept()
    return Results(columns, kept, values, _time.perf_counter() - wall0, 0.0, n_steps, 0.0, 0.0, loop_time)
