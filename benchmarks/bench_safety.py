"""Benchmark (not a test): what the run's safety nets cost and how fast the watchdog answers.

    python benchmarks/bench_safety.py [--steps N]

1. The divergence check per recorded row (the ``case1`` row: 77 outputs),
   fast path, against the simplest full check ``np.isfinite(row).all()`` plus
   a max of the magnitudes.
2. The loop time per step of ``circle`` (1 vehicle, 2 FMU instances) and
   ``case1`` (4 vehicles, 9 instances) with the checks as shipped, with the
   watchdog too (``--fmu-timeout``), and with the divergence check switched
   off; the interrupt flag and the watchdog's slot are always there.
3. The watchdog's answer to a hung call: the time from the hang to the
   end of the run, for ``--fmu-timeout`` 0.5 s and 1 s (the test FMU of
   ``tests/faulty`` sleeping in Python).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import tree_fmus, use_tree  # benchmarks/ (this script's folder) is on sys.path

ROOT = Path(__file__).resolve().parent.parent
use_tree(ROOT)

from auvsync_orchestrator.common.errors import CoSimulationError  # noqa: E402
from auvsync_orchestrator.cosim.master import CoSimulation  # noqa: E402
from auvsync_orchestrator.cosim.observers.divergence import DivergenceCheck  # noqa: E402
from auvsync_orchestrator.fmus.system import Instance, fmu_paths  # noqa: E402
from auvsync_orchestrator.run import run_cosim  # noqa: E402
from auvsync_orchestrator.scenario import load_scenario  # noqa: E402


def check_cost(columns: int = 77, repeats: int = 200_000) -> None:
    values = np.random.default_rng(1).normal(size=(2, columns))
    check = DivergenceCheck([f"a.v{i}" for i in range(columns)], 0.01)
    row = values[1]
    t0 = time.perf_counter()
    for _ in range(repeats):
        check(0.01, row)
    fast = (time.perf_counter() - t0) / repeats
    row = values[1]
    t0 = time.perf_counter()
    for _ in range(repeats):
        bool(np.isfinite(row).all()) and float(np.abs(row).max()) < 1e9
    full = (time.perf_counter() - t0) / repeats
    print(f"divergence check of a {columns}-column row: {fast * 1e6:.2f} us (isfinite().all() + abs().max(): {full * 1e6:.2f} us)")


def loop_cost(steps: int, repeats: int = 3) -> None:
    """Runs interleaved (A B A B ...), so that the machine's load hits every variant alike."""
    import auvsync_orchestrator.cosim.observers.divergence as faults

    h = 0.01
    fmu_dir = tree_fmus(ROOT)
    fmu_paths(fmu_dir, 4)
    checked = faults.DivergenceCheck.__call__
    variants = {"checks on, no watchdog": (None, checked), "checks on, watchdog on": (600.0, checked),
                "divergence check off": (None, lambda self, t, row: None)}
    for name in ("circle", "case1"):
        sc = load_scenario(name)
        times = {v: [] for v in variants}
        for _ in range(repeats):
            for variant, (timeout, call) in variants.items():
                faults.DivergenceCheck.__call__ = call
                times[variant].append(run_cosim(sc, fmu_dir, "gauss-seidel", steps * h, h, fmu_timeout=timeout).loop_time_s / steps)
        faults.DivergenceCheck.__call__ = checked
        print(f"{name}, {steps} steps, loop time per step (median of {repeats}): "
              + "; ".join(f"{v} {statistics.median(t) * 1e6:.1f} us" for v, t in times.items()))


def watchdog_latency() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(ROOT / "tests" / "faulty" / "auvsync_test_faulty.py"), "-d", tmp],
                       check=True, capture_output=True, cwd=tmp)
        fmu = Path(tmp) / "AuvsyncTestFaulty.fmu"
        for timeout in (0.5, 1.0):
            sim = CoSimulation([Instance("hung", fmu, {"fault": 5, "fault_time": 0.1})], [])
            t0 = time.perf_counter()
            try:
                sim.run(0.2, 0.01, fmu_timeout=timeout)
            except CoSimulationError:
                pass
            took = time.perf_counter() - t0
            print(f"hung call ended by the watchdog: timeout {timeout:g} s, run ended after {took:.2f} s (hang began at ~0.1 s of steps)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=3000)
    args = p.parse_args()
    check_cost()
    loop_cost(args.steps)
    watchdog_latency()


if __name__ == "__main__":
    main()
