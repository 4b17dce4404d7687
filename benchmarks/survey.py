"""Survey paths (not a test): prints how the law tracks each built-in survey scenario.

    python benchmarks/survey.py [--scenario NAME ...] [--radius-sweep]

For each scenario it runs the co-simulation and the reference once over the
scenario's stop time and prints: the largest |y_e| on the straight pieces
(c_c = 0) and on the curved pieces after the first 10 s (the vehicles start
off their paths), the steady |y_e| over the last 20 s, the largest position
gap between the two engines, the final synchronisation error, the closest
approach, the largest |Gamma| step between samples (the curvature jumps of a
waypoint path make Gamma jump) and both wall times.  ``--radius-sweep``
instead flies ``survey_waypoints`` with turn radii of 2-15 m at 1 and 1.5 m/s
and prints the largest |y_e| on its legs and arcs and the largest |Gamma|.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from common import tree_fmus, use_tree  # benchmarks/ (this script's folder) is on sys.path

ROOT = Path(__file__).resolve().parent.parent
use_tree(ROOT)

from auvsync_core.ops import array_ops  # noqa: E402
from auvsync_core.survey_paths import Waypoints  # noqa: E402
from auvsync_orchestrator.fmus.system import fmu_paths  # noqa: E402
from auvsync_orchestrator.reference.engine import simulate  # noqa: E402
from auvsync_orchestrator.results.separation import closest_approach  # noqa: E402
from auvsync_orchestrator.results.summary import sync_errors  # noqa: E402
from auvsync_orchestrator.run import run_cosim  # noqa: E402
from auvsync_orchestrator.scenario import load_scenario  # noqa: E402

SCENARIOS = ("survey_lawnmower", "survey_waypoints", "survey_spline", "survey_lissajous")
SETTLED = 10.0  # s


def report(name: str, fmu_dir: Path) -> None:
    sc = load_scenario(name)
    T, h = sc.experiment.stop_time, sc.experiment.step_size
    cos = run_cosim(sc, fmu_dir, "gauss-seidel", T, h)
    ref = simulate(sc, T, h)
    t = cos.time
    ops = array_ops()
    for v in sc.vehicles:
        lam = cos.column(f"{v.name}_ctrl.lam")
        straight = v.path.at(lam, ops).c_c == 0.0
        y_e = np.abs(cos.column(f"{v.name}_ctrl.y_e"))
        late = t >= SETTLED
        legs = y_e[straight & late].max() if (straight & late).any() else float("nan")
        curves = y_e[~straight & late].max() if (~straight & late).any() else float("nan")
        gap = np.hypot(cos.column(f"{v.name}.x") - ref.column(f"{v.name}.x"), cos.column(f"{v.name}.y") - ref.column(f"{v.name}.y")).max()
        dG = np.abs(np.diff(cos.column(f"{v.name}_ctrl.Gamma")))[t[1:] >= SETTLED].max()
        print(f"{name:18s} {v.name}: |y_e| max straight {legs:.4f} m, curved {curves:.4f} m, last 20 s {y_e[t >= T - 20].max():.2e} m; "
              f"cosim-ref {gap:.2e} m; max |dGamma| per step {dG:.3g} N m")
    extra = []
    if sc.fleet:
        extra.append(f"final sync error {sync_errors(cos, sc)[-1]:.2e}, max after {SETTLED:g} s {sync_errors(cos, sc)[t >= SETTLED].max():.3f}")
    closest = closest_approach(cos, sc)
    if closest:
        extra.append(f"closest approach {closest['min_separation_m']:.3f} m at {closest['min_separation_time_s']:.2f} s")
    extra.append(f"wall: cosim {cos.wall_time_s:.2f} s, reference {ref.wall_time_s:.2f} s for {T:g} s")
    print(f"{name:18s} " + "; ".join(extra))


def radius_sweep(fmu_dir: Path) -> None:
    sc = load_scenario("survey_waypoints")
    v = sc.vehicles[0]
    ops = array_ops()
    for R in (2.0, 4.0, 6.0, 10.0, 15.0):
        for u_d in (1.0, 1.5):
            path = Waypoints(v.path.points, R)
            run = replace(sc, vehicles=(replace(v, path=path, u_d=u_d),))
            res = run_cosim(run, fmu_dir, "gauss-seidel", round(190.0 / u_d), 0.01)
            t = res.time
            late = t >= SETTLED
            straight = path.at(res.column("auv1_ctrl.lam"), ops).c_c == 0.0
            y_e = np.abs(res.column("auv1_ctrl.y_e"))
            gamma = np.abs(res.column("auv1_ctrl.Gamma"))[late].max()
            print(f"turn_radius {R:4.1f} m, u_d {u_d} m/s: |y_e| max on legs {y_e[straight & late].max():.4f} m, "
                  f"on arcs {y_e[~straight & late].max():.4f} m; |Gamma| max {gamma:.1f} N m")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", choices=SCENARIOS)
    parser.add_argument("--radius-sweep", action="store_true", help="survey_waypoints at several turn radii and speeds")
    args = parser.parse_args()
    fmu_dir = tree_fmus(ROOT)
    fmu_paths(fmu_dir)
    if args.radius_sweep:
        radius_sweep(fmu_dir)
        return 0
    for name in args.scenario or SCENARIOS:
        report(name, fmu_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
