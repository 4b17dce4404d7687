"""The reference engine's cost per right-hand-side evaluation, vehicle by vehicle on floats and on numpy arrays
(a benchmark: it prints figures, asserts nothing).

usage: python benchmarks/reference_speed.py [--sizes 1 2 4 8 16 32 64] [--stop-time 5]

1. The built-in scenarios over their first ``--stop-time`` s: wall time, evaluations and microseconds per
   evaluation, each way, and whether the two give the same samples (on one machine they do, bit for bit: the same
   functions on the same numbers; ``math`` and numpy may differ in a last bit on another CPU).
2. Ring fleets (:func:`auvsync_orchestrator.scenario.ring_fleet`) of each size: microseconds per evaluation each
   way, the crossover that :data:`auvsync_orchestrator.reference.loop.FLOATS_UP_TO` is set below.

Each figure is the least of three runs; on a shared machine treat differences under ~20 % as noise.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import use_tree  # noqa: E402  (benchmarks/ is on sys.path: this script's folder)

use_tree(Path(__file__).resolve().parents[1])

from auvsync_orchestrator.reference import engine, loop  # noqa: E402
from auvsync_orchestrator.scenario import builtin_names, load_scenario, ring_fleet  # noqa: E402


def timed(scenario, stop_time: float, floats_up_to: int):
    """(least wall time of three [s], evaluations, the samples) with the loop's FLOATS_UP_TO set to ``floats_up_to``."""
    saved = loop.FLOATS_UP_TO
    loop.FLOATS_UP_TO = floats_up_to
    try:
        best, res = float("inf"), None
        for _ in range(3):
            start = time.perf_counter()
            res = engine.simulate(scenario, stop_time, scenario.experiment.step_size)
            best = min(best, time.perf_counter() - start)
        return best, res.rhs_evaluations, res.values
    finally:
        loop.FLOATS_UP_TO = saved


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64])
    ap.add_argument("--stop-time", type=float, default=5.0)
    args = ap.parse_args(argv)
    print(f"1. built-in scenarios over {args.stop_time:g} s: wall [s], evaluations, us per evaluation")
    print(f"{'scenario':18s} {'N':>3s} {'evals':>6s} {'floats':>8s} {'arrays':>8s} {'us/eval':>8s} {'us/eval':>8s} {'ratio':>6s}  same")
    for name in builtin_names():
        sc = load_scenario(name)
        fw, evals, fv = timed(sc, args.stop_time, 10 ** 9)
        aw, _, av = timed(sc, args.stop_time, 0)
        same = np.array_equal(fv, av, equal_nan=True)
        print(f"{name:18s} {len(sc.vehicles):3d} {evals:6d} {fw:8.3f} {aw:8.3f} {1e6 * fw / evals:8.0f} {1e6 * aw / evals:8.0f}"
              f" {aw / fw:6.1f}  {'yes' if same else 'no'}")
    print(f"\n2. ring fleets over {args.stop_time:g} s: us per evaluation")
    print(f"{'N':>4s} {'floats':>8s} {'arrays':>8s} {'arrays/floats':>14s}")
    for n in args.sizes:
        if n < 2:
            continue
        sc = ring_fleet(n, args.stop_time)
        fw, evals, _ = timed(sc, args.stop_time, 10 ** 9)
        aw, _, _ = timed(sc, args.stop_time, 0)
        print(f"{n:4d} {1e6 * fw / evals:8.0f} {1e6 * aw / evals:8.0f} {aw / fw:14.2f}")
    print(f"\nFLOATS_UP_TO = {loop.FLOATS_UP_TO}: fleets of up to that many vehicles are evaluated on floats")
    return 0


if __name__ == "__main__":
    sys.exit(main())
