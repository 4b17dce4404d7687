"""Benchmark (not a test): the figures of issue 10's table, for this tree and optionally another one.

    python benchmarks/bench.py [--before DIR] [--quick] [--sizes 4 16 64 128 256] [--horizon 2]

Every figure is measured in a fresh subprocess (so peak memory is the
measurement's own), with the tree's own sources and FMUs: ``--before DIR``
runs the same measurements on another checkout (e.g. a worktree of the
commit before the change) and prints both columns and their ratio.

Figures (ring fleets of ``auvsync_orchestrator.scenario.ring_fleet``, h = 0.01 s,
Gauss-Seidel):

* cost per FMU-step: wall time of the stepping loop / (FMUs x steps), per N;
* set-up: wall time from ``run_cosim`` to the first step (model
  descriptions, instantiation, initialisation; FMUs already built) and the
  size of ``AuvsyncSync<N>.fmu``;
* one vehicle (``circle``) and ``case1``: co-simulation time per step against
  two plain-Python costs, and the ratios; with results recorded at every
  step, and (this tree) every 0.1 s:

  - the FMU bodies' math kernels called directly (vehicle RK4 with ramped
    inputs, the control law, the consensus speed command): what the FMUs
    compute at the least, without the rest of their Python (derived
    outputs, the virtual target's integration, the network layer);
  - the FMU classes called directly: the very slave objects of the run,
    stepped on in this process through their own ``do_step``, ``get_real``
    and ``set_real`` in the master's order, without FMI (this tree only);
* case1's results: rows x columns, size on disk, peak RSS of the run;
* 450 s of 64 vehicles with ``--output-interval 0.1``: peak RSS, results on
  disk (``--quick`` skips it, and runs shorter horizons).

The co-simulation and body figures are the best of three (bodies: of 15)
interleaved runs, the other figures single runs: on a shared machine treat
differences under ~20 % as noise.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import tree_fmus, use_tree  # noqa: E402  (benchmarks/ is on sys.path: this script's folder)

HERE = Path(__file__).resolve()
THIS_ROOT = HERE.parent.parent


# --- measurements (run in a subprocess with the tree under test first on sys.path) ---------
def _setup(root: Path):
    use_tree(root)


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _has_sink(run_cosim) -> bool:
    import inspect

    return "sink" in inspect.signature(run_cosim).parameters


def _fmu_paths():
    """``fmu_paths`` of the tree under test: in ``auvsync_orchestrator.fmus.system``, or in ``auvsync_orchestrator.run`` before issue 17."""
    try:
        from auvsync_orchestrator.fmus.system import fmu_paths
    except ImportError:
        from auvsync_orchestrator.run import fmu_paths
    return fmu_paths


def m_fleet(root, n, horizon):
    """Cost per FMU-step and set-up time of a ring fleet of n vehicles."""
    from auvsync_orchestrator.run import run_cosim
    from auvsync_orchestrator.scenario import ring_fleet

    fmu_dir = tree_fmus(root)
    t0 = time.perf_counter()
    paths = _fmu_paths()(fmu_dir, n)
    built = time.perf_counter() - t0
    sc = ring_fleet(n, horizon, 0.01)
    t0 = time.perf_counter()
    res = run_cosim(sc, fmu_dir, "gauss-seidel", horizon, 0.01)
    total = time.perf_counter() - t0
    n_fmu = 2 * n + 1
    out = {
        "n": n,
        "fmu_step_us": res.loop_time_s / (n_fmu * res.steps) * 1e6,
        "setup_s": total - res.loop_time_s,
        "sync_fmu_mb": paths["sync"].stat().st_size / 1e6,
        "build_or_check_s": built,
        "peak_rss_mb": _peak_rss_mb(),
    }
    return out


def _bodies_us(sc, repeats=2000, best_of=5):
    """Plain-Python cost of one step of the scenario's FMU bodies (no FMI layer) [us], best of ``best_of``."""
    runs = [_bodies_once(sc, repeats) for _ in range(best_of)]
    return None if None in runs else min(runs)


def _bodies_once(sc, repeats):
    from auvsync_core.control import control_law
    from auvsync_core.vehicle_model import integrate_linear_inputs

    per = 0.0
    for v in sc.vehicles:
        state = (v.x0, v.y0, v.psi0, v.u0, v.v0, v.r0)
        point = v.path.at(v.lambda0)
        t0 = time.perf_counter()
        for _ in range(repeats):
            integrate_linear_inputs(state, 10.0, 0.5, 1.0, -0.2, sc.vehicle, 0.01, 0.01)
            control_law(*state, point, 1.0, 0.0, 0.0, sc.vehicle, sc.gains)
            point = v.path.at(v.lambda0)  # the controller's step evaluates its path at the new lambda
        per += (time.perf_counter() - t0) / repeats
    if sc.fleet:
        try:
            per += _consensus_us(sc, repeats)
        except (AttributeError, TypeError) as err:  # another consensus API (e.g. a later sync FMU): say so
            print(f"consensus body not measured: {err!r}", file=sys.stderr)
            return None
    return per * 1e6


def _consensus_us(sc, repeats):
    from auvsync_core import consensus

    n = len(sc.vehicles)
    graph = sc.sync.graph
    neighbours = graph.neighbours()
    bands = list(sc.sync.bands)
    rho = [v.rho for v in sc.vehicles]
    xi = [0.1 * i for i in range(n)]
    ones = [1.0] * n
    zeros = [0.0] * n
    t0 = time.perf_counter()
    for _ in range(repeats):
        consensus.speed_command(xi, ones, ones, zeros, zeros, zeros, rho, bands, lambda x: consensus.laplacian_apply(neighbours, x))
    return (time.perf_counter() - t0) / repeats


def _hooks(master):
    """(free, staged transfers, Transfer class, recorders(sim, loaded)) under their names in this tree's master, or None.

    Since the re-housing (issue 17) they are ``Execution.free``, ``Execution.staged_transfers``,
    ``transfers.Transfer`` and ``observers.recording.recorders``; before, private members of ``master``.
    """
    if hasattr(master.CoSimulation, "staged_transfers"):
        from auvsync_orchestrator.cosim.observers.recording import recorders
        from auvsync_orchestrator.cosim.transfers import Transfer

        return "free", "staged_transfers", Transfer, lambda sim, loaded: recorders(loaded, sim.record)
    if hasattr(master, "_Ready"):
        return "_free", "_staged_transfers", master._Transfer, lambda sim, loaded: sim._recorders(loaded)
    return None  # an older master lacks what the probe reads


def _classes_us(master, steps=2000):
    """Run a co-simulation's FMU classes in plain Python: the same calls, in the master's order, no FMI.

    Installed as the master's ``free`` for one run: before the instances go,
    their Python slave objects (alive in this process: pythonfmu runs them in
    this interpreter) are stepped ``steps`` more times through their own
    ``do_step``, ``get_real`` and ``set_real``, each transfer and each
    recorded row as the master moves it.  Returns the figure in a list.
    """
    import gc

    import pythonfmu

    free_name, staged_name, transfer_class, recorders_of = _hooks(master)
    original = getattr(master.CoSimulation, free_name)
    staged = getattr(master.CoSimulation, staged_name)
    seen, out = {}, []

    def keep(self, loaded):
        seen["stages"] = staged(self, loaded)
        return seen["stages"]

    def free(self, loaded):
        try:
            frozen = gc.get_freeze_count()
            gc.unfreeze()  # the master froze the instances' objects out of gc.get_objects()
            slaves = {o.instance_name: o for o in gc.get_objects() if isinstance(o, pythonfmu.Fmi2Slave)}
            if frozen:
                gc.freeze()
            plan = []
            for st in seen["stages"]:
                blocks = [(st.src, st.src_vr, st.dst, st.dst_vr)] if isinstance(st, transfer_class) else [b[:4] for b in st.blocks]
                plan += [(slaves[a.name], list(av), slaves[b.name], list(bv)) for a, av, b, bv in blocks]
            _, row, recorders = recorders_of(self, loaded)
            rec = [(slaves[r.x.name], list(r.vrs)) for r in recorders]
            steppers = [slaves[x.name] for x in loaded]
            t, h = 1000.0, 0.01
            t0 = time.perf_counter()
            for _ in range(steps):
                for o in steppers:
                    o.do_step(t, h)
                for src, svr, dst, dvr in plan:
                    dst.set_real(dvr, src.get_real(svr))
                i = 0
                for o, vrs in rec:
                    v = o.get_real(vrs)
                    row[i:i + len(v)] = v
                    i += len(v)
                t += h
            out.append((time.perf_counter() - t0) / steps * 1e6)
        finally:
            setattr(master.CoSimulation, free_name, original)
            setattr(master.CoSimulation, staged_name, staged)
        return original(self, loaded)

    setattr(master.CoSimulation, staged_name, keep)
    setattr(master.CoSimulation, free_name, free)
    return out


def m_ratio(root, name, horizon):
    """Co-simulation per step against the bodies' plain-Python cost, for a built-in scenario."""
    try:
        from auvsync_orchestrator.cosim import master
    except ImportError:  # a --before tree from before the packages (issue 17)
        from auvsync_orchestrator import master
    from auvsync_orchestrator.run import run_cosim
    from auvsync_orchestrator.scenario import load_scenario

    sc = load_scenario(name)
    fmu_dir = tree_fmus(root)
    _fmu_paths()(fmu_dir, len(sc.vehicles) if sc.fleet else None)
    # best of three, interleaved with the bodies' measurement: the least disturbed figures of a shared machine
    full, sparse, bodies, classes = [], [], [], []
    for _ in range(3):
        probe = _classes_us(master) if _hooks(master) is not None else None
        res = run_cosim(sc, fmu_dir, "gauss-seidel", horizon, 0.01)
        if probe:
            classes.append(probe[0])
        full.append((res.loop_time_s / res.steps * 1e6, res.record_time_s / res.steps * 1e6))
        if _has_sink(run_cosim):
            try:
                from auvsync_orchestrator.results.store import ResultWriter
            except ImportError:  # before issue 17
                from auvsync_orchestrator.results import ResultWriter

            with tempfile.TemporaryDirectory() as tmp, ResultWriter(tmp, "parquet", 10) as writer:
                res = run_cosim(sc, fmu_dir, "gauss-seidel", horizon, 0.01, sink=writer)
            sparse.append(res.loop_time_s / res.steps * 1e6)
        bodies.append(_bodies_us(sc))
    best = min(full)
    out = {"name": name, "cosim_us": best[0], "record_us": best[1], "bodies_us": None if None in bodies else min(bodies),
           "classes_us": min(classes) if classes else None}
    if sparse:
        out["cosim_sparse_us"] = min(sparse)
    return out


def _dir_size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def m_run(root, name, stop_time, interval):
    """A whole `run` through the CLI: results on disk and peak RSS."""
    from auvsync_orchestrator.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        args = ["run", name, "--out", tmp, "--quiet", "--fmus", str(tree_fmus(root))]
        if stop_time is not None:
            args += ["--stop-time", str(stop_time)]
        if interval is not None:
            args += ["--output-interval", str(interval)]
        t0 = time.perf_counter()
        with open(os.devnull, "w") as null:
            saved, sys.stdout = sys.stdout, null
            try:
                code = main(args)
            finally:
                sys.stdout = saved
        wall = time.perf_counter() - t0
        if code != 0:
            raise RuntimeError(f"auvsync {' '.join(args)} exited {code}")
        files = [p for p in Path(tmp).iterdir() if p.name.startswith("results")]
        size = sum(_dir_size(p) for p in files)
        rows = cols = None
        try:
            try:
                from auvsync_orchestrator.results.store import RunView
            except ImportError:  # before issue 17
                from auvsync_orchestrator.results import RunView

            view = RunView(tmp)
            rows, cols = len(view.time), len(view.names) + 1
        except ImportError:  # a tree without auvsync_orchestrator.results.store: CSV
            with open(files[0]) as f:
                cols = len(f.readline().split(","))
                rows = sum(1 for _ in f)
    return {"name": name, "results_mb": size / 1e6, "rows": rows, "columns": cols, "peak_rss_mb": _peak_rss_mb(),
            "wall_s": wall, "file": files[0].name}


def m_fleet_run(root, n, stop_time, interval):
    """run_scenario (what `auvsync run` calls) of a ring fleet: results on disk and peak RSS."""
    try:
        from auvsync_orchestrator.results.store import RunView
    except ImportError:  # before issue 17
        from auvsync_orchestrator.results import RunView
    from auvsync_orchestrator.run import RunSettings, run_scenario
    from auvsync_orchestrator.scenario import ring_fleet

    sc = ring_fleet(n, stop_time, 0.01)
    _fmu_paths()(tree_fmus(root), n)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_scenario(sc, RunSettings(stop_time=stop_time, output_interval=interval), Path(tmp), tree_fmus(root))
        wall = time.perf_counter() - t0
        view = RunView(tmp)
        size = _dir_size(view.path)
        return {"name": sc.name, "results_mb": size / 1e6, "rows": len(view.time), "columns": len(view.names) + 1,
                "peak_rss_mb": _peak_rss_mb(), "wall_s": wall, "file": view.path.name}


MEASURES = {"fleet": m_fleet, "ratio": m_ratio, "run": m_run, "fleet_run": m_fleet_run}


def _worker(argv) -> None:
    what, root, args = argv[0], Path(argv[1]), json.loads(argv[2])
    _setup(root)
    print(json.dumps(MEASURES[what](root, *args)), flush=True)
    # Leave without finalising the interpreter: with hundreds of pythonfmu
    # instances loaded, the exit itself now and then aborts ("corrupted
    # double-linked list", see CoSimulation._free) after the figures are out;
    # with the extracted FMUs removed (a --before checkout may predate auvsync_orchestrator.common.tempdirs).
    try:
        from auvsync_orchestrator.common.tempdirs import remove_all
    except ImportError:
        pass
    else:
        remove_all()
    os._exit(0)


# --- driver ------------------------------------------------------------------------------------
def measure(root: Path, what: str, *args, env=None):
    cmd = [sys.executable, str(HERE), "--worker", what, str(root), json.dumps(args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=str(root), env=None if env is None else {**os.environ, **env})
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 and not lines:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"error": f"exit {proc.returncode}: {tail}"}
    return json.loads(lines[-1])


def _fmt(x, spec):
    return "n/a" if x is None else format(x, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 epilog=f"FMUs are built per tree under {tree_fmus(THIS_ROOT).parent}, results in temporary folders.")
    ap.add_argument("--before", type=Path, default=None, help="another checkout to measure too (the 'before' column)")
    ap.add_argument("--sizes", type=int, nargs="*", default=[4, 16, 64, 128, 256])
    ap.add_argument("--horizon", type=float, default=2.0, help="simulated seconds of each fleet run")
    ap.add_argument("--quick", action="store_true", help="skip the 450 s runs of case1 and of 64 vehicles")
    args = ap.parse_args()
    trees = [("after", THIS_ROOT)] + ([("before", args.before.resolve())] if args.before else [])
    cols = [name for name, _ in trees]

    def row(label, values, spec, unit=""):
        cells = [_fmt(v, spec) for v in values]
        ratio = ""
        if len(values) == 2 and values[0] and values[1]:
            ratio = f"  (after/before {values[0] / values[1]:.2f})"
        print(f"  {label:<44}" + "".join(f"{c:>12}" for c in cells) + f" {unit}{ratio}")

    print(f"auvsync benchmark: {' / '.join(f'{n} = {r}' for n, r in trees)}; {os.cpu_count()} cores; load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"  {'':<44}" + "".join(f"{c:>12}" for c in cols))

    print(f"ring fleets, {args.horizon:g} s at h = 0.01 s, Gauss-Seidel")
    fleet = {name: {n: measure(root, "fleet", n, args.horizon) for n in args.sizes} for name, root in trees}
    for n in args.sizes:
        row(f"N = {n:<3} cost per FMU-step", [fleet[c][n].get("fmu_step_us") for c in cols], ".1f", "us")
    for n in args.sizes:
        row(f"N = {n:<3} run_cosim to the first step", [fleet[c][n].get("setup_s") for c in cols], ".2f", "s")
    for n in args.sizes:
        row(f"N = {n:<3} AuvsyncSync{n}.fmu", [fleet[c][n].get("sync_fmu_mb") for c in cols], ".2f", "MB")
    for c in cols:
        errs = {n: r["error"] for n, r in fleet[c].items() if "error" in r}
        if errs:
            print(f"  ({c}: failed {errs})")
    for c in cols:
        ok = [n for n in args.sizes if "fmu_step_us" in fleet[c][n]]
        if len(ok) >= 2:
            a, b = fleet[c][ok[0]]["fmu_step_us"], fleet[c][ok[-1]]["fmu_step_us"]
            print(f"  {c}: cost per FMU-step at N = {ok[-1]} is {b / a:.2f}x N = {ok[0]} (done when within 1.25x)")

    print("co-simulation against the FMU bodies called directly in Python (per communication step)")
    horizons = {"circle": 100.0, "case1": 30.0}
    for name, horizon in horizons.items():
        r = {c: measure(root, "ratio", name, horizon) for c, root in trees}
        row(f"{name}: co-simulation (every step recorded)", [r[c].get("cosim_us") for c in cols], ".1f", "us")
        row(f"{name}:   of which recording", [r[c].get("record_us") for c in cols], ".1f", "us")
        row(f"{name}: co-simulation (recorded every 0.1 s)", [r[c].get("cosim_sparse_us") for c in cols], ".1f", "us")
        row(f"{name}: FMU bodies in plain Python", [r[c].get("bodies_us") for c in cols], ".1f", "us")
        row(f"{name}: ratio, every step recorded", [_div(r[c].get("cosim_us"), r[c].get("bodies_us")) for c in cols], ".2f", "x")
        row(f"{name}: ratio, recorded every 0.1 s", [_div(r[c].get("cosim_sparse_us"), r[c].get("bodies_us")) for c in cols], ".2f", "x")
        row(f"{name}: FMU classes called in plain Python", [r[c].get("classes_us") for c in cols], ".1f", "us")
        row(f"{name}: ratio to the classes, every step", [_div(r[c].get("cosim_us"), r[c].get("classes_us")) for c in cols], ".2f", "x")
        if "after" in cols:  # what the C stepping loop and the shim's fast path each bring (this tree only)
            for label, env in (("co-sim., Python loop", {"AUVSYNC_C_LOOP": "0"}),
                               ("co-sim., Python loop, no shim fast path", {"AUVSYNC_C_LOOP": "0", "AUVSYNC_FMU_FAST": "0"})):
                alt = measure(THIS_ROOT, "ratio", name, horizon, env=env)
                print(f"  {name + ': ' + label:<44}{_fmt(alt.get('cosim_us'), '.1f'):>12} us"
                      f"  ({_fmt(_div(alt.get('cosim_us'), r['after'].get('bodies_us')), '.2f')}x the bodies)")
        for c in cols:
            if "error" in r[c]:
                print(f"  ({c}: failed {r[c]['error']})")

    if args.quick:
        return
    print("whole runs through `auvsync run` (results on disk, peak RSS of the process)")
    r = {c: measure(root, "run", "case1", None, None) for c, root in trees}
    _run_rows(row, r, cols, "case1, 450 s, every step")
    if "after" in cols:
        r = {"after": measure(THIS_ROOT, "fleet_run", 64, 450.0, 0.1)}
        if args.before:
            r["before"] = {"error": "not run: the old master keeps all 45,001 rows x 1,729 columns in memory (0.6 GB) and has no --output-interval"}
        _run_rows(row, r, cols, "64 vehicles, 450 s, every 0.1 s")


def _run_rows(row, r, cols, label):
    row(f"{label}: results on disk", [r[c].get("results_mb") for c in cols], ".1f", "MB")
    row(f"{label}: rows", [r[c].get("rows") for c in cols], "d")
    row(f"{label}: columns", [r[c].get("columns") for c in cols], "d")
    row(f"{label}: peak RSS", [r[c].get("peak_rss_mb") for c in cols], ".0f", "MB")
    row(f"{label}: wall time", [r[c].get("wall_s") for c in cols], ".1f", "s")
    for c in cols:
        if "error" in r[c]:
            print(f"  ({c}: {r[c]['error']})")


def _div(a, b):
    return None if a is None or not b else a / b


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        _worker(sys.argv[2:])
    else:
        main()
