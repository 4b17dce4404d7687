"""Command-line interface: parses arguments and delegates.

    auvsync build [--out DIR]
    auvsync validate [DIR]
    auvsync run SCENARIO [--out DIR] [--stop-time T] [--step H]
                [--master gauss-seidel|jacobi] [--engine cosim|reference]
    auvsync scenarios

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

    v = sub.add_parser("validate", help="validate built FMUs with fmpy's validator")
    v.add_argument("dir", nargs="?", type=Path, default=DEFAULT_FMU_DIR, help="folder of .fmu files")

    r = sub.add_parser("run", help="run a built-in scenario (by name) or a TOML scenario file")
    r.add_argument("scenario")
    r.add_argument("--out", type=Path, default=Path("out"), help="folder for results.csv and summary.json (default: out/)")
    r.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time [s]")
    r.add_argument("--step", type=float, default=None, help="override the communication step [s]")
    r.add_argument("--master", choices=("gauss-seidel", "jacobi"), default=None)
    r.add_argument("--engine", choices=("cosim", "reference"), default="cosim")
    r.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR, help="folder of built FMUs (built when missing)")

    sub.add_parser("scenarios", help="list the built-in scenarios")
    return p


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

        try:
            for path in build_all(args.out):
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

    if args.command == "run":
        from .master import CoSimulationError, SystemError_
        from .run import RunSettings, run_scenario
        from .scenario import ScenarioError, load_scenario

        for flag, value in (("--stop-time", args.stop_time), ("--step", args.step)):
            if value is not None and not (value > 0 and value < float("inf")):
                return _error(f"{flag} must be a positive finite number, got {value}")
        try:
            scenario = load_scenario(args.scenario)
        except ScenarioError as err:
            return _error(str(err))
        settings = RunSettings(args.engine, args.master, args.stop_time, args.step)
        try:
            _, summary = run_scenario(scenario, settings, args.out, args.fmus)
        except (SystemError_, ValueError) as err:
            return _error(str(err))
        except CoSimulationError as err:
            print(f"auvsync: run failed: {err}", file=sys.stderr)
            if err.partial is not None:
                print(f"auvsync: results up to t = {err.partial.time[-1]:g} s written to {args.out / 'results.csv'}", file=sys.stderr)
            return 1
        final = summary["final"]
        print(
            f"{scenario.name} [{summary['engine']}"
            + (f", {summary['master']}" if summary["master"] else "")
            + f"]: t = {summary['stop_time']:g} s, wall {summary['wall_time_s']:.2f} s; "
            f"final |y_e| {final['cross_track_abs_max']:.2e} m, |s_e| {final['along_track_abs_max']:.2e} m, "
            f"|psi_e| {final['heading_error_abs_max']:.2e} rad; u = {', '.join(f'{x:.4f}' for x in final['u'])} m/s"
        )
        print(f"results: {args.out / 'results.csv'}, {args.out / 'summary.json'}")
        return 0
    return _error(f"unknown command {args.command}")  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
