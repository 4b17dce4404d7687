"""Command-line interface: parses arguments and delegates.

    auvsync build [--out DIR] [--vehicles N ...]
    auvsync validate [DIR]
    auvsync run SCENARIO [--out DIR] [--stop-time T] [--step H]
                [--master gauss-seidel|jacobi] [--engine cosim|reference]
                [--output-interval T] [--format parquet|csv] [--jobs N]
                [--plot] [--quiet]
    auvsync scenarios
    auvsync export-ssp SCENARIO OUT.ssp
    auvsync export-osp SCENARIO DIR

Exit codes: 0 success, 1 a run or a validation found problems, 2 bad input
(unknown scenario, invalid field, bad option).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_FMU_DIR = Path(__file__).resolve().parent.parent / "fmus"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auvsync", description="FMI co-simulation of synchronised AUV path following")
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="build the FMUs")
    b.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR, help="output folder (default: fmus/ of the repository)")
    b.add_argument("--vehicles", type=int, nargs="*", default=[], metavar="N",
                   help="also build the synchronisation FMU for fleets of N vehicles (N >= 2)")

    v = sub.add_parser("validate", help="validate built FMUs with fmpy's validator")
    v.add_argument("dir", nargs="?", type=Path, default=DEFAULT_FMU_DIR, help="folder of .fmu files")

    r = sub.add_parser("run", help="run a built-in scenario (by name) or a TOML scenario file")
    r.add_argument("scenario")
    r.add_argument("--out", type=Path, default=Path("out"), help="folder for the results and summary.json (default: out/)")
    r.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time [s]")
    r.add_argument("--step", type=float, default=None, help="override the communication step [s]")
    r.add_argument("--master", choices=("gauss-seidel", "jacobi"), default=None)
    r.add_argument("--engine", choices=("cosim", "reference"), default="cosim")
    r.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR, help="folder of built FMUs (built when missing)")
    r.add_argument("--output-interval", type=float, default=None, metavar="T",
                   help="record every T seconds of simulated time, a multiple of the step (default: every step)")
    r.add_argument("--format", choices=("parquet", "csv"), default="parquet",
                   help="results file: results.parquet/ (default) or results.csv; load either with orchestrator.results.load_results")
    r.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="co-simulate a fleet in N processes (gauss-seidel; same results; default 1)")
    r.add_argument("--plot", action="store_true", help="also write PNG figures into the output folder")
    r.add_argument("--quiet", action="store_true", help="no progress bar")

    sub.add_parser("scenarios", help="list the built-in scenarios")

    e = sub.add_parser("export-ssp", help="write an SSP 1.0 archive of a scenario's wired system")
    e.add_argument("scenario")
    e.add_argument("out", type=Path, help="the .ssp file to write")
    e.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR, help="folder of built FMUs (built when missing)")

    o = sub.add_parser("export-osp", help="write the FMUs and an OspSystemStructure.xml (libcosim) into a folder")
    o.add_argument("scenario")
    o.add_argument("out", type=Path, help="the folder to write")
    o.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR, help="folder of built FMUs (built when missing)")
    return p


class ProgressBar:
    """A one-line progress bar on stderr, shown only once a run has taken more than 2 s."""

    def __init__(self, stream, delay: float = 2.0, width: int = 40):
        import time

        self.stream = stream
        self.delay = delay
        self.width = width
        self.clock = time.perf_counter
        self.start = self.clock()
        self.last = 0.0
        self.shown = False

    def __call__(self, done, total):
        now = self.clock()
        if now - self.start < self.delay or now - self.last < 0.2:
            return
        self.last = now
        frac = min(max(done / total, 0.0), 1.0) if total else 1.0
        filled = int(frac * self.width)
        eta = (now - self.start) * (1 - frac) / frac if frac > 0 else float("nan")
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * frac:5.1f} %  eta {eta:5.0f} s")
        self.stream.flush()
        self.shown = True

    def close(self):
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False


def _error(message: str) -> int:
    print(f"auvsync: error: {message}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)

    if args.command == "build":
        from .build import BuildError, build_all

        bad = [n for n in args.vehicles if n < 2]
        if bad:
            return _error(f"--vehicles: a fleet needs at least 2 vehicles, got {bad}")
        try:
            for path in build_all(args.out, args.vehicles):
                print(path)
        except BuildError as err:
            print(f"auvsync: {err}", file=sys.stderr)
            return 1
        return 0

    if args.command == "validate":
        from .validate import validate_dir

        if not args.dir.is_dir():
            return _error(f"{args.dir} is not a folder")
        report = validate_dir(args.dir)
        if not report:
            return _error(f"no .fmu files in {args.dir}")
        bad = 0
        for fmu, problems in report.items():
            print(f"{fmu}: {'no problems' if not problems else f'{len(problems)} problem(s)'}")
            for problem in problems:
                print(f"  - {problem}")
            bad += len(problems)
        return 0 if bad == 0 else 1

    if args.command == "scenarios":
        from .scenario import builtin_names, load_scenario

        for name in builtin_names():
            print(f"{name}: {load_scenario(name).description}")
        return 0

    if args.command in ("export-ssp", "export-osp"):
        from .export import ExportError, export_osp, export_ssp
        from .scenario import ScenarioError, load_scenario

        try:
            scenario = load_scenario(args.scenario)
            path = (export_ssp if args.command == "export-ssp" else export_osp)(scenario, args.out, args.fmus)
        except (ScenarioError, ExportError) as err:
            return _error(str(err))
        print(path)
        return 0

    if args.command == "run":
        from .master import CoSimulationError, SystemError_
        from .run import RunSettings, run_scenario
        from .scenario import ScenarioError, load_scenario

        for flag, value in (("--stop-time", args.stop_time), ("--step", args.step), ("--output-interval", args.output_interval)):
            if value is not None and not (value > 0 and value < float("inf")):
                return _error(f"{flag} must be a positive finite number, got {value}")
        try:
            scenario = load_scenario(args.scenario)
        except ScenarioError as err:
            return _error(str(err))
        settings = RunSettings(args.engine, args.master, args.stop_time, args.step, args.output_interval, args.format, args.jobs)
        bar = None if args.quiet else ProgressBar(sys.stderr)
        try:
            results, summary = run_scenario(scenario, settings, args.out, args.fmus, progress=bar)
        except (SystemError_, ValueError) as err:
            return _error(str(err))
        except CoSimulationError as err:
            if bar is not None:
                bar.close()
            print(f"auvsync: run failed: {err}", file=sys.stderr)
            if err.partial is not None:
                from .results import results_path

                print(f"auvsync: results up to t = {err.partial.time[-1]:g} s written to {results_path(args.out)}", file=sys.stderr)
            return 1
        if bar is not None:
            bar.close()
        final = summary["final"]
        print(
            f"{scenario.name} [{summary['engine']}"
            + (f", {summary['master']}" if summary["master"] else "")
            + f"]: t = {summary['stop_time']:g} s, wall {summary['wall_time_s']:.2f} s; "
            f"final |y_e| {final['cross_track_abs_max']:.2e} m, |s_e| {final['along_track_abs_max']:.2e} m, "
            f"|psi_e| {final['heading_error_abs_max']:.2e} rad; u = {', '.join(f'{x:.4f}' for x in final['u'])} m/s"
        )
        if "sync_error_abs_max" in final:
            print(f"final synchronisation error {final['sync_error_abs_max']:.2e} (normalised units); u_d = "
                  + ", ".join(f"{x:.4f}" for x in final["u_d"]) + " m/s")
        for ph in summary.get("phases", []):
            print(f"  formation phase {ph['t_start']:g}-{ph['t_end']:g} s: error {ph['formation_error_abs_max']:.2e} m")
        print(f"results: {results.path}, {args.out / 'summary.json'}")
        if args.plot:
            from .plots import plot_run

            for path in plot_run(results, scenario, args.out):
                print(f"figure: {path}")
        return 0
    return _error(f"unknown command {args.command}")  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
