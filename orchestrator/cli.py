"""Command-line interface: parses arguments and delegates.

    auvsync build [--out DIR] [--vehicles N ...] [--python PATH|none]
    auvsync validate [DIR]
    auvsync run SCENARIO [--out DIR] [--stop-time T] [--step H]
                [--master gauss-seidel|jacobi] [--engine cosim|reference]
                [--plot] [--quiet] [--no-results-csv] [--fmu-timeout S]
                [--output-interval T] [--format parquet|csv] [--jobs N]
    auvsync check SCENARIO [--strict]
    auvsync scenarios
    auvsync export-ssp SCENARIO OUT.ssp
    auvsync export-osp SCENARIO DIR
    auvsync campaign run SPEC.toml [--out DIR] [--workers N] [--scheduler ADDRESS] [--fresh]
                [--dashboard-address HOST:PORT | --no-dashboard] [--tls-ca-file CA --tls-cert CERT [--tls-key KEY]]
    auvsync campaign status DIR
    auvsync campaign report DIR

Exit codes: 0 success, 1 a run or a validation found problems, 2 bad input
(unknown scenario, invalid field, bad option), 130 / 143 a run stopped by
SIGINT (Ctrl-C) / SIGTERM (results so far written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_FMU_DIR = Path(__file__).resolve().parent.parent / "fmus"
#: --fmu-timeout when not given [s]
DEFAULT_FMU_TIMEOUT = 600.0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auvsync", description="FMI co-simulation of synchronised AUV path following")
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="build the FMUs")
    b.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR, help="output folder (default: fmus/ of the repository)")
    b.add_argument("--vehicles", type=int, nargs="*", default=[], metavar="N",
                   help="also build the synchronisation FMU for fleets of N vehicles (N >= 2)")
    b.add_argument("--python", default=None, metavar="PATH|none",
                   help="the python3 that non-Python hosts start for the FMUs, recorded in each FMU's .shim.cfg "
                        "(default: this interpreter, its venv included; none: record no interpreter)")

    v = sub.add_parser("validate", help="validate built FMUs with fmpy's validator")
    v.add_argument("dir", nargs="?", type=Path, default=DEFAULT_FMU_DIR, help="folder of .fmu files")

    r = sub.add_parser("run", help="run a built-in scenario (by name) or a TOML scenario file")
    r.add_argument("scenario")
    r.add_argument("--out", type=Path, default=Path("out"), help="folder for the results and summary.json (default: out/)")
    r.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time [s]")
    r.add_argument("--step", type=float, default=None, help="override the communication step [s]")
    r.add_argument("--master", choices=("gauss-seidel", "jacobi"), default=None, help="co-simulation master (cosim only; default: the scenario's)")
    r.add_argument("--engine", choices=("cosim", "reference"), default="cosim")
    r.add_argument("--fmus", type=Path, default=None, help="folder of built FMUs, built when missing (cosim only; default: fmus/ of the repository)")
    r.add_argument("--output-interval", type=float, default=None, metavar="T",
                   help="record every T seconds of simulated time, a multiple of the step (default: every step)")
    r.add_argument("--format", choices=("parquet", "csv"), default=None,
                   help="results file: results.parquet/ (default) or results.csv; load either with orchestrator.results.load_results")
    r.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="co-simulate a fleet in N processes (cosim, gauss-seidel; the same results; default 1)")
    r.add_argument("--plot", action="store_true", help="also write PNG figures into the output folder")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--no-results-csv", action="store_true", help="write only summary.json (no results file)")
    r.add_argument("--fmu-timeout", type=float, default=None, metavar="S",
                   help=f"end the run when one FMU call takes longer than S seconds (cosim only; default {DEFAULT_FMU_TIMEOUT:g}; 0: no watchdog)")

    c = sub.add_parser("check", help="validate a scenario (built-in name or TOML file) and print its pre-flight findings")
    c.add_argument("scenario")
    c.add_argument("--strict", action="store_true", help="exit 1 when the pre-flight analysis finds a warning")

    sub.add_parser("scenarios", help="list the built-in scenarios")
    sc = sub.add_parser("schema", help="print the JSON Schema (draft 2020-12) of a scenario file, for editors")
    sc.add_argument("--out", type=Path, help="write it to this file instead")

    e = sub.add_parser("export-ssp", help="write an SSP 1.0 archive of a scenario's wired system")
    e.add_argument("scenario")
    e.add_argument("out", type=Path, help="the .ssp file to write")
    e.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR, help="folder of built FMUs (built when missing)")

    o = sub.add_parser("export-osp", help="write the FMUs and an OspSystemStructure.xml (libcosim) into a folder")
    o.add_argument("scenario")
    o.add_argument("out", type=Path, help="the folder to write")
    o.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR, help="folder of built FMUs (built when missing)")

    from .campaign.commands import add_parser as add_campaign_parser

    add_campaign_parser(sub, DEFAULT_FMU_DIR)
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


def _progress_bar(quiet: bool):
    """The run's progress bar on stderr; none with --quiet or when stderr is not a terminal (a log gets no \\r frames)."""
    if quiet or not sys.stderr.isatty():
        return None
    return ProgressBar(sys.stderr)


def _build_missing_fmus(fmu_dir: Path, scenario) -> None:
    """Build the FMUs the scenario needs that are missing or out of date, saying so first (it takes seconds)."""
    from .fmus.build import build_fmu
    from .fmus.system import stale_fmus

    for spec in stale_fmus(fmu_dir, len(scenario.vehicles) if scenario.fleet else None):
        print(f"auvsync: building {spec.model_identifier}.fmu into {fmu_dir} (missing or built from other sources) ...",
              file=sys.stderr, flush=True)
        build_fmu(spec, fmu_dir)


def _os_error(err: OSError) -> str:
    """'<file>: <reason>' of a failed file operation (an output folder that is a file, no permission, disk full)."""
    where = err.filename if err.filename is not None else "a file"
    return f"{where}: {err.strerror or err}"


def _error(message: str) -> int:
    print(f"auvsync: error: {message}", file=sys.stderr)
    return 2


def _stopped(err, status: str, headline: str, code: int, args, bar) -> int:
    """Say how a run ended early and what it kept (the rows written, summary.json); returns the exit code."""
    if bar is not None:
        bar.close()
    print(f"auvsync: {headline}", file=sys.stderr)
    if err.partial is not None and len(err.partial.time) and not args.no_results_csv:
        from .results.store import results_path

        print(f"auvsync: results up to t = {err.partial.time[-1]:g} s written to {results_path(args.out)}", file=sys.stderr)
    print(f"auvsync: summary (status: {status}) written to {args.out / 'summary.json'}", file=sys.stderr)
    return code


def refused_run_options(args) -> str | None:
    """Why the options given to ``auvsync run`` cannot all be honoured (None when they can): one line naming the option.

    The rule: an option is honoured or refused, never ignored.  ``args`` holds
    None for an option that was not given.
    """
    if args.engine == "reference":
        why = "the reference engine integrates the closed loop as one ODE in this process, without FMUs"
        for flag, given in (("--master", args.master is not None), ("--jobs", args.jobs is not None and args.jobs != 1),
                            ("--fmu-timeout", args.fmu_timeout is not None), ("--fmus", args.fmus is not None)):
            if given:
                return f"{flag} is for --engine cosim: {why}"
    if args.jobs is not None and args.jobs != 1 and (args.master or "gauss-seidel") != "gauss-seidel":
        return f"--jobs runs the gauss-seidel master only, not --master {args.master}"
    if args.no_results_csv and args.format is not None:  # (--plot draws the recorded rows, kept in memory)
        return "--format needs the results file, which --no-results-csv leaves out"
    return None


def main(argv=None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)

    if args.command == "build":
        from .fmus.build import BuildError, build_all, shim_python

        bad = [n for n in args.vehicles if n < 2]
        if bad:
            return _error(f"--vehicles: a fleet needs at least 2 vehicles, got {bad}")
        try:
            recorded = shim_python(args.python)
        except BuildError as err:
            return _error(str(err))
        try:
            for path in build_all(args.out, args.vehicles, recorded):
                print(path)
        except BuildError as err:
            print(f"auvsync: {err}", file=sys.stderr)
            return 1
        except OSError as err:
            return _error(_os_error(err))
        return 0

    if args.command == "validate":
        from .fmus.validate import validate_dir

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

    if args.command == "campaign":
        from .campaign.commands import main as campaign_main

        return campaign_main(args)

    if args.command == "check":
        from .scenario import ScenarioError, load_scenario

        try:
            scenario = load_scenario(args.scenario)
        except ScenarioError as err:
            return _error(str(err))
        from .scenario.preflight import analyse, report_lines

        kind = f"a fleet of {len(scenario.vehicles)} vehicles" if scenario.fleet else f"{len(scenario.vehicles)} vehicle(s) without synchronisation"
        print(f"{scenario.source}: valid; {kind}, {scenario.experiment.stop_time:g} s in steps of {scenario.experiment.step_size:g} s")
        findings = analyse(scenario)
        print("\n".join(report_lines(findings)))
        return 1 if args.strict and any(f.severity == "warning" for f in findings) else 0

    if args.command == "scenarios":
        from .scenario import builtin_names, load_scenario

        for name in builtin_names():
            print(f"{name}: {load_scenario(name).description}")
        return 0

    if args.command == "schema":
        import json

        from .common.atomic import write_text_atomic
        from .scenario import json_schema

        text = json.dumps(json_schema(), indent=2) + "\n"
        try:
            write_text_atomic(args.out, text) if args.out is not None else sys.stdout.write(text)
        except OSError as err:
            return _error(_os_error(err))
        return 0

    if args.command in ("export-ssp", "export-osp"):
        from .fmus.build import BuildError
        from .fmus.export import ExportError, export_osp, export_ssp
        from .scenario import ScenarioError, load_scenario

        try:
            scenario = load_scenario(args.scenario)
            _build_missing_fmus(args.fmus, scenario)
            path = (export_ssp if args.command == "export-ssp" else export_osp)(scenario, args.out, args.fmus)
        except (ScenarioError, ExportError) as err:
            return _error(str(err))
        except BuildError as err:
            print(f"auvsync: {err}", file=sys.stderr)
            return 1
        except OSError as err:
            return _error(_os_error(err))
        print(path)
        return 0

    if args.command == "run":
        from .common.errors import RunInterrupted
        from .cosim.master import CoSimulationError, SystemError_
        from .fmus.build import BuildError
        from .run import RunSettings, run_scenario
        from .scenario import ScenarioError, load_scenario

        for flag, value in (("--stop-time", args.stop_time), ("--step", args.step), ("--output-interval", args.output_interval)):
            if value is not None and not (value > 0 and value < float("inf")):
                return _error(f"{flag} must be a positive finite number, got {value}")
        if args.fmu_timeout is not None and not (args.fmu_timeout >= 0 and args.fmu_timeout < float("inf")):
            return _error(f"--fmu-timeout must be a finite number of seconds >= 0 (0: no watchdog), got {args.fmu_timeout}")
        refused = refused_run_options(args)
        if refused:
            return _error(refused)
        fmu_timeout = DEFAULT_FMU_TIMEOUT if args.fmu_timeout is None else args.fmu_timeout
        args.fmus = DEFAULT_FMU_DIR if args.fmus is None else args.fmus
        try:
            scenario = load_scenario(args.scenario)
        except ScenarioError as err:
            return _error(str(err))
        for flag, folder in (("--out", args.out), ("--fmus", args.fmus)):
            if folder.exists() and not folder.is_dir():
                return _error(f"{flag} {folder}: not a folder")
        try:  # before the run, so that its results have somewhere to go
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            return _error(f"--out {args.out}: the folder cannot be created ({err.strerror or err})")
        settings = RunSettings(args.engine, args.master, args.stop_time, args.step,
                               fmu_timeout=(fmu_timeout or None) if args.engine == "cosim" else None,
                               output_interval=args.output_interval, format=args.format or "parquet", jobs=1 if args.jobs is None else args.jobs)
        from .scenario.preflight import analyse, report_lines

        findings = analyse(scenario, args.stop_time)
        print("\n".join(report_lines(findings)), flush=True)
        bar = _progress_bar(args.quiet)
        try:
            if args.engine == "cosim":
                _build_missing_fmus(args.fmus, scenario)
            results, summary = run_scenario(scenario, settings, args.out, args.fmus, progress=bar, results_csv=not args.no_results_csv,
                                            preflight=findings)
        except (SystemError_, ValueError) as err:
            return _error(str(err))
        except CoSimulationError as err:
            return _stopped(err, "failed", f"run failed: {err}", 1, args, bar)
        except BuildError as err:
            if bar is not None:
                bar.close()
            print(f"auvsync: {err}", file=sys.stderr)
            return 1
        except OSError as err:  # writing the results or building an FMU (disk full, permissions)
            if bar is not None:
                bar.close()
            print(f"auvsync: run failed: {_os_error(err)}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:  # before the run took over the signals (building, loading FMUs)
            if bar is not None:
                bar.close()
            print("auvsync: interrupted (SIGINT) before the run started; no results written", file=sys.stderr)
            return 130
        except RunInterrupted as err:
            return _stopped(err, "interrupted", f"run {err}", err.exit_code, args, bar)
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
        if "consensus" in summary:
            c = summary["consensus"]
            print(f"graph: lambda_2 {c['lambda_2']:.3g}, lambda_max {c['lambda_max']:.3g}; linearised gain k {c['gain']:.3g} 1/s; "
                  f"linear-consensus bounds: delay tau* = {c['delay_max_s']:.3g} s, sampling T* = {c['sampling_max_s']:.3g} s")
        if "network" in summary:
            net = summary["network"]
            ratio = "n/a" if net["delivery_ratio"] is None else f"{net['delivery_ratio']:.3f}"
            settled = "not settled" if final["sync_settling_time_s"] is None else f"settled at {final['sync_settling_time_s']:g} s"
            print(f"network ({net['mac']}): {net['transmissions_total']} broadcasts, delivery ratio {ratio}, "
                  f"age of information mean {net['age_mean_s']:.3g} s, max {net['age_max_s']:.3g} s; "
                  f"sync error tail RMS {final['sync_error_rms_tail']:.2e}, {settled}")
        for ph in summary.get("phases", []):
            print(f"  formation phase {ph['t_start']:g}-{ph['t_end']:g} s: error {ph['formation_error_abs_max']:.2e} m")
        if "min_separation_m" in final:
            print(f"closest approach {final['min_separation_m']:.3f} m ({' and '.join(final['min_separation_pair'])}, "
                  f"t = {final['min_separation_time_s']:g} s)")
        for warning in summary.get("warnings", []):
            if not warning.startswith("preflight"):  # those were printed before the run
                print(f"auvsync: warning: {warning}", file=sys.stderr)
        n_pre = sum(f.severity == "warning" for f in findings)
        if n_pre:
            print(f"auvsync: warning: the pre-flight analysis found {n_pre} warning(s) before this run (printed above; "
                  "summary.json: preflight)", file=sys.stderr)
        print(f"results: {'' if args.no_results_csv else str(results.path) + ', '}{args.out / 'summary.json'}")
        if args.plot:
            _plot(args, scenario, settings, results)
        return 0
    return _error(f"unknown command {args.command}")  # pragma: no cover


def _plot(args, scenario, settings, results) -> None:
    """``run --plot``: the figures, with (over an acoustic network) one more run of the fleet over an ideal network."""
    from .common.errors import RunInterrupted
    from .cosim.master import CoSimulationError
    from .results.figures.fleet import plot_run
    from .run import ideal_network_run
    from .scenario import is_networked

    ideal = None
    if is_networked(scenario):
        if not args.quiet:
            print("auvsync: network_sync.png: the same fleet over an ideal network, for comparison (one more run)", file=sys.stderr)
        bar = _progress_bar(args.quiet)
        try:
            ideal = ideal_network_run(scenario, settings, args.fmus, progress=bar)
        except (CoSimulationError, RunInterrupted) as err:
            print(f"auvsync: warning: network_sync.png without the ideal network: its run stopped ({err})", file=sys.stderr)
        finally:
            if bar is not None:
                bar.close()
    for path in plot_run(results, scenario, args.out, ideal=ideal):
        print(f"figure: {path}")


def entry() -> None:
    """The ``auvsync`` command: :func:`main`, then leave without the interpreter's teardown.

    pythonfmu 0.7.0 does not survive that teardown reliably once its FMUs ran
    in this process: "corrupted double-linked list" (SIGABRT) or a
    segmentation fault in the final garbage collection, after every result
    was written (2 of 30 case1 runs here).  Everything the command writes is
    closed by the time :func:`main` returns, so the process ends there with
    its exit code, once the run's extracted FMUs are removed
    (:func:`orchestrator.tempdirs.leave`).
    """
    from .common.tempdirs import leave

    leave(main())


if __name__ == "__main__":  # pragma: no cover
    entry()
