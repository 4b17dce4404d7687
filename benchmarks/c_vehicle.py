"""The vehicle FMU's step cost: the C twin against the Python FMU, through fmpy.

Builds both vehicle FMUs (FMI 2) into a temporary folder, drives each through the same input sequence
(commands set, every output read, one step of 0.05 s with max_substep 0.01 s: five RK4 sub-steps) in
still water with ideal actuators and in a Gauss-Markov current with the REMUS 100 limits, and prints the
wall time per step of that loop and of a doStep alone (the loop's cost is mostly fmpy's calls).
Figures, not asserts: the equality of the two is tested in tests/test_c_vehicle_fmu.py.
Usage: python benchmarks/c_vehicle.py [--steps N]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from common import use_tree  # noqa: E402  (benchmarks/ is on sys.path: this script's folder)

ROOT = Path(__file__).resolve().parent.parent
use_tree(ROOT)

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from auvsync_orchestrator.fmus import build  # noqa: E402
from auvsync_orchestrator.fmus.cfmu import package  # noqa: E402
from auvsync_vehicle_fmu.slave import VARIABLES  # noqa: E402

OUTPUTS = tuple(v.name for v in VARIABLES if v.causality == "output")
CASES = {
    "still water, ideal actuators": {},
    "Gauss-Markov current, REMUS 100 limits": {
        "current_model": 2, "current_speed": 0.2, "current_sigma": 0.05, "current_speed_max": 0.5, "current_seed": 7,
        "actuator_limits": 1, "F_min": 0.0, "F_max": 8.6, "Gamma_max": 3.6, "tau_F": 1.0, "tau_Gamma": 0.1},
}


def per_step(path, parameters, steps):
    """Seconds per step of one FMU: (set the commands, read every output, step), and a doStep alone."""
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    for name, value in parameters.items():
        (fmu.setInteger if isinstance(value, int) else fmu.setReal)([vr[name]], [value])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    commands, outputs = [vr["F"], vr["Gamma"]], [vr[n] for n in OUTPUTS]
    t, h = 0.0, 0.05
    start = time.perf_counter()
    for k in range(steps):
        fmu.setReal(commands, [5.0 + 3.0 * math.sin(0.1 * k), math.sin(0.05 * k)])
        fmu.getReal(outputs)
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
    elapsed = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(steps):  # the steps alone, the commands held
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
    stepping = time.perf_counter() - start
    fmu.terminate()
    fmu.freeInstance()
    return elapsed / steps, stepping / steps


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per FMU and case (default 2000)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        spec = build.specs(2)["vehicle"]
        python = build.build_fmu(spec, Path(tmp))
        c, _ = package.build_c_fmu(spec, Path(tmp), platforms=["x86_64-linux"])
        print(f"{'case [us per step]':42s} {'Python loop':>12s} {'C loop':>8s} {'Python doStep':>14s} {'C doStep':>9s}")
        for name, parameters in CASES.items():
            (py_loop, py_step), (c_loop, c_step) = per_step(python, parameters, args.steps), per_step(c, parameters, args.steps)
            print(f"{name:42s} {py_loop * 1e6:12.1f} {c_loop * 1e6:8.1f} {py_step * 1e6:14.1f} {c_step * 1e6:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
