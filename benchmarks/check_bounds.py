"""Benchmark (not a test): ``auvsync check`` of the largest scenario each bound allows, its wall time and peak memory.

    python benchmarks/check_bounds.py [--only NAME ...]

Each case is one vehicle (or a fleet) whose one size sits at its bound in
``auvsync_orchestrator.scenario.models`` (the Lissajous frequencies, the lanes of a
lawnmower, the points of a waypoint or spline path, the number of steps, the
fleet); ``check`` runs in a fresh subprocess, in-process there
(``auvsync_orchestrator.cli.main``), so the time is the check's own (without the
interpreter's start) and the peak RSS the process's.  The bounds are chosen so
that every case takes about a second or less and well under 1 GB on one core
of a 2-core machine; on a shared machine treat differences under ~20 % as noise.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import tomli_w

from auvsync_orchestrator.scenario.models.base import MAX_DISTANCE, MAX_FREQUENCY, MAX_LANES, MAX_POINTS, MAX_SPLINE_POINTS, MAX_VEHICLES
from auvsync_orchestrator.scenario.models.scenario import MAX_STEPS, MAX_STOP_TIME

VEHICLE = {"x0": 0.0, "y0": 0.0, "psi0": 0.0, "u0": 1.0}


def _one(path: dict, stop_time: float = 60.0, step_size: float = 0.01) -> dict:
    return {"experiment": {"stop_time": stop_time, "step_size": step_size}, "vehicles": [{**VEHICLE, "path": path}]}


def _zigzag(n: int, spacing: float) -> list:
    return [[k * spacing, spacing * (k % 2)] for k in range(n)]


def cases() -> dict:
    return {
        "lissajous a = b = max": _one({"type": "lissajous", "a": MAX_FREQUENCY, "b": MAX_FREQUENCY - 1, "A": 50.0, "B": 50.0}),
        "lissajous far out": _one({"type": "lissajous", "a": MAX_FREQUENCY, "b": 1, "A": MAX_DISTANCE, "B": MAX_DISTANCE}),
        "lawnmower lanes = max": _one({"type": "lawnmower", "lanes": MAX_LANES, "lane_spacing": 20.0, "lane_length": 100.0,
                                       "turn_radius": 5.0}),
        "waypoints points = max": _one({"type": "waypoints", "points": _zigzag(MAX_POINTS, 100.0), "turn_radius": 5.0}),
        "spline points = max": _one({"type": "spline", "points": _zigzag(MAX_SPLINE_POINTS, 50.0)}),
        "spline far out": _one({"type": "spline", "points": [[0.0, 0.0], [MAX_DISTANCE / 2, MAX_DISTANCE], [MAX_DISTANCE, -MAX_DISTANCE]]}),
        "steps = max": _one({"type": "circle", "R": 20.0}, stop_time=MAX_STOP_TIME, step_size=MAX_STOP_TIME / MAX_STEPS),
        "fleet = max, crowded": _fleet(MAX_VEHICLES, spacing=1.0),
        "fleet = max, concentric": _fleet(MAX_VEHICLES, spacing=5.0, circles=True),
    }


def _fleet(n: int, spacing: float, circles: bool = False) -> dict:
    """n synchronised vehicles on parallel lines (or concentric circles) ``spacing`` m apart (1 m: every neighbour too close)."""
    def path(k):
        return {"type": "circle", "R": 20.0 + spacing * k} if circles else {"type": "line", "y0": spacing * k}
    vehicles = [{**VEHICLE, "name": f"v{k + 1}", "y0": spacing * k, "rho": 1.0, "speed_band": [0.5, 1.5], "path": path(k)}
                for k in range(n)]
    return {"experiment": {"stop_time": 60.0}, "vehicles": vehicles, "sync": {"edges": [[k, k + 1] for k in range(1, n)]}}


PROBE = """
import json, resource, sys, time
from auvsync_orchestrator.cli import main
t0 = time.perf_counter()
code = main(["check", sys.argv[1]])
wall = time.perf_counter() - t0
print(json.dumps({"code": code, "wall_s": wall, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}), file=sys.stderr)
"""


def measure(doc: dict, folder: Path) -> dict:
    path = folder / "case.toml"
    path.write_text(tomli_w.dumps(doc))
    proc = subprocess.run([sys.executable, "-c", PROBE, str(path)], capture_output=True, text=True, timeout=600)
    return json.loads(proc.stderr.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="*", default=None, help="names of the cases to run (default: all)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{'case':<26} {'exit':>4} {'wall [s]':>9} {'peak RSS [MB]':>14}")
        for name, doc in cases().items():
            if args.only is not None and name not in args.only:
                continue
            m = measure(doc, Path(tmp))
            print(f"{name:<26} {m['code']:>4} {m['wall_s']:>9.2f} {m['rss_mb']:>14.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
