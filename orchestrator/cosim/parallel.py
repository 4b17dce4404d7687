"""A process-parallel Gauss-Seidel master for fleets (``auvsync run --jobs N``).

pythonfmu runs every FMU instance of a process on that process's GIL, so
parallel stepping needs processes.  The vehicles (a vehicle FMU and its
controller FMU each) are dealt round-robin to ``jobs`` processes: this one,
the coordinator, which also holds the synchronisation FMU and the results
sink, and ``jobs - 1`` spawned workers.  The values that cross processes -
xi, xi_dot, path_ratio, path_ratio_dot of every controller, x, y of every
vehicle (the acoustic range of a networked fleet), u_d, u_d_dot of every
vehicle, and the recorded outputs - live in shared memory.  One
communication step, in the serial master's order, so the results are the
serial master's bit for bit:

1. every process steps its FMUs;
2. each process: vehicle state -> controller, controller's xi... and the
   vehicle's x, y -> shared memory; barrier;
3. coordinator: time signals and shared memory -> sync inputs, its u_d... ->
   shared memory; barrier;
4. each process: u_d -> controller, commands -> vehicle, recorded outputs
   -> shared memory (the coordinator hands the row to the sink after the
   next step's first barrier).

Measured (64 vehicles, 300 steps, idle 2-core machine, ``--jobs 2``): the
stepping loop takes 0.37 s against 0.63 s in one process (1.7x); spawning
the worker costs about a second, and on a machine whose cores are busy the
parallel run is slower than the serial one.  A worker's failure aborts the barrier
and is raised here as it was there (a :class:`CoSimulationError` or one of its
kinds, with its instance and time).  As in the serial master: every recorded row
passes the divergence check; under ``fmu_timeout`` the watchdog watches the
coordinator's steps (a hung call in any process stops them); SIGINT/SIGTERM end
the run at the end of a step (:class:`RunInterrupted`), the workers stopped; the
sync FMU's event log is written and fmi2Terminate called at the end.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import queue
import signal
import threading
import time as _time
from multiprocessing import shared_memory

import numpy as np
from fmpy.fmi2 import fmi2True

from ..common import tempdirs
from ..common.errors import ABSURD, DivergenceCheck, DivergenceError, FmuTimeoutError, RunInterrupted
from ..common.interrupts import ForcedStop, stop_on_signals
from ..results.store import MemorySink, Results
from .master import MAX_STEPS, CoSimulation, CoSimulationError, _in_order, _run_calls
from .watchdog import FmuTimeout, Watchdog

UP = ("xi", "xi_dot", "path_ratio", "path_ratio_dot")  # controller -> sync
POSITION = ("x", "y")  # vehicle -> sync (the acoustic range: propagation delays, range losses)
DOWN = ("u_d", "u_d_dot")  # sync -> controller
#: the sync FMU's inputs per vehicle, in the exchange's column order (UP, then POSITION)
SYNC_INPUTS = ("xi", "xi_dot", "ratio", "ratio_dot", "x", "y")
#: columns of the exchange array, one row per vehicle
UP_COLS, POSITION_COLS, DOWN_COLS = slice(0, 4), slice(4, 6), slice(6, 8)
N_COLS = 8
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

    def __init__(self, scenario, fmus, vehicles, with_sync, event_log=None):
        from ..fmus.system import system, with_event_log

        instances, connections, fixed, signals = system(scenario, fmus)
        instances = with_event_log(instances, scenario, event_log if with_sync else None)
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
        self.position = [(i, self.by_name[v], *_buffers(self.by_name[v], POSITION)) for i, v in zip(self.vehicles, names)]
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
        for into, items in ((UP_COLS, self.up), (POSITION_COLS, self.position)):
            for i, x, vrs, n, buf, view in items:
                if x.c_get(x.fmu.component, vrs, n, buf) > 1:
                    raise CoSimulationError(x.fail("fmi2GetReal"))
                exchange[i, into] = view

    def take_down(self, exchange):
        for i, x, vrs, n, buf, view in self.down:
            view[:] = exchange[i, DOWN_COLS]
            if x.c_set(x.fmu.component, vrs, n, buf) > 1:
                raise CoSimulationError(x.fail("fmi2SetReal"))
        _run_calls(self.after)

    def record(self, row):
        for x, vrs, n, buf, view, cols in self.recorders:
            if x.c_get(x.fmu.component, vrs, n, buf) > 1:
                raise CoSimulationError(x.fail("fmi2GetReal"))
            row[cols] = view

    def terminate(self):
        """fmi2Terminate, as the serial master ends a run (the sync FMU writes its last packet events then)."""
        self.sim._terminate(self.loaded)

    def free(self):
        self.sim._free(getattr(self, "loaded", []))


class _Sync(_Share):
    """The coordinator's share: its vehicles and the sync FMU."""

    def start(self, start_time, stop_time, columns):
        super().start(start_time, stop_time, columns)
        x = self.by_name[SYNC]
        n = len(self.scenario.vehicles)
        self.sync = x
        self.in_vrs, self.n_in, self.in_buf, self.in_view = _buffers(x, [f"{k}_{i}" for i in range(1, n + 1) for k in SYNC_INPUTS])
        self.out_vrs, self.n_out, self.out_buf, self.out_view = _buffers(x, [f"{k}_{i}" for i in range(1, n + 1) for k in DOWN])

    def exchange(self, exchange, t):
        for w in self.signals:
            w(t)
        self.in_view[:] = exchange[:, :DOWN_COLS.start].ravel()
        x = self.sync
        if x.c_set(x.fmu.component, self.in_vrs, self.n_in, self.in_buf) > 1:
            raise CoSimulationError(x.fail("fmi2SetReal"))
        if x.c_get(x.fmu.component, self.out_vrs, self.n_out, self.out_buf) > 1:
            raise CoSimulationError(x.fail("fmi2GetReal"))
        exchange[:, DOWN_COLS] = self.out_view.reshape(-1, 2)


def _worker(scenario, fmus, vehicles, times, record_at, columns, names, barrier, errors, wait_s):
    """A spawned worker: its share of the vehicles, stepped in lock-step with the coordinator.

    ``wait_s``: the longest wait at a barrier (None: no limit), so that a worker
    does not outlive a coordinator whose watchdog ended it.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the coordinator handles interrupts and stops the workers
    blocks = [shared_memory.SharedMemory(name=n) for n in names]
    exchange = np.ndarray((len(scenario.vehicles), N_COLS), dtype=np.float64, buffer=blocks[0].buf)
    row = np.ndarray((len(columns),), dtype=np.float64, buffer=blocks[1].buf)
    share = _Share(scenario, fmus, vehicles, with_sync=False)
    h = float(times[1] - times[0])
    try:
        share.start(float(times[0]), float(times[-1]), columns)

        def exchange_step(k, record):
            share.send_up(exchange)
            barrier.wait(wait_s)
            barrier.wait(wait_s)  # the coordinator has written u_d (and handed the last row to its sink)
            share.take_down(exchange)
            if record and record_at[k]:
                share.record(row)

        exchange_step(0, False)  # initialisation mode
        share.exit_init()
        exchange_step(0, True)
        for k in range(len(times) - 1):
            share.step(float(times[k]), h)
            exchange_step(k + 1, True)
        barrier.wait(wait_s)  # the last row is in shared memory
        share.terminate()
    except threading.BrokenBarrierError:
        pass  # the coordinator stopped the run
    except BaseException as err:  # noqa: BLE001 - everything goes back to the coordinator
        if isinstance(err, CoSimulationError):
            errors.put((type(err).__name__, str(err), err.instance, err.variable, err.time))
        else:
            errors.put(("CoSimulationError", f"worker for vehicles {vehicles}: {err!r}", None, None, None))
        barrier.abort()
    finally:
        share.free()
        exchange = row = None
        for b in blocks:
            b.close()
        tempdirs.remove_all()  # this process's copies of the FMUs
        errors.close()
        errors.join_thread()  # the message (if any) is out
        # Leave without finalising the interpreter: pythonfmu's binaries stay
        # loaded, and a finalisation with them loaded aborts now and then.
        os._exit(0)


def _worker_error(item) -> CoSimulationError:
    """A worker's error as it was raised there (its kind, instance, variable and time kept)."""
    kind, message, instance, variable, t = item
    cls = {"DivergenceError": DivergenceError, "FmuTimeoutError": FmuTimeoutError}.get(kind, CoSimulationError)
    return cls(message, instance=instance, variable=variable, time=t)


#: how long the workers may take to start, beyond --fmu-timeout [s] (they import numpy and fmpy and load their FMUs)
STARTUP_S = 120.0

#: what the coordinator is doing, for the watchdog's message (slot[0]; slot[1] is the step)
_PHASES = ("stepping its FMUs or exchanging values", "waiting for the worker processes (an FMU call of theirs)")


def run_parallel(scenario, fmus, stop_time, step_size, jobs, start_time=0.0, progress=None, sink=None, event_log=None,
                 fmu_timeout=None, on_abandon=None, divergence_limit=ABSURD) -> Results:
    """The Gauss-Seidel co-simulation of a fleet scenario on ``jobs`` processes (see the module docstring).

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
    if n_steps > MAX_STEPS:
        raise ValueError(f"{n_steps:.3g} steps of {step_size:g} s to t = {stop_time:g} s: more than {MAX_STEPS:.0e}; use a larger step size")
    wall0 = _time.perf_counter()
    times = start_time + step_size * np.arange(n_steps + 1)
    coordinator = _Sync(scenario, fmus, list(range(0, n, jobs)), with_sync=True, event_log=event_log)
    from ..fmus.system import system

    full = CoSimulation(*system(scenario, fmus)[:3], signals=system(scenario, fmus)[3])  # checks the whole system once
    columns = _record_names(full.instances, {i.name: full._md(i) for i in full.instances})
    out = sink if sink is not None else MemorySink()
    wanted = out.open(columns, times)
    record_at = np.ones(n_steps + 1, dtype=bool) if wanted is None else np.isin(np.arange(n_steps + 1), wanted)
    check = DivergenceCheck(columns, step_size, divergence_limit)
    ctx = mp.get_context("spawn")
    blocks = [shared_memory.SharedMemory(create=True, size=8 * n * N_COLS), shared_memory.SharedMemory(create=True, size=8 * len(columns))]
    exchange = np.ndarray((n, N_COLS), dtype=np.float64, buffer=blocks[0].buf)
    row = np.ndarray((len(columns),), dtype=np.float64, buffer=blocks[1].buf)
    barrier = ctx.Barrier(jobs)
    errors = ctx.Queue()
    worker_wait = None if fmu_timeout is None else 2.0 * fmu_timeout + 30.0
    procs = [ctx.Process(target=_worker, daemon=True,
                         args=(scenario, fmus, list(range(j, n, jobs)), times, record_at, columns, [b.name for b in blocks], barrier,
                               errors, worker_wait))
             for j in range(1, jobs)]
    written = []  # communication points handed to the sink

    def partial():
        return Results(columns, times[written], None, _time.perf_counter() - wall0, 0.0, written[-1]) if written else None

    def timed_out(slot, waited):  # the watchdog's error (from its thread)
        t = float(times[min(max(slot[1], 0), n_steps)])
        return FmuTimeoutError(f"--jobs {jobs}: the communication step at t = {t:g} s did not end within --fmu-timeout "
                               f"{fmu_timeout:g} s (waited {waited:.1f} s) while the coordinator was {slot[0]}; the run was ended",
                               partial(), time=t)

    def wait(limit=None):
        slot[0] = _PHASES[1]
        try:
            barrier.wait(limit)
        except threading.BrokenBarrierError:
            try:
                item = errors.get(timeout=30.0 if limit is None else 2.0)
            except queue.Empty:
                if limit is not None:
                    raise FmuTimeoutError(f"--jobs {jobs}: the worker processes did not start (Python, their FMUs, the "
                                          f"initialisation) within {limit:g} s (--fmu-timeout {fmu_timeout:g} s + {STARTUP_S:g} s)") from None
                raise CoSimulationError("a worker process stopped without saying why") from None
            raise _worker_error(item) from None
        slot[0] = _PHASES[0]

    pending = [None]  # the row recorded at the last exchange, complete once every process passed the next barrier

    def hand_over():
        k = pending[0]
        if k is not None:
            out.write(k, float(times[k]), row)
            written.append(k)
            pending[0] = None
            check(float(times[k]), row)  # as the serial master: the diverged row is written, then reported

    def exchange_step(k, record, limit=None):
        coordinator.send_up(exchange)
        wait(limit)
        hand_over()  # the workers write the next row only after the second barrier
        coordinator.exchange(exchange, float(times[k]))
        wait()
        coordinator.take_down(exchange)
        if record and record_at[k]:
            coordinator.record(row)
            pending[0] = k

    loop_time = 0.0
    watchdog = None if fmu_timeout is None else Watchdog(fmu_timeout, timed_out, on_abandon)
    slot = [_PHASES[0], -1] if watchdog is None else watchdog.slot
    slot[0] = _PHASES[0]
    t_now = start_time
    try:
        with stop_on_signals() as stop, contextlib.ExitStack() as watching:
            try:
                for p in procs:
                    p.start()
                coordinator.start(start_time, stop_time, columns)
                # the workers start (spawn, imports, FMUs) in about a second, more on a busy machine: a limit of their own,
                # then the watchdog on every step
                exchange_step(0, False, None if fmu_timeout is None else fmu_timeout + STARTUP_S)
                if watchdog is not None:
                    watching.enter_context(watchdog)
                coordinator.exit_init()
                exchange_step(0, True)
                loop0 = _time.perf_counter()
                for k in range(n_steps):
                    if stop.signum is not None:
                        break
                    slot[1] = k
                    t_now = float(times[k])
                    coordinator.step(t_now, step_size)
                    exchange_step(k + 1, True)
                    if progress is not None and (k & 63) == 0:
                        progress(k + 1, n_steps)
                slot[1] = n_steps
                if stop.signum is None:
                    wait()  # every worker has recorded the last row
                    hand_over()
                    coordinator.terminate()
                loop_time = _time.perf_counter() - loop0
            except (FmuTimeout, ForcedStop, CoSimulationError) as err:
                barrier.abort()
                if watchdog is not None and watchdog.fired is not None:  # whatever the hung call made of the watchdog's signal
                    raise watchdog.fired from None
                if stop.signum is not None:
                    raise RunInterrupted(stop.signum, partial(), float(times[written[-1]]) if written else None) from None
                if isinstance(err, CoSimulationError):
                    err.partial = partial()
                    if err.time is None:
                        err.time = t_now
                    raise err from None
                raise
            except BaseException:
                barrier.abort()
                raise
            if stop.signum is not None:
                barrier.abort()
                raise RunInterrupted(stop.signum, partial(), float(times[written[-1]]) if written else None)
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
