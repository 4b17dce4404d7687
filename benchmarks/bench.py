"""Benchmark (not a test): prints wall times of the co-simulation and the reference.

    python benchmarks/bench.py [--steps N]

Single vehicle: N steps (default 10,000) at h = 0.01 s of the built-in
``circle`` scenario.  It reports the co-simulation wall time, the reference
simulator's wall time, the time spent inside the FMUs' doStep calls versus
the rest of the master (input/output transfers, recording, loop), and, for
comparison, the cost of the slave bodies called directly in Python.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "src"), str(ROOT)]

from orchestrator.reference import simulate  # noqa: E402
from orchestrator.run import fmu_paths, run_cosim  # noqa: E402
from orchestrator.scenario import load_scenario, ring_fleet  # noqa: E402


def single_vehicle(steps: int, repeats: int = 3) -> None:
    sc = load_scenario("circle")
    h = 0.01
    T = steps * h
    fmu_dir = ROOT / "fmus"
    fmu_paths(fmu_dir)
    cos = [run_cosim(sc, fmu_dir, "gauss-seidel", T, h) for _ in range(repeats)]
    wall = statistics.median(r.wall_time_s for r in cos)
    inside = statistics.median(r.fmu_time_s for r in cos)
    transfer = statistics.median(r.transfer_time_s for r in cos)
    record = statistics.median(r.record_time_s for r in cos)
    refs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(sc, T, h)
        refs.append(time.perf_counter() - t0)
    ref = statistics.median(refs)
    fmu_steps = 2 * steps
    print(f"single vehicle, {steps} steps of h = {h} s ({T:g} s simulated), median of {repeats}")
    print(f"  co-simulation wall time       {wall:8.3f} s   ({wall / T * 1e3:.2f} ms per simulated s)")
    print(f"  reference (solve_ivp) wall    {ref:8.3f} s   (ratio cosim/reference {wall / ref:.2f})")
    loop = inside + transfer + record
    print(f"  inside FMU doStep             {inside:8.3f} s   ({inside / fmu_steps * 1e6:.1f} us per FMU-step)")
    print(f"  get/set of connections        {transfer:8.3f} s   ({transfer / fmu_steps * 1e6:.1f} us per FMU-step;"
          " includes the controller's on-demand evaluation of the law)")
    print(f"  recording (getReal)           {record:8.3f} s   ({record / fmu_steps * 1e6:.1f} us per FMU-step)")
    print(f"  rest of the master            {wall - loop:8.3f} s   (instantiation, initialisation, loop overhead)")
    _bodies(sc, h)


def _bodies(sc, h, n=5000):
    """The Python bodies of the slaves, called directly (no FMI layer)."""
    from auvsync_core.control import control_law
    from auvsync_core.vehicle_model import integrate_held_inputs

    v = sc.vehicles[0]
    state = (v.x0, v.y0, v.psi0, v.u0, v.v0, v.r0)
    point = v.path.at(v.lambda0)
    t0 = time.perf_counter()
    for _ in range(n):
        integrate_held_inputs(state, 10.0, 1.0, sc.vehicle, h, 0.01)
    veh = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for _ in range(n):
        control_law(*state, point, 1.0, 0.0, 0.0, sc.vehicle, sc.gains)
    ctrl = (time.perf_counter() - t0) / n
    print(f"  plain-Python bodies: vehicle RK4 step {veh * 1e6:.1f} us, control law {ctrl * 1e6:.1f} us")


def fleet(sizes, horizon: float) -> None:
    """Ring fleets: wall time per simulated second and the split of the per-FMU-step cost."""
    h = 0.01
    fmu_dir = ROOT / "fmus"
    print(f"\nring fleets, {horizon:g} s simulated at h = {h} s (co-simulation) / rtol 1e-10 (reference)")
    print(f"{'N':>4} {'FMUs':>5} {'cosim s/sim-s':>14} {'ref s/sim-s':>12} {'doStep us':>10} {'get/set us':>11} {'record us':>10} {'master us':>10}")
    for n in sizes:
        sc = ring_fleet(n, horizon, h)
        fmu_paths(fmu_dir, n)
        res = run_cosim(sc, fmu_dir, "gauss-seidel", horizon, h)
        t0 = time.perf_counter()
        simulate(sc, horizon, h)
        ref = time.perf_counter() - t0
        n_fmu = 2 * n + 1
        fmu_steps = n_fmu * res.steps
        loop = res.fmu_time_s + res.transfer_time_s + res.record_time_s
        master = res.loop_time_s - loop
        print(f"{n:>4} {n_fmu:>5} {res.loop_time_s / horizon:>14.3f} {ref / horizon:>12.3f} "
              f"{res.fmu_time_s / fmu_steps * 1e6:>10.1f} {res.transfer_time_s / fmu_steps * 1e6:>11.1f} "
              f"{res.record_time_s / fmu_steps * 1e6:>10.1f} {master / fmu_steps * 1e6:>10.1f}")
    print("  cosim s/sim-s: time of the stepping loop (without instantiation) per simulated second")
    print("  per FMU-step: inside doStep; get/set of connections (pythonfmu and the FMUs' on-demand")
    print("  evaluation of their outputs); recording; master bookkeeping (Python loop) - each divided")
    print("  by (number of FMUs x steps)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--fleet", type=int, nargs="*", default=[4, 16, 64])
    ap.add_argument("--horizon", type=float, default=5.0, help="simulated seconds for the fleet runs")
    args = ap.parse_args()
    single_vehicle(args.steps)
    if args.fleet:
        fleet(args.fleet, args.horizon)


if __name__ == "__main__":
    main()
