"""Issue 8 measurements: cross-track error in a current, with and without compensation; case1 with limits.

Prints two tables (run from the repository root after ``make fmus``):

1. steady |y_e| [m] per path, current and compensation (co-simulation,
   h = 0.01 s): the largest |y_e| over the last ``tail`` seconds (line:
   80 s run, last 20 s; circle R = 10 m: 200 s run, last 70 s, about one lap);
2. case1 (four vehicles, concentric circles) ideal, with the REMUS100 limits,
   with the limits and a speed band the vehicles can fly, with one vehicle
   30 % heavier, and in a 0.2 m/s current: settling times and final errors.

Figures, not asserts: the bounds that matter are tested in tests/test_sea.py.
Usage: python benchmarks/sea.py [--quick]   (--quick: table 1 only; --help: the options)
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
from common import tree_fmus, use_tree  # benchmarks/ (this script's folder) is on sys.path

ROOT = Path(__file__).resolve().parent.parent
use_tree(ROOT)

from auvsync_orchestrator.common.errors import CoSimulationError  # noqa: E402
from auvsync_orchestrator.results.summary import sync_errors  # noqa: E402
from auvsync_orchestrator.run import run_cosim  # noqa: E402
from auvsync_orchestrator.scenario import parse_scenario  # noqa: E402

FMUS = tree_fmus(ROOT)
CROSS = 0.5 * math.pi


def builtin(name):
    return tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text())


def current_run(name, stop, compensation, speed, direction, **extra):
    d = builtin(name)
    d["experiment"]["stop_time"] = stop
    d["environment"] = {"current": {"speed": speed, "direction": direction, **extra}}
    d.setdefault("controller", {})["current_compensation"] = compensation
    sc = parse_scenario(d, name)
    return run_cosim(sc, FMUS, "gauss-seidel", stop, 0.01)


def table_cross_track():
    cases = [
        ("line", 80.0, 20.0, 0.1, CROSS, {}),
        ("line", 80.0, 20.0, 0.2, CROSS, {}),
        ("line", 80.0, 20.0, 0.5, CROSS, {}),
        ("line", 80.0, 20.0, 0.2, 0.25 * math.pi, {}),
        ("line", 80.0, 20.0, 0.2, math.pi, {}),
        ("circle", 200.0, 70.0, 0.1, CROSS, {}),
        ("circle", 200.0, 70.0, 0.2, CROSS, {}),
        ("line", 200.0, 100.0, 0.2, CROSS,
         dict(model="gauss_markov", mu=0.02, sigma=0.01, speed_min=0.1, speed_max=0.3, seed=1)),
    ]
    print("| path | current [m/s] | direction [deg] | none | feedforward | estimate |")
    print("|---|---|---|---|---|---|")
    for name, stop, tail, speed, direction, extra in cases:
        row = []
        for comp in ("none", "feedforward", "estimate"):
            try:
                r = current_run(name, stop, comp, speed, direction, **extra)
            except CoSimulationError as err:
                row.append(f"diverges at {err.partial.time[-1]:.1f} s")
                continue
            m = r.time >= stop - tail
            row.append(f"{float(np.max(np.abs(r.column('auv1_ctrl.y_e')[m]))):.2e}")
        label = f"{speed:g}" + (" Gauss-Markov [0.1, 0.3]" if extra else "")
        print(f"| {name} | {label} | {math.degrees(direction):.0f} | " + " | ".join(row) + " |", flush=True)


def case1(limits=False, band=None, heavy=None, stop=450.0, current=None, compensation="none"):
    d = builtin("case1")
    d["experiment"]["stop_time"] = stop
    if current:
        d["environment"] = {"current": {"speed": current, "direction": CROSS}}
        d["controller"]["current_compensation"] = compensation
    if limits:
        d["vehicle_model"]["limits"] = {"preset": "REMUS100"}
    if band:
        for v in d["vehicles"]:
            v["speed_band"] = band
    if heavy:
        d["vehicles"][heavy - 1]["model"] = {"coefficients": {"m": 1.3 * 30.51, "I_z": 1.3 * 3.45}}
    return parse_scenario(d, "case1")


def settling_time(t, x, tol):
    """First time after which x stays below tol (nan if it never does)."""
    bad = np.nonzero(x > tol)[0]
    if not bad.size:
        return 0.0
    return float(t[bad[-1] + 1]) if bad[-1] + 1 < len(t) else float("nan")


def table_case1():
    rows = [
        ("ideal actuators", case1()),
        ("REMUS100 limits", case1(limits=True)),
        ("REMUS100 limits, band [0.05, 0.1] rad/s, 900 s", case1(limits=True, band=[0.05, 0.1], stop=900.0)),
        ("ideal, band [0.05, 0.1] rad/s", case1(band=[0.05, 0.1])),
        ("auv2 30 % heavier (m, I_z)", case1(heavy=2)),
        ("0.2 m/s current towards +y, no compensation", case1(current=0.2)),
        ("0.2 m/s current towards +y, estimate", case1(current=0.2, compensation="estimate")),
    ]
    print("| case1 | sync < 1e-2 after [s] | max abs y_e < 0.05 m after [s] | final sync error "
          "| final max abs y_e [m] | final max abs s_e [m] | final u [m/s] | wall [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for label, sc in rows:
        stop = sc.experiment.stop_time
        w = time.perf_counter()
        try:
            r = run_cosim(sc, FMUS, "gauss-seidel", stop, 0.01)
        except CoSimulationError as err:
            print(f"| {label} | diverges at {err.partial.time[-1]:.1f} s | | | | | | |", flush=True)
            continue
        wall = time.perf_counter() - w
        e = sync_errors(r, sc)
        ye = np.max(np.abs(np.column_stack([r.column(f"{v.name}_ctrl.y_e") for v in sc.vehicles])), axis=1)
        se = np.max(np.abs(np.column_stack([r.column(f"{v.name}_ctrl.s_e") for v in sc.vehicles])), axis=1)
        u = [round(float(r.column(f"{v.name}.u")[-1]), 3) for v in sc.vehicles]
        settle = f"{settling_time(r.time, e, 1e-2):.1f} | {settling_time(r.time, ye, 0.05):.1f}"
        print(f"| {label} | {settle} | {e[-1]:.2e} | {ye[-1]:.2e} | {se[-1]:.2e} | {u} | {wall:.0f} |", flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=f"FMUs: {FMUS} (built when missing)")
    p.add_argument("--quick", action="store_true", help="table 1 only (the cross-track errors in a current)")
    args = p.parse_args(argv)
    table_cross_track()
    if not args.quick:
        print()
        table_case1()
    return 0


if __name__ == "__main__":
    sys.exit(main())
