"""Benchmark (not a test): the controller FMU's cost per step, Python against C, through fmpy.

    python benchmarks/c_controller.py [--steps 2000] [--fmi 2|3] [--path spline]

Builds the Python and the C controller FMU of this tree into a temporary folder, then times one
master step as our master makes it (set the state inputs, read the light outputs, set u_d, read
every output, doStep) on each, with the inputs computed beforehand, and the C FMU's setup (instantiate and initialise, which builds the
path's tables).  Prints microseconds per step (median of 5 runs) and the ratio; the two FMUs' last
outputs must be equal, or it says so.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from test_c_controller_fmu import OUTPUTS, PATHS, Driven, _parameters  # noqa: E402

from auvsync_controller_fmu.slave import LIGHT_OUTPUTS  # noqa: E402
from auvsync_orchestrator.fmus import build  # noqa: E402
from auvsync_orchestrator.fmus.cfmu import package  # noqa: E402


def _inputs(path, steps):
    """The state inputs of every step: a vehicle off the path by a fixed offset, at the arc length of 1 m/s."""
    rows = []
    for k in range(steps):
        p = path.at(0.4 + 0.05 * k)
        rows.append([p.x + 0.3, p.y - 0.2, p.psi_F + 0.05, 1.0, 0.02, 0.01])
    return rows


def _loop(fmu, inputs):
    """One master step per row, by value reference (no lookups by name in the timed loop)."""
    set_, get = fmu._set["Real" if fmu.fmi == 2 else "Float64"], fmu._get
    state_vr = [fmu.vr[n] for n in ("x", "y", "psi", "u", "v", "r")]
    speed_vr = [fmu.vr["u_d"], fmu.vr["u_d_dot"]]
    light_vr = [fmu.vr[n] for n in LIGHT_OUTPUTS]
    out_vr = [fmu.vr[n] for n in OUTPUTS]
    step = fmu.fmu.doStep
    t0 = time.perf_counter()
    for k, row in enumerate(inputs):
        set_(state_vr, row)
        get(light_vr)
        set_(speed_vr, [1.0, 0.0])
        out = get(out_vr)
        step(k * 0.05, 0.05)
    return (time.perf_counter() - t0) / len(inputs) * 1e6, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--fmi", type=int, choices=(2, 3), default=2)
    parser.add_argument("--path", choices=sorted(PATHS), default="spline")
    args = parser.parse_args(argv)
    path = PATHS[args.path]
    inputs = _inputs(path, args.steps)
    with tempfile.TemporaryDirectory(prefix="auvsync_bench_") as tmp:
        spec = build.specs(args.fmi)["controller"]
        files = {"python": build.build_fmu(spec, Path(tmp)), "c": package.build_c_fmu(spec, Path(tmp), platforms=["x86_64-linux"])[0]}
        figures, last = {}, {}
        for name, fmu_path in files.items():
            runs, setups = [], []
            for _ in range(5):
                t0 = time.perf_counter()
                fmu = Driven(fmu_path, args.fmi, name)
                fmu.initialize(_parameters(path, 0, 0, 1))
                setups.append((time.perf_counter() - t0) * 1e3)
                cost, last[name] = _loop(fmu, inputs)
                runs.append(cost)
                fmu.close()
            figures[name] = (statistics.median(runs), statistics.median(setups))
    print(f"controller FMU, FMI {args.fmi}, {args.path} path, {args.steps} steps, median of 5 runs")
    print(f"{'':8s}{'us/step':>10s}{'setup ms':>10s}")
    for name, (cost, setup) in figures.items():
        print(f"{name:8s}{cost:10.1f}{setup:10.1f}")
    print(f"Python / C per step: {figures['python'][0] / figures['c'][0]:.2f}")
    same = all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(last["python"], last["c"]))
    print("last outputs equal bit for bit" if same else "LAST OUTPUTS DIFFER")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
