"""One process's share of the fleet: its FMUs, its local transfers, its part of the shared-memory exchange.

The exchange is an array with one row per vehicle and :data:`N_COLS`
columns: what each controller sends up to the sync FMU (:data:`UP`), the
vehicle's position (:data:`POSITION`, for the acoustic range), and what the
sync FMU sends down (:data:`DOWN`).
"""

from __future__ import annotations

import ctypes

import numpy as np
from fmpy.fmi2 import fmi2True

from ...common.errors import CoSimulationError
from ..calls import run_calls
from ..execution import Execution
from ..manipulators import signal_writers
from ..observers.recording import reader, recorded_outputs
from ..transfers import in_order

UP = ("xi", "xi_dot", "path_ratio", "path_ratio_dot")  # controller -> sync
POSITION = ("x", "y")  # vehicle -> sync (the acoustic range: propagation delays, range losses)
DOWN = ("u_d", "u_d_dot")  # sync -> controller
#: the sync FMU's inputs per vehicle, in the exchange's column order (UP, then POSITION)
SYNC_INPUTS = ("xi", "xi_dot", "ratio", "ratio_dot", "x", "y")
#: columns of the exchange array, one row per vehicle
UP_COLS, POSITION_COLS, DOWN_COLS = slice(0, 4), slice(4, 6), slice(6, 8)
N_COLS = 8
SYNC = "sync"


def subsystem(instances, connections, fixed, signals, names):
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
    return Execution(inside, conns, own_fixed, signals=own_signals, record=[]), outside


def _buffers(x, names):
    n = len(names)
    vrs = (ctypes.c_uint * n)(*[x.vars[v].valueReference for v in names])
    buf = (ctypes.c_double * n)()
    return vrs, n, buf, np.frombuffer(buf, dtype=np.float64)


def record_names(execution) -> list:
    """Column names in the serial master's order: instances in order, their Real outputs in model-description order."""
    names = []
    for inst in execution.instances:
        names += [f"{inst.name}.{v.name}" for v in recorded_outputs(execution.md(inst))]
    return names


class Share:
    """One process's FMUs: its local transfers and its part of the shared-memory exchange."""

    def __init__(self, scenario, fmus, vehicles, with_sync, event_log=None):
        from ...fmus.system import system, with_event_log

        instances, connections, fixed, signals = system(scenario, fmus)
        instances = with_event_log(instances, scenario, event_log if with_sync else None)
        names = set()
        for i in vehicles:
            v = scenario.vehicles[i].name
            names |= {v, f"{v}_ctrl"}
        if with_sync:
            names.add(SYNC)
        self.sim, self.outside = subsystem(instances, connections, fixed, signals, names)
        self.vehicles = vehicles
        self.scenario = scenario

    def start(self, start_time, stop_time, columns):
        sim = self.sim
        self.loaded = sim.instantiate()
        self.by_name = {x.name: x for x in self.loaded}
        by_inst = {i.name: i for i in sim.instances}
        for x in self.loaded:  # as Execution.initialise
            sim.enter_initialisation(x, by_inst[x.name], start_time, stop_time)
        for ref, value in sim.fixed_inputs.items():
            if ref not in self.outside:
                sim.set_fixed(self.by_name[ref.split(".")[0]], ref, value)
        self.signals = signal_writers(self.loaded, sim.signals)
        # The links to the sync FMU go through the shared-memory exchange, also for the coordinator's own vehicles.
        local = [t for t in sim.pairwise_transfers(self.loaded, sim.wiring.order) if SYNC not in (t.src.name, t.dst.name)]
        self.before = in_order([t for t in local if t.dst.name.endswith("_ctrl")])
        self.after = in_order([t for t in local if not t.dst.name.endswith("_ctrl")])
        names = [self.scenario.vehicles[i].name for i in self.vehicles]
        self.up = [(i, self.by_name[f"{v}_ctrl"], *_buffers(self.by_name[f"{v}_ctrl"], UP)) for i, v in zip(self.vehicles, names)]
        self.position = [(i, self.by_name[v], *_buffers(self.by_name[v], POSITION)) for i, v in zip(self.vehicles, names)]
        self.down = [(i, self.by_name[f"{v}_ctrl"], *_buffers(self.by_name[f"{v}_ctrl"], DOWN)) for i, v in zip(self.vehicles, names)]
        self.steppers = [(x, x.c_step, x.fmu.component) for x in self.loaded]
        self.recorders = []  # (read, its values, their columns)
        for x in self.loaded:
            outs = recorded_outputs(x.md)
            for group in ([v for v in outs if v.type == "Real"], [v for v in outs if v.type != "Real"]):
                if group:
                    first = columns.index(f"{x.name}.{group[0].name}")
                    into = (ctypes.c_double * len(group))()
                    self.recorders.append((reader(x, group, into), np.frombuffer(into, dtype=np.float64), slice(first, first + len(group))))

    def exit_init(self):
        for x in self.loaded:
            self.sim.call(x, "exitInitializationMode", x.fmu.exitInitializationMode)

    def step(self, t, h):
        for x, step, comp in self.steppers:
            if step(comp, t, h, fmi2True) > 1:
                raise CoSimulationError(x.fail(f"doStep at t = {t:g} s"))

    def send_up(self, exchange):
        run_calls(self.before)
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
        run_calls(self.after)

    def record(self, row):
        for read, view, cols in self.recorders:
            status = read.call()
            if status > 1:
                raise read.error(status)
            row[cols] = view

    def terminate(self):
        """fmi2Terminate, as the serial master ends a run (the sync FMU writes its last packet events then)."""
        self.sim.terminate(self.loaded)

    def free(self):
        self.sim.free(getattr(self, "loaded", []))


class SyncShare(Share):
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
