"""Seconds per animation and per report of full-length runs (not a test): ``run --animate`` and ``auvsync report``.

    python benchmarks/watch_times.py [NAME ...] [--repeat N]

Runs each built-in scenario (default: case2 and case1_acoustic, their own stop time) once into a
temporary folder, then times, N times each (median printed), :func:`animate_run` on the run's
folder (fleet.gif; no MP4) and :func:`write_report` (report.html, the figures made for the page
since the run had no --plot).  Prints one line per scenario: rows, frames, seconds and sizes.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from common import use_tree  # noqa: E402  (benchmarks/ is on sys.path: this script's folder)

ROOT = Path(__file__).resolve().parent.parent
use_tree(ROOT)

from PIL import Image  # noqa: E402

from auvsync_orchestrator.cli import main  # noqa: E402
from auvsync_orchestrator.report.page import write_report  # noqa: E402
from auvsync_orchestrator.results.figures.animate import animate_run  # noqa: E402
from auvsync_orchestrator.results.store import RunView  # noqa: E402
from auvsync_orchestrator.scenario import load_scenario  # noqa: E402


def _timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main_(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=["case2", "case1_acoustic"], help="built-in scenarios (default: case2 case1_acoustic)")
    ap.add_argument("--repeat", type=int, default=3, help="timings of each, the median printed (default: 3)")
    args = ap.parse_args(argv)
    for name in args.names:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / name
            if main(["run", name, "--quiet", "--out", str(out)]) != 0:
                return 1
            scenario = load_scenario(name)
            gif_s, written = _timed(lambda out=out, scenario=scenario: animate_run(RunView(out), scenario, out, mp4=False), args.repeat)
            page_s, page = _timed(lambda out=out: write_report(out), args.repeat)

            frames = Image.open(written[0]).n_frames
            print(f"{name}: {len(RunView(out).time)} rows; fleet.gif {frames} frames in {gif_s:.2f} s "
                  f"({written[0].stat().st_size / 1e6:.2f} MB); report.html in {page_s:.2f} s ({page.stat().st_size / 1e6:.2f} MB, "
                  f"fleet.gif inlined)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main_())
