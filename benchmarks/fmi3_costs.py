"""What FMI 3 costs against FMI 2: size, build time and set-up time of the sync FMUs (issue 18); prints a table.

usage: python benchmarks/fmi3_costs.py [N ...]   (default: 4 256; --help)

For each fleet size N, the sync FMU is built for FMI 2 and for FMI 3 into a
temporary folder (build time: one build, wall clock), its file size is read,
and its set-up time is measured in a fresh process each time (so the first
instance pays the import of its bundled Python code, as in a run): fmpy's
FMU2Slave / FMU3Slave instantiated and initialised (enter and exit
initialisation mode), the median of 3 processes.  A second instance in the
same process is timed too.  Single machine, shared: treat the numbers as
+-20 %.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from auvsync_orchestrator.fmus import build

PROBE = r"""
import json, sys, time
from fmpy import read_model_description, extract
fmu = sys.argv[1]
md = read_model_description(fmu)
folder = extract(fmu)
three = md.fmiVersion.startswith("3")
if three:
    from fmpy.fmi3 import FMU3Slave as Slave
else:
    from fmpy.fmi2 import FMU2Slave as Slave
times = []
for k in range(2):
    t0 = time.perf_counter()
    s = Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"s{k}")
    s.instantiate()
    if three:
        s.enterInitializationMode(startTime=0.0)
    else:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
    s.exitInitializationMode()
    times.append(time.perf_counter() - t0)
print(json.dumps({"first": times[0], "second": times[1], "variables": len(md.modelVariables)}))
"""


def set_up(fmu: Path) -> dict:
    runs = []
    for _ in range(3):
        done = subprocess.run([sys.executable, "-c", PROBE, str(fmu)], capture_output=True, text=True, check=True)
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    return {key: statistics.median(r[key] for r in runs) for key in runs[0]}


def main(sizes) -> None:
    rows = []
    with tempfile.TemporaryDirectory(prefix="auvsync_fmi3_costs_") as tmp:
        for n in sizes:
            for fmi in (2, 3):
                spec = build.sync_spec(n, fmi)
                t0 = time.perf_counter()
                path = build.build_fmu(spec, Path(tmp))
                built = time.perf_counter() - t0
                cost = set_up(path)
                rows.append((spec.model_identifier, fmi, path.stat().st_size, built, cost["variables"], cost["first"], cost["second"]))
    print(f"{'FMU':16} {'FMI':>3} {'bytes':>9} {'build [s]':>9} {'variables':>9} {'set-up 1st [ms]':>15} {'2nd [ms]':>8}")
    for name, fmi, size, built, variables, first, second in rows:
        print(f"{name:16} {fmi:>3} {size:>9} {built:>9.2f} {variables:>9} {1e3 * first:>15.1f} {1e3 * second:>8.1f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="Size, build time and set-up time of the FMI 2 and FMI 3 sync FMUs.")
    parser.add_argument("sizes", type=int, nargs="*", default=[4, 256], metavar="N",
                        help="fleet sizes of the sync FMUs to build and measure (default: 4 256)")
    main(parser.parse_args().sizes)
