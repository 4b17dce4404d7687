"""Benchmark (not a test): what the run's safety nets cost and how fast the watchdog answers.

    python benchmarks/bench_safety.py [--steps N]

1. The divergence check per recorded row (the ``case1`` row: 77 outputs),
   fast path, against the simplest full check ``np.isfinite(row).all()`` plus
   a max of the magnitudes.
2. The loop time per step of ``case1`` (4 vehicles, 9 FMU instances) without
   and with the watchdog (``--fmu-timeout``); the divergence check and the
   interrupt flag are always on.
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

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "src"), str(ROOT)]

from orchestrator.faults import DivergenceCheck  # noqa: E402
from orchestrator.master import CoSimulation, CoSimulationError, Instance  # noqa: E402
from orchestrator.run import fmu_paths, run_cosim  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402


def check_cost(columns: int = 77, repeats: int = 200_000) -> None:
    values = np.random.default_rng(1).normal(size=(2, columns))
    check = DivergenceCheck([f"a.v{i}" for i in range(columns)], values, np.zeros(2), 0.01)
    t0 = time.perf_counter()
    for _ in range(repeats):
        check(1)
    fast = (time.perf_counter() - t0) / repeats
    row = values[1]
    t0 = time.perf_counter()
    for _ in range(repeats):
        bool(np.isfinite(row).all()) and float(np.abs(row).max()) < 1e9
    full = (time.perf_counter() - t0) / repeats
    print(f"divergence check of a {columns}-column row: {fast * 1e6:.2f} us (isfinite().all() + abs().max(): {full * 1e6:.2f} us)")


def loop_cost(steps: int, repeats: int = 3) -> None:
    sc = load_scenario("case1")
    h = 0.01
    fmu_dir = ROOT / "fmus"
    fmu_paths(fmu_dir, 4)
    for timeout in (None, 600.0):
        runs = [run_cosim(sc, fmu_dir, "gauss-seidel", steps * h, h, fmu_timeout=timeout) for _ in range(repeats)]
        per_step = statistics.median(r.loop_time_s for r in runs) / steps
        print(f"case1, {steps} steps, watchdog {'off' if timeout is None else f'on ({timeout:g} s)'}: "
              f"{per_step * 1e6:.1f} us per step (median of {repeats})")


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
