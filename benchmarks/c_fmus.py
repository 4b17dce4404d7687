"""The C FMUs against the Python FMUs: a whole run and the cost of one step of each model; prints two tables.

usage: python benchmarks/c_fmus.py [--stop-time T] [--fmus DIR] [--steps K]   (default: case1, 150 s; --help)

1. ``case1`` over ``--stop-time`` seconds under our master (serial, its C stepping loop, no results file),
   once with the Python FMUs and once with the C FMUs (``impl="c"``): wall time, their ratio, and the
   master's time in FMU steps per FMU-step (``summary.json``'s ``fmu_step_time_s`` over steps x instances).
2. Per model (vehicle, controller, sync block of 4), one instance stepped ``--steps`` times in this process
   through the FMU's own ``fmi2DoStep`` (ctypes, no fmpy wrapper), inputs held at their start values after
   initialisation: microseconds per step, Python FMU and C FMU, and the ratio.

The FMUs are built into ``--fmus`` (default: a temporary folder) when missing.  Single runs on a shared
machine: treat the numbers as +-20 %.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import auvsync
from auvsync_orchestrator.fmus.system import fmu_paths


def run_table(fmus: Path, stop_time: float) -> None:
    rows = {}
    for impl in ("python", "c"):
        auvsync.run("case1", stop_time=0.1, impl=impl, fmus=fmus, results_file=False, out=fmus / f"warm_{impl}")  # builds
        t0 = time.perf_counter()
        r = auvsync.run("case1", stop_time=stop_time, impl=impl, fmus=fmus, results_file=False, out=fmus / f"run_{impl}")
        wall = time.perf_counter() - t0
        fmu_steps = r.summary["steps"] * 2 * r.summary["n_vehicles"] + r.summary["steps"]  # vehicles, controllers, sync
        rows[impl] = (wall, r.summary.get("fmu_step_time_s") or float("nan"), fmu_steps)
    print(f"case1 over {stop_time:g} s (serial, wall clock)")
    print(f"{'FMUs':8s} {'wall [s]':>10s} {'in FMU steps [s]':>17s} {'us per FMU-step':>16s}")
    for impl, (wall, in_steps, n) in rows.items():
        print(f"{impl:8s} {wall:10.2f} {in_steps:17.2f} {1e6 * in_steps / n:16.2f}")
    print(f"ratio python / c: wall {rows['python'][0] / rows['c'][0]:.1f}x, in FMU steps {rows['python'][1] / rows['c'][1]:.1f}x")


def step_cost(fmu: Path, steps: int) -> float:
    """Microseconds per fmi2DoStep of one initialised instance (inputs at their starts)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    folder = extract(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    do_step, component, h = s.fmi2DoStep, s.component, 0.01
    t0 = time.perf_counter()
    for k in range(steps):
        do_step(component, k * h, h, 1)
    spent = time.perf_counter() - t0
    s.terminate()
    s.freeInstance()
    return 1e6 * spent / steps


def step_table(fmus: Path, steps: int) -> None:
    python, c = fmu_paths(fmus, 4), fmu_paths(fmus, 4, impl="c")
    print(f"\none step of one instance ({steps} steps of 0.01 s, fmi2DoStep through ctypes)")
    print(f"{'model':12s} {'python [us]':>12s} {'c [us]':>10s} {'ratio':>8s}")
    for role in ("vehicle", "controller", "sync"):
        p, q = step_cost(python[role], steps), step_cost(c[role], steps)
        print(f"{role:12s} {p:12.2f} {q:10.2f} {p / q:7.1f}x")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--stop-time", type=float, default=150.0, help="simulated seconds of case1 (default: %(default)s)")
    parser.add_argument("--fmus", type=Path, default=None, help="FMU folder (default: a temporary one, built into)")
    parser.add_argument("--steps", type=int, default=20000, help="steps per model in the second table (default: %(default)s)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="auvsync_cbench_") as tmp:
        fmus = args.fmus or Path(tmp)
        run_table(fmus, args.stop_time)
        step_table(fmus, args.steps)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
