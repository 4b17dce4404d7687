"""Prototype of the process-parallel Gauss-Seidel master, measured against the serial one and the real one (--jobs).

    python benchmarks/parallel_proto.py [--vehicles 64] [--jobs 2] [--horizon 3]

pythonfmu runs every FMU instance of a process on that process's GIL, so
parallel stepping needs processes.  Here the vehicles (vehicle + controller
FMU pairs) are dealt round-robin to ``--jobs`` worker processes; the
synchronisation FMU stays in the coordinating process.  (With ``share``, the coordinator
also steps one worker's share, so that ``--jobs`` processes run in all.)
The values that
cross processes - xi, xi_dot, path_ratio, path_ratio_dot of each controller
and u_d, u_d_dot of each vehicle - live in one shared-memory array.  One
communication step, in the serial master's order (so results are the same):

1. every FMU steps (workers: their pairs; coordinator: the sync FMU);
2. workers: vehicle state -> controller, controller's xi... -> shared memory;
   barrier;
3. coordinator: shared memory -> sync inputs, sync's u_d... -> shared memory;
   barrier;
4. workers: u_d -> controller, commands -> vehicle.

Two barriers per step.  It prints the wall time of the stepping loop of
both masters, the speed-up, and the largest difference of the final vehicle
positions (0 when the parallel master computes the same thing).  The serial
figure is :func:`auvsync_orchestrator.run.run_cosim` recording one row only, so
neither side pays for recording.
"""

from __future__ import annotations

import argparse
import ctypes
import multiprocessing as mp
import os
import time
from multiprocessing import shared_memory
from pathlib import Path

from common import tree_fmus, use_tree  # benchmarks/ (this script's folder) is on sys.path

ROOT = Path(__file__).resolve().parent.parent
use_tree(ROOT)

import numpy as np  # noqa: E402
from fmpy.fmi2 import fmi2True  # noqa: E402

from auvsync_orchestrator.common.errors import CoSimulationError  # noqa: E402
from auvsync_orchestrator.cosim.manipulators import signal_writers  # noqa: E402
from auvsync_orchestrator.cosim.master import CoSimulation  # noqa: E402
from auvsync_orchestrator.fmus.system import SYNC, fmu_paths, system  # noqa: E402
from auvsync_orchestrator.results.store import MemorySink  # noqa: E402
from auvsync_orchestrator.run import run_cosim  # noqa: E402
from auvsync_orchestrator.scenario import ring_fleet  # noqa: E402

H = 0.01
CPU: list = []  # CPU seconds of each process's stepping loop, per parallel run (coordinator first)
UP = ("xi", "xi_dot", "path_ratio", "path_ratio_dot")  # controller -> sync
DOWN = ("u_d", "u_d_dot")  # sync -> controller


def _subsystem(instances, connections, fixed, names):
    """The instances in ``names`` with their own connections; inputs fed from outside become fixed (set by hand)."""
    inside = [i for i in instances if i.name in names]
    conns = [c for c in connections if c.source.split(".")[0] in names and c.target.split(".")[0] in names]
    own_fixed = {k: v for k, v in fixed.items() if k.split(".")[0] in names}
    for c in connections:
        if c.target.split(".")[0] in names and c.source.split(".")[0] not in names:
            own_fixed[c.target] = 1.0
    return inside, conns, own_fixed


def _buffers(x, names):
    n = len(names)
    vrs = (ctypes.c_uint * n)(*[x.vars[v].valueReference for v in names])
    buf = (ctypes.c_double * n)()
    return vrs, n, buf, np.frombuffer(buf, dtype=np.float64)


class _Side:
    """One process's share of the system: its FMUs, local transfers and shared-memory exchange."""

    def __init__(self, n, names, vehicles):
        sc = ring_fleet(n, 1.0, H)
        fmus = fmu_paths(tree_fmus(ROOT), n)
        instances, connections, fixed, signals = system(sc, fmus)
        inside, conns, own_fixed = _subsystem(instances, connections, fixed, names)
        own_signals = [(refs, fn) for refs, fn in signals if all(r.split(".")[0] in names for r in refs)]
        self.sim = CoSimulation(inside, conns, own_fixed, signals=own_signals, record=[])
        self.vehicles = vehicles  # 0-based vehicle indices handled here
        self.specs = sc.vehicles

    def start(self, stop_time):
        sim = self.sim
        self.loaded = sim.instantiate()
        self.by_name = {x.name: x for x in self.loaded}
        by_inst = {i.name: i for i in sim.instances}
        for x in self.loaded:  # parameters, setupExperiment, enterInitializationMode: as Execution.initialise
            inst = by_inst[x.name]
            reals = [(x.vars[p].valueReference, float(v)) for p, v in inst.parameters.items() if x.vars[p].type == "Real"]
            ints = [(x.vars[p].valueReference, int(v)) for p, v in inst.parameters.items() if x.vars[p].type != "Real"]
            if reals:
                x.fmu.setReal([a for a, _ in reals], [b for _, b in reals])
            if ints:
                x.fmu.setInteger([a for a, _ in ints], [b for _, b in ints])
            x.fmu.setupExperiment(None, 0.0, stop_time)
            x.fmu.enterInitializationMode()
        for ref, value in sim.fixed_inputs.items():
            inst, var = ref.split(".")
            if (inst == SYNC) or var not in DOWN:
                self.by_name[inst].fmu.setReal([self.by_name[inst].vars[var].valueReference], [float(value)])
        self.signals = signal_writers(self.loaded, sim.signals)
        for w in self.signals:
            w(0.0)
        self.local = sim.pairwise_transfers(self.loaded, sim.wiring.order)
        self.steppers = [(x.c_step, x.fmu.component) for x in self.loaded]

    def exit_init(self):
        for x in self.loaded:
            x.fmu.exitInitializationMode()

    def step(self, t):
        for step, comp in self.steppers:
            if step(comp, t, H, fmi2True) > 1:
                raise CoSimulationError(f"doStep failed at t = {t}")


class _Worker(_Side):
    def __init__(self, n, vehicles):
        names = set()
        for i in vehicles:
            names |= {f"v{i + 1}", f"v{i + 1}_ctrl"}
        super().__init__(n, names, vehicles)

    def start(self, stop_time):
        super().start(stop_time)
        # local transfers split at the exchange: state -> controller before, commands -> vehicle after
        self.before = [t for t in self.local if t.dst.name.endswith("_ctrl")]
        self.after = [t for t in self.local if not t.dst.name.endswith("_ctrl")]
        self.up = [(i, self.by_name[f"v{i + 1}_ctrl"], *_buffers(self.by_name[f"v{i + 1}_ctrl"], UP)) for i in self.vehicles]
        self.down = [(i, self.by_name[f"v{i + 1}_ctrl"], *_buffers(self.by_name[f"v{i + 1}_ctrl"], DOWN)) for i in self.vehicles]

    def send_up(self, shm):
        for t in self.before:
            t.read()
            t.write()
        for i, x, vrs, n, buf, view in self.up:
            x.c_get(x.fmu.component, vrs, n, buf)
            shm[i, :4] = view

    def take_down(self, shm):
        for i, x, vrs, n, buf, view in self.down:
            view[:] = shm[i, 4:6]
            x.c_set(x.fmu.component, vrs, n, buf)
        for t in self.after:
            t.read()
            t.write()

    def positions(self):
        out = {}
        for i in self.vehicles:
            x = self.by_name[f"v{i + 1}"]
            out[i] = x.fmu.getReal([x.vars["x"].valueReference, x.vars["y"].valueReference])
        return out


class _Coordinator(_Side):
    def __init__(self, n):
        super().__init__(n, {SYNC}, [])

    def start(self, stop_time):
        super().start(stop_time)
        x = self.by_name[SYNC]
        n = len(self.specs)
        self.sync = x
        self.in_names = [f"{k}_{i}" for i in range(1, n + 1) for k in ("xi", "xi_dot", "ratio", "ratio_dot")]
        self.in_vrs, self.n_in, self.in_buf, self.in_view = _buffers(x, self.in_names)
        self.out_names = [f"{k}_{i}" for i in range(1, n + 1) for k in ("u_d", "u_d_dot")]
        self.out_vrs, self.n_out, self.out_buf, self.out_view = _buffers(x, self.out_names)

    def exchange(self, shm, t):
        for w in self.signals:
            w(t)
        self.in_view[:] = shm[:, :4].ravel()
        x = self.sync
        x.c_set(x.fmu.component, self.in_vrs, self.n_in, self.in_buf)
        x.c_get(x.fmu.component, self.out_vrs, self.n_out, self.out_buf)
        shm[:, 4:6] = self.out_view.reshape(-1, 2)


def _worker_main(n, vehicles, steps, shm_name, barrier, results):
    shm_block = shared_memory.SharedMemory(name=shm_name)
    shm = np.ndarray((n, 6), dtype=np.float64, buffer=shm_block.buf)
    w = _Worker(n, vehicles)
    w.start(steps * H)

    def exchange():
        w.send_up(shm)
        barrier.wait()
        barrier.wait()  # the coordinator has written u_d
        w.take_down(shm)

    exchange()
    w.exit_init()
    exchange()
    barrier.wait()  # ready
    cpu = time.process_time()
    for k in range(steps):
        w.step(k * H)
        exchange()
    results.put((time.process_time() - cpu, w.positions()))
    shm = None  # release the view before closing the block
    shm_block.close()


def parallel(n, jobs, steps, share=False):
    """Loop time and final positions; ``share``: the coordinator also steps one worker's share of vehicles."""
    ctx = mp.get_context("spawn")
    block = shared_memory.SharedMemory(create=True, size=n * 6 * 8)
    shm = np.ndarray((n, 6), dtype=np.float64, buffer=block.buf)
    spawned = range(1, jobs) if share else range(jobs)
    barrier = ctx.Barrier(len(spawned) + 1)
    results = ctx.Queue()
    procs = [ctx.Process(target=_worker_main, args=(n, list(range(j, n, jobs)), steps, block.name, barrier, results)) for j in spawned]
    for p in procs:
        p.start()
    c = _Coordinator(n)
    c.start(steps * H)
    own = _Worker(n, list(range(0, n, jobs))) if share else None
    if own is not None:
        own.start(steps * H)

    def exchange(t):
        if own is not None:
            own.send_up(shm)
        barrier.wait()  # workers have written xi...
        c.exchange(shm, t)
        barrier.wait()
        if own is not None:
            own.take_down(shm)

    exchange(0.0)
    c.exit_init()
    if own is not None:
        own.exit_init()
    exchange(0.0)
    barrier.wait()  # every process is ready: the clock starts
    t0, cpu0 = time.perf_counter(), time.process_time()
    for k in range(steps):
        c.step(k * H)
        if own is not None:
            own.step(k * H)
        exchange((k + 1) * H)
    loop = time.perf_counter() - t0
    cpus = [time.process_time() - cpu0]
    positions = own.positions() if own is not None else {}
    for _ in procs:
        cpu, pos = results.get()
        cpus.append(cpu)
        positions.update(pos)
    CPU.append(cpus)
    for p in procs:
        p.join()
    shm = None  # release the view before closing the block
    block.close()
    block.unlink()
    return loop, positions


def _burn(n):
    x = 0
    for i in range(n):
        x += i * i
    return x


def calibration(jobs, n=4_000_000):
    """Speed-up of ``jobs`` processes that only burn CPU: what the machine offers right now (1.0: one free core)."""
    t0 = time.perf_counter()
    _burn(n)
    serial_s = time.perf_counter() - t0
    with mp.get_context("spawn").Pool(jobs) as pool:
        pool.map(_burn, [10] * jobs)  # started
        t0 = time.perf_counter()
        pool.map(_burn, [n] * jobs)
        parallel_s = time.perf_counter() - t0
    return jobs * serial_s / parallel_s


class _CpuClock(MemorySink):
    """Keeps its rows and the process's CPU time when each arrives (row 0 comes just before the loop)."""

    def __init__(self, steps):
        super().__init__(steps)
        self.cpu = []

    def write(self, k, t, row):
        self.cpu.append(time.process_time())
        super().write(k, t, row)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=64)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--horizon", type=float, default=3.0)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    n, steps = args.vehicles, int(round(args.horizon / H))
    fmu_paths(tree_fmus(ROOT), n)
    print(f"{n} vehicles ({2 * n + 1} FMUs), {steps} steps of {H} s; {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    serial_times, parallel_times, shared_times = [], [], []
    serial_cpu = []
    for _ in range(args.repeats):
        sink = _CpuClock([0, steps])
        sc = ring_fleet(n, steps * H, H)
        res = run_cosim(sc, tree_fmus(ROOT), "gauss-seidel", steps * H, H, sink=sink)
        serial_times.append(res.loop_time_s)
        serial_cpu.append(sink.cpu[-1] - sink.cpu[0])
        last = sink.kept()[1][-1:]
        loop, pos = parallel(n, args.jobs, steps)
        parallel_times.append(loop)
        loop, pos_shared = parallel(n, args.jobs, steps, share=True)
        shared_times.append(loop)
    names = sink.names
    worst = 0.0
    for got in (pos, pos_shared):
        assert len(got) == n
        for i, (x, y) in got.items():
            worst = max(worst, abs(x - last[0, names.index(f"v{i + 1}.x")]), abs(y - last[0, names.index(f"v{i + 1}.y")]))
    s, p, q = min(serial_times), min(parallel_times), min(shared_times)
    print(f"  serial master (run_cosim), stepping loop:         {', '.join(f'{t:.2f}' for t in serial_times)} s")
    print(f"  parallel, {args.jobs} worker processes + coordinator:  {', '.join(f'{t:.2f}' for t in parallel_times)} s")
    print(f"  parallel, coordinator + {args.jobs - 1} worker process(es):  {', '.join(f'{t:.2f}' for t in shared_times)} s")
    print(f"  speed-up (best of each): {s / p:.2f}x and {s / q:.2f}x   (build --jobs only at >= 1.6x)")
    print(f"  largest difference of the final positions from the serial master: {worst:.3g} m")
    master_times = []
    for _ in range(args.repeats):
        sink = MemorySink([steps])
        res = run_cosim(ring_fleet(n, steps * H, H), tree_fmus(ROOT), "gauss-seidel", steps * H, H, sink=sink, jobs=args.jobs)
        master_times.append(res.loop_time_s)
        for i in range(n):
            for axis in ("x", "y"):
                col = names.index(f"v{i + 1}.{axis}")
                worst = max(worst, abs(sink.kept()[1][-1, col] - last[0, col]))
    print(f"  auvsync_orchestrator.cosim.parallel (auvsync run --jobs {args.jobs}): {', '.join(f'{t:.2f}' for t in master_times)} s"
          f"   speed-up {s / min(master_times):.2f}x; largest difference so far {worst:.3g} m")
    print(f"  CPU seconds of the serial loop: {', '.join(f'{c:.2f}' for c in serial_cpu)}")
    print(f"  calibration: {args.jobs} processes that only burn CPU run {calibration(args.jobs):.2f}x faster than one"
          " (the parallelism the machine offers now)")
    print("  CPU seconds of each process's loop (coordinator first), per parallel run: "
          + "; ".join(", ".join(f"{c:.2f}" for c in run) for run in CPU))
    print("  (a loop's wall time above its processes' CPU time is time spent waiting for a core or at a barrier)")


if __name__ == "__main__":
    main()
