"""The C sync FMU across fleet sizes: its FMU state and the cost of one step for N = 4, 16, 64, 256; prints a table.

usage: python benchmarks/c_sync_sizes.py [--sizes 4,16,64,256] [--steps K] [--fmus DIR]   (--help)

Per N, the FMI 2 C sync FMU built for N on a lossy TDMA network (0.8 s packets in 1.5 s slots,
Gilbert-Elliott losses, a ring of N links, the vehicles 400 m apart on a line), stepped ``--steps`` times
of 0.25 s through ``fmi2DoStep`` (ctypes, no fmpy wrapper) after a warm-up round of N slots, so packets are
in flight: microseconds per step; the serialised FMU state (``fmi2SerializedFMUstateSize``) in KiB; and
the microseconds of one ``fmi2GetFMUstate`` + ``fmi2SetFMUstate`` pair (a copy of the state).  The network's
capacities follow from N (src/auvsync_c/core/network.h): the state grows with N^2 (what each receiver knows
of each sender, the links' generators) and N; a step costs what the Python's does per vehicle and link.

The FMUs are built into ``--fmus`` (default: a temporary folder).  Single runs on a shared machine: treat
the numbers as +-20 %.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from auvsync_orchestrator.fmus import build
from auvsync_orchestrator.fmus.cfmu import package
from auvsync_sync_fmu.slave import link_capacity

H = 0.25


def _instance(fmu: Path, n: int):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    s.instantiate()
    ints = {"mac": 2, "payload_bytes": 8, "loss_model": 2, "seed": 7}
    reals = {"slot": 1.5, "guard": 0.5, "loss_p_gb": 0.2, "loss_p_bg": 0.4, "loss_good": 0.05, "loss_bad": 0.9}
    s.setInteger([vr[k] for k in ints], list(ints.values()))
    s.setReal([vr[k] for k in reals], list(reals.values()))
    ring = [(1, 2)] if n == 2 else [(i, i % n + 1) for i in range(1, n + 1)]
    ring += [(0, 0)] * (link_capacity(n) - len(ring))
    s.setInteger([vr[f"link_{k}_i"] for k in range(1, len(ring) + 1)], [i for i, _ in ring])
    s.setInteger([vr[f"link_{k}_j"] for k in range(1, len(ring) + 1)], [j for _, j in ring])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr[f"x_{k}"] for k in range(1, n + 1)], [400.0 * k for k in range(n)])
    s.setReal([vr[f"xi_dot_{k}"] for k in range(1, n + 1)], [1.0] * n)
    return s


def measure(fmu: Path, n: int, steps: int) -> tuple[float, int, float]:
    """(us per step, serialised state bytes, us per get + set FMU state) of the C sync FMU for n vehicles."""
    s = _instance(fmu, n)
    do_step, component = s.fmi2DoStep, s.component
    warm = int(n * 1.5 / H) + 1  # one TDMA round: every vehicle has sent
    for k in range(warm):
        do_step(component, k * H, H, 1)
    t0 = time.perf_counter()
    for k in range(warm, warm + steps):
        do_step(component, k * H, H, 1)
    per_step = 1e6 * (time.perf_counter() - t0) / steps
    state = s.getFMUstate()
    size = len(s.serializeFMUstate(state))
    copies = max(3, min(200, steps // 20))
    t0 = time.perf_counter()
    for _ in range(copies):
        s.setFMUstate(state)
        s.freeFMUstate(state)
        state = s.getFMUstate()
    per_copy = 1e6 * (time.perf_counter() - t0) / copies
    s.freeFMUstate(state)
    s.terminate()
    s.freeInstance()
    return per_step, size, per_copy


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="4,16,64,256", help="fleet sizes, comma-separated (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per size (default: %(default)s)")
    parser.add_argument("--fmus", type=Path, default=None, help="FMU folder (default: a temporary one)")
    args = parser.parse_args(argv)
    sizes = [int(k) for k in args.sizes.split(",")]
    with tempfile.TemporaryDirectory(prefix="auvsync_csizes_") as tmp:
        out = args.fmus or Path(tmp)
        print(f"the C sync FMU (FMI 2), lossy TDMA ring, {args.steps} steps of {H:g} s after one round")
        print(f"{'N':>5s} {'us per step':>12s} {'us per vehicle':>15s} {'state [KiB]':>12s} {'get+set state [us]':>19s}")
        for n in sizes:
            fmu, _ = package.build_c_fmu(build.sync_spec(n, 2), out, platforms=["x86_64-linux"])
            per_step, size, per_copy = measure(fmu, n, args.steps)
            print(f"{n:5d} {per_step:12.1f} {per_step / n:15.2f} {size / 1024:12.1f} {per_copy:19.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
