"""The speed table of the C FMUs against the Python FMUs, in one run (a benchmark: it prints figures, asserts nothing).

usage: python benchmarks/c_speed.py [--stop-time 150] [--sizes 4 16 64 256] [--steps 200000] [--fmus DIR] [--no-hosts] [--tables 1234]

1. ``case1`` over ``--stop-time`` s with the Python FMUs and with the C FMUs under our master (its C stepping
   loop, serial, results recorded at every step, summary.json written): the wall time of ``auvsync.run`` end to
   end, split into the master's set-up, its stepping loop (of which the FMUs' own steps and the recording) and
   what follows the loop (results file, summary, pre-flight, figures none), and the ratio python / c.
2. One FMU-step of each model, timed in C (``benchmarks/c_step_timer.c``, dlopen, no Python in the loop): what
   our master does to one instance per communication step (fmi2SetReal of its inputs, fmi2GetReal of its
   outputs, fmi2DoStep), for the Python FMU (through its loader shim) and the C FMU.
3. Ring fleets (``auvsync_orchestrator.scenario.ring_fleet``) of N vehicles, 2N + 1 FMUs, ``auvsync.run``, per FMU-step, for both
   implementations, each figure with its ratio to the first size (N = 4): end to end over the long horizon (Python FMUs
   3 s, C FMUs 22 s), stepping isolated as wall(long) - wall(short) (Python 3 s - 1 s, C 22 s - 2 s), and the master's
   run alone over the same difference (each C run the least of three).  3b: the C fleets' long run split into its
   phases (pre-flight, instantiate, stepping, recording, reading back, summary; ``benchmarks/run_phases.py``), what
   bounds it at each size.  Flat means every ratio within 1.25 from N = 4 to 256.
4. The same C FMUs of ``case1`` over ``--stop-time`` s under other masters: fmpy's container FMU
   (``auvsync export-fmu --impl c``, run by ``fmpy.simulate_fmu``), ecos (``export-ssp --impl c``, ecospy) and
   libcosim (``export-osp --impl c``, libcosimpy in a process of its own): wall time and per FMU-step.

The FMUs are built into ``--fmus`` (default: a temporary folder) when missing (building takes minutes: pass a folder
to keep them).  With the FMUs built, the whole benchmark takes about 10 minutes on 2 cores, most of it the Python FMUs
of table 3 at N = 256 (513 instances: about 18 ms a step, and their instantiation), hence their short horizons.
Single runs on a shared machine: treat differences under ~20 % as noise.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import run_phases

import auvsync
from auvsync_orchestrator.fmus.system import fmu_paths
from auvsync_orchestrator.scenario import load_scenario, ring_fleet

HERE = Path(__file__).resolve().parent
TIMER = HERE / "c_step_timer.c"
ROOT = HERE.parent


def _run(scenario, impl, fmus, out, stop):
    t0 = time.perf_counter()
    r = auvsync.run(scenario, stop_time=stop, impl=impl, fmus=fmus, out=out, fmu_timeout=0)
    return time.perf_counter() - t0, r


def case1_table(fmus: Path, work: Path, stop: float) -> dict:
    rows = {}
    for impl in ("python", "c"):
        _run("case1", impl, fmus, work / f"warm_{impl}", 0.1)  # builds the FMUs, warms the caches
        wall, r = _run("case1", impl, fmus, work / f"case1_{impl}", stop)
        rows[impl] = (wall, r.summary)
    n_fmus = 9
    print(f"\n1. case1 over {stop:g} s under our master (C stepping loop, every step recorded, summary.json), wall [s]")
    print(f"{'FMUs':8s} {'end to end':>11s} {'master':>8s} {'FMU steps':>10s} {'after':>7s} {'us/FMU-step':>12s} {'(FMU only)':>11s}")
    for impl, (wall, s) in rows.items():
        steps, master = s["steps"], s["wall_time_s"]
        in_fmus = s.get("fmu_step_time_s") or float("nan")
        print(f"{impl:8s} {wall:11.2f} {master:8.2f} {in_fmus:10.2f} {wall - master:7.2f} {1e6 * wall / (steps * n_fmus):12.3f} "
              f"{1e6 * in_fmus / (steps * n_fmus):11.3f}")
    (wp, sp), (wc, sc) = rows["python"], rows["c"]
    print(f"python / c: end to end {wp / wc:.1f}x, master {sp['wall_time_s'] / sc['wall_time_s']:.1f}x, "
          f"FMU steps {(sp.get('fmu_step_time_s') or 0) / (sc.get('fmu_step_time_s') or float('nan')):.1f}x")
    print("(master: the master's run, set-up and stepping loop; after: results file, summary, pre-flight, outside it)")
    return rows


def compile_timer(work: Path) -> Path | None:
    cc = shutil.which("cc")
    if cc is None:
        print("(no cc: the per-model table is left out)")
        return None
    exe = work / "c_step_timer"
    subprocess.run([cc, "-std=c99", "-O2", "-o", str(exe), str(TIMER), "-ldl"], check=True)
    return exe


def step_ns(timer: Path, fmu: Path, steps: int, work: Path) -> float:
    from fmpy import extract, read_model_description

    md = read_model_description(str(fmu))
    folder = Path(extract(str(fmu), unzipdir=str(work / f"x_{fmu.parent.name}_{fmu.stem}")))
    library = folder / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    ins = [f"i:{v.valueReference}" for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outs = [f"o:{v.valueReference}" for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    resources = (folder / "resources").resolve().as_uri()
    done = subprocess.run([str(timer), str(library), md.guid, str(steps), "0.01", f"r:{resources}", *ins, *outs], capture_output=True,
                          text=True, timeout=3600)
    if done.returncode:
        raise RuntimeError(f"{fmu}: {done.stderr.strip()[-300:]}")
    return float(done.stdout.split()[0])


def step_table(fmus: Path, work: Path, steps: int) -> None:
    timer = compile_timer(work)
    if timer is None:
        return
    python, c = fmu_paths(fmus, 4), fmu_paths(fmus, 4, impl="c")
    print(f"\n2. one FMU-step (set inputs, get outputs, doStep), timed in C over {steps} steps, FMI 2 [us]")
    print(f"{'model':12s} {'python':>9s} {'c':>9s} {'ratio':>8s}")
    for role in ("vehicle", "controller", "sync"):
        p = step_ns(timer, python[role], max(steps // 20, 1000), work) / 1e3
        q = step_ns(timer, c[role], steps, work) / 1e3
        print(f"{role + (' (N=4)' if role == 'sync' else ''):12s} {p:9.2f} {q:9.3f} {p / q:7.1f}x")


#: (short, long) horizons of the ring fleets [s]: stepping isolated is wall(long) - wall(short).  The C FMUs step so
#: fast that 2 s vanish in the set-up's noise; the Python FMUs at 256 vehicles take ~18 ms a step, so 3 s cost a minute
FLEET_STOPS = {"python": (1.0, 3.0), "c": (2.0, 22.0)}
#: each ring-fleet run timed this many times, the least kept (a loaded machine's noise only adds): the C runs are short
FLEET_REPEATS = {"python": 1, "c": 3}


def _fleet_row(n: int, impl: str, fmus: Path, work: Path) -> dict:
    """A ring fleet's costs per FMU-step [us]: end to end over the long horizon, stepping isolated, the master alone."""
    fmu_paths(fmus, n, impl=impl)  # built before the clock starts
    walls, masters, fmu_steps = [], [], []
    for stop in FLEET_STOPS[impl]:
        runs = [_run(ring_fleet(n, stop, 0.01), impl, fmus, work / f"ring{n}_{impl}_{stop:g}", stop) for _ in range(FLEET_REPEATS[impl])]
        walls.append(min(wall for wall, _ in runs))
        masters.append(min(r.summary["wall_time_s"] for _, r in runs))
        fmu_steps.append(runs[0][1].summary["steps"] * (2 * n + 1))
    extra = 1e6 / (fmu_steps[1] - fmu_steps[0])
    return {"end": 1e6 * walls[1] / fmu_steps[1], "stepping": extra * (walls[1] - walls[0]), "master": extra * (masters[1] - masters[0])}


def _c_phases(n: int, fmus: Path, work: Path) -> dict:
    """The phases of the C ring fleet's long run (cProfile, benchmarks/run_phases.py), us per FMU-step."""
    stop = FLEET_STOPS["c"][1]
    seconds, r = run_phases.phases(ring_fleet(n, stop, 0.01), stop_time=stop, impl="c", fmus=fmus, out=work / f"ring{n}_c_profiled",
                                   fmu_timeout=0)
    return {k: 1e6 * v / (r.summary["steps"] * (2 * n + 1)) for k, v in seconds.items()}


def fleet_table(fmus: Path, work: Path, sizes) -> None:
    (p0, p1), (c0, c1) = FLEET_STOPS["python"], FLEET_STOPS["c"]
    print(f"\n3. ring fleets, auvsync.run [us per FMU-step]: end to end over the long horizon (python {p1:g} s, c {c1:g} s); stepping "
          f"isolated as wall(long) - wall(short) (python {p0:g} s, c {c0:g} s); the master's run alone, the same difference; "
          "each with its ratio to the first size")
    print(f"{'N':>5s} {'FMUs':>6s} " + " ".join(f"{impl + ' ' + what:>16s} {'ratio':>6s}" for impl in ("python", "c")
                                                for what in ("end", "stepping", "master")))
    for impl in ("python", "c"):  # the imports and first loads paid before any clock starts
        _run(ring_fleet(sizes[0], 0.1, 0.01), impl, fmus, work / f"warm_ring_{impl}", 0.1)
    first, phase_rows = {}, {}
    for n in sizes:
        row = {impl: _fleet_row(n, impl, fmus, work) for impl in ("python", "c")}
        phase_rows[n] = _c_phases(n, fmus, work)
        cells = []
        for impl in ("python", "c"):
            first.setdefault(impl, row[impl])
            for what in ("end", "stepping", "master"):
                cells.append(f"{row[impl][what]:16.3f} {row[impl][what] / first[impl][what]:5.2f}x")
        print(f"{n:5d} {2 * n + 1:6d} " + " ".join(cells), flush=True)
    print(f"\n3b. where the C ring fleet's long run ({c1:g} s) goes, cProfile's cumulative times (it slows Python calls: shares, "
          "not timings) [us per FMU-step]")
    print(f"{'N':>5s} " + " ".join(f"{p:>11s}" for p in ("total",) + run_phases.PHASES))
    for n, ph in phase_rows.items():
        print(f"{n:5d} " + " ".join(f"{ph[p]:11.3f}" for p in ("total",) + run_phases.PHASES))


def hosts_table(fmus: Path, work: Path, stop: float) -> None:
    from fmpy import simulate_fmu

    from auvsync_orchestrator.cli import main as cli
    from auvsync_orchestrator.fmus.export import PARAMETER_SET

    sc = load_scenario("case1")
    h = sc.experiment.step_size
    fmu_steps = round(stop / h) * 9
    rows = []
    container = work / "Case1C.fmu"
    assert cli(["export-fmu", "case1", str(container), "--fmus", str(fmus), "--impl", "c"]) == 0
    t0 = time.perf_counter()
    simulate_fmu(str(container), stop_time=stop, step_size=h, output_interval=h)
    rows.append(("fmpy container (simulate_fmu)", time.perf_counter() - t0))
    ssp = work / "case1c.ssp"
    assert cli(["export-ssp", "case1", str(ssp), "--fmus", str(fmus), "--impl", "c"]) == 0
    try:
        from ecospy import EcosSimulation

        t0 = time.perf_counter()
        with EcosSimulation(step_size=h, ssp_path=str(ssp)) as sim:
            sim.init(parameter_set=PARAMETER_SET)
            sim.step_until(stop)
            sim.terminate()
        rows.append(("ecos (ecospy, SSP)", time.perf_counter() - t0))
    except ImportError:
        rows.append(("ecos (ecospy not installed)", float("nan")))
    osp = work / "osp"
    assert cli(["export-osp", "case1", str(osp), "--fmus", str(fmus), "--impl", "c"]) == 0
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, str(ROOT / "tests" / "libcosim_run.py"), str(osp), "[]", "--until", repr(stop)],
                          capture_output=True, text=True, timeout=3600)
    rows.append(("libcosim (libcosimpy, OSP; own process)", time.perf_counter() - t0 if done.returncode == 0 else float("nan")))
    print(f"\n4. case1 over {stop:g} s with the C FMUs under other masters")
    print(f"{'master':42s} {'wall [s]':>9s} {'us/FMU-step':>12s}")
    for name, wall in rows:
        print(f"{name:42s} {wall:9.2f} {1e6 * wall / fmu_steps:12.3f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--stop-time", type=float, default=150.0, help="simulated seconds of case1 (default: %(default)s)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 16, 64, 256], help="ring fleet sizes (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=200000, help="steps of each C FMU in table 2 (default: %(default)s)")
    parser.add_argument("--fmus", type=Path, default=None, help="FMU folder (default: a temporary one, built into)")
    parser.add_argument("--no-hosts", action="store_true", help="leave out table 4 (fmpy container, ecos, libcosim)")
    parser.add_argument("--tables", default="1234", help="which tables to print, e.g. 3 (default: %(default)s)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="auvsync_cspeed_") as tmp:
        work = Path(tmp)
        fmus = args.fmus or work / "fmus"
        if "1" in args.tables:
            case1_table(fmus, work, args.stop_time)
        if "2" in args.tables:
            step_table(fmus, work, args.steps)
        if "3" in args.tables:
            fleet_table(fmus, work, args.sizes)
        if "4" in args.tables and not args.no_hosts:
            hosts_table(fmus, work, args.stop_time)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
