"""Benchmark (not a test): the pre-flight analysis's cost per scenario.

    python benchmarks/preflight.py [SCENARIO ...] [--repeat N]

Prints, for each scenario (default: every built-in and the four cases of
issue 15 in tests/data), the best of N wall times of
``auvsync_orchestrator.scenario.preflight.analyse`` (the first call's imports excluded), the
number of samples of the planned mission and the findings by severity.
Writes nothing.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from auvsync_orchestrator.scenario import builtin_names, load_scenario
from auvsync_orchestrator.scenario.preflight import analyse, plan

CASES = sorted(str(p) for p in (Path(__file__).resolve().parent.parent / "tests" / "data").glob("preflight_*.toml"))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="*", help="built-in names or TOML files (default: the built-ins and issue 15's cases)")
    p.add_argument("--repeat", type=int, default=3, help="take the best of this many runs (default 3)")
    args = p.parse_args(argv)
    names = args.scenarios or builtin_names() + CASES
    analyse(load_scenario(names[0]))  # imports
    print(f"{'scenario':<45} {'best [ms]':>9} {'samples':>8}  findings")
    for name in names:
        sc = load_scenario(name)
        best = float("inf")
        for _ in range(max(args.repeat, 1)):
            t = time.perf_counter()
            findings = analyse(sc)
            best = min(best, time.perf_counter() - t)
        n_warn = sum(f.severity == "warning" for f in findings)
        kinds = ", ".join(sorted({f"{f.kind}" for f in findings if f.severity == "warning"})) or "-"
        print(f"{Path(name).stem:<45} {1e3 * best:>9.1f} {len(plan(sc).t):>8}  {n_warn} warning(s) ({kinds}), {len(findings) - n_warn} note(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
