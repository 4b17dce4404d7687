"""What ``--plot`` costs: wall time of ``auvsync run SCENARIO`` with and without it, and their ratio.

    python benchmarks/plot_cost.py [--scenario case1_acoustic] [--repeat 3] [--stop-time S] [--fmus DIR]

Each repetition runs the command twice in a child process (the whole
command: start-up, run, summary, and with ``--plot`` the figures and, over
an acoustic network, the ideal-network run of ``network_sync.png``), in
alternation, each into a fresh temporary folder (nothing is written into the
repository).  Printed: every wall time, the medians and the ratio of the
medians; issue 15 asks for at most 2.5 on case1_acoustic.  A figure, not a
test: on a shared machine the numbers move with the load
(``os.getloadavg()`` is printed beside them).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def wall_time(argv: list) -> float:
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "auvsync_orchestrator", *argv], cwd=ROOT, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"plot_cost: {' '.join(argv)} exited {done.returncode}:\n{done.stderr}")
    return elapsed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="case1_acoustic", help="a built-in name or a scenario file (default case1_acoustic)")
    parser.add_argument("--repeat", type=int, default=3, help="repetitions of each command (default 3)")
    parser.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time [s]")
    parser.add_argument("--fmus", type=Path, default=None, help="folder of the built FMUs (default: the run's default)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    extra = (["--stop-time", str(args.stop_time)] if args.stop_time is not None else []) + (["--fmus", str(args.fmus)] if args.fmus else [])
    times = {"without --plot": [], "with --plot": []}
    with tempfile.TemporaryDirectory(prefix="auvsync-plot-cost-") as tmp:
        for k in range(args.repeat):
            for label, flags in (("without --plot", []), ("with --plot", ["--plot"])):
                out = Path(tmp) / f"{k}-{len(flags)}"
                load = os.getloadavg()[0]
                t = wall_time(["run", args.scenario, "--out", str(out), "--quiet", *extra, *flags])
                times[label].append(t)
                print(f"{label:>15}: {t:7.2f} s  (load {load:.1f})", flush=True)
    median = {label: statistics.median(ts) for label, ts in times.items()}
    for label, m in median.items():
        print(f"median {label:>15}: {m:7.2f} s over {len(times[label])}")
    print(f"ratio with/without --plot (medians): {median['with --plot'] / median['without --plot']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
