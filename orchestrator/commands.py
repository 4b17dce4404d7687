"""The subcommands of ``auvsync`` behind :mod:`auvsync_orchestrator.cli`'s parser: one handler each.

Every handler takes the parsed arguments, prints what the command says
(stdout) and its errors (stderr, ``auvsync: error: ...`` for bad input),
and returns the exit code (see :mod:`auvsync_orchestrator.cli`).  The campaign
group's handlers are :mod:`auvsync_orchestrator.campaign.commands`'.

Rank 6, like :mod:`auvsync_orchestrator.cli`: may import every package of the
orchestrator; it does not import :mod:`auvsync_orchestrator.cli` (the progress bar
is passed in).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .api.options import DEFAULT_FMU_TIMEOUT, FMU_DIR_WHERE, RunOptions, build_missing_fmus, default_fmu_dir

#: the FMU folder of the command line: $AUVSYNC_FMU_DIR, else fmus/ of a source checkout, else the user cache's auvsync/fmus
DEFAULT_FMU_DIR = default_fmu_dir()
__all__ = ["DEFAULT_FMU_DIR", "DEFAULT_FMU_TIMEOUT", "FMU_DIR_WHERE"]  # (--fmu-timeout when not given [s]: auvsync_orchestrator.api.options')


def error(message: str) -> int:
    """Say what is wrong with the input, on stderr, one ``auvsync: error:`` line per line of ``message`` (a scenario's
    errors, one a line); returns 2 (bad input)."""
    for line in str(message).splitlines() or [""]:
        print(f"auvsync: error: {line}", file=sys.stderr)
    return 2


def _os_error(err: OSError) -> str:
    """'<file>: <reason>' of a failed file operation (an output folder that is a file, no permission, disk full)."""
    where = err.filename if err.filename is not None else "a file"
    return f"{where}: {err.strerror or err}"


def _build_missing_fmus(fmu_dir: Path, scenario, fmi: int = 2, impl="python") -> None:
    """Build the FMUs the scenario needs that are missing or out of date, saying so first (it takes seconds)."""
    build_missing_fmus(fmu_dir, scenario, _announce, fmi, impl)


# --- build, validate, check, scenarios, export -------------------------------------------


def build(args) -> int:
    """``auvsync build``: the FMUs into ``--out``, one path per line."""
    from .fmus.build import BuildError, build_all
    from .fmus.interpreter import InterpreterError, shim_python

    bad = [n for n in args.vehicles if n < 2]
    if bad:
        return error(f"--vehicles: a fleet needs at least 2 vehicles, got {bad}")
    if getattr(args, "impl", "python") == "c":
        return _build_c(args)
    if getattr(args, "platform", None):
        return error("--platform: only with --impl c (the Python FMUs' binary is built for this machine)")
    args.fmi = args.fmi or 2
    try:
        recorded = shim_python(args.python)
    except InterpreterError as err:
        return error(str(err))
    try:
        for path in build_all(args.out, args.vehicles, recorded, fmi=args.fmi):
            print(path)
    except BuildError as err:
        print(f"auvsync: {err}", file=sys.stderr)
        return 1
    except OSError as err:
        return error(_os_error(err))
    return 0


def _build_c(args) -> int:
    """``auvsync build --impl c``: the C FMUs into ``--out``/c, one path per line; a missing cross compiler named."""
    from .fmus.build import BuildError
    from .fmus.cfmu.compile import BY_NAME, CompileError
    from .fmus.cfmu.package import build_all as build_all_c

    if args.python is not None:
        return error("--python: the C FMUs start no Python (only with --impl python)")
    try:
        paths, missing = build_all_c(args.out, args.vehicles, (args.fmi,) if args.fmi else (2, 3), args.platform)
    except (BuildError, CompileError) as err:
        print(f"auvsync: {err}", file=sys.stderr)
        return 1
    except OSError as err:
        return error(_os_error(err))
    for path in paths:
        print(path)
    for name in missing:
        p = BY_NAME[name]
        print(f"auvsync: warning: no {name} binaries (no {p.command()}: apt-get install {p.package})", file=sys.stderr)
    return 0


def validate(args) -> int:
    """``auvsync validate``: fmpy's validator on every FMU of a folder; 1 when one has a problem."""
    from .fmus.validate import validate_dir

    if not args.dir.is_dir():
        return error(f"{args.dir} is not a folder")
    report = validate_dir(args.dir)
    if not report:
        return error(f"no .fmu files in {args.dir}")
    bad = 0
    for fmu, problems in report.items():
        print(f"{fmu}: {'no problems' if not problems else f'{len(problems)} problem(s)'}")
        for problem in problems:
            print(f"  - {problem}")
        bad += len(problems)
    return 0 if bad == 0 else 1


def check(args) -> int:
    """``auvsync check``: the scenario is valid, and its pre-flight findings; with ``--strict`` a warning gives 1."""
    from .scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as err:
        return error(str(err))
    from .scenario.preflight import analyse, report_lines

    kind = f"a fleet of {len(scenario.vehicles)} vehicles" if scenario.fleet else f"{len(scenario.vehicles)} vehicle(s) without synchronisation"
    print(f"{scenario.source}: valid; {kind}, {scenario.experiment.stop_time:g} s in steps of {scenario.experiment.step_size:g} s")
    findings = analyse(scenario)
    print("\n".join(report_lines(findings)))
    return 1 if args.strict and any(f.severity == "warning" for f in findings) else 0


#: the width of ``auvsync scenarios``' table [characters]
TABLE_WIDTH = 100


def scenarios(args) -> int:
    """``auvsync scenarios``: the table of the built-in scenarios; with ``--show NAME`` that one's TOML text, exactly."""
    from .scenario import ScenarioError, builtin_text

    if args.show is None:
        print("\n".join(scenario_table()))
        return 0
    try:
        text = builtin_text(args.show)
    except ScenarioError as err:
        return error(f"scenarios --show: {err}")
    sys.stdout.write(text)
    return 0


def scenario_table(width: int = TABLE_WIDTH) -> list[str]:
    """The lines of ``auvsync scenarios``: per built-in, its name, vehicles, simulated and wall time [s], description (wrapped)."""
    import textwrap

    from .scenario import builtin_names, builtin_wall_times, load_scenario

    walls = builtin_wall_times()
    names = builtin_names()
    head = ("name", "vehicles", "sim [s]", "wall [s]")
    w_name = max(len(head[0]), *map(len, names))
    columns = f"{{:<{w_name}}}  {{:>{len(head[1])}}}  {{:>{len(head[2])}}}  {{:>{len(head[3])}}}  "
    indent = len(columns.format(*head))
    lines = [columns.format(*head) + "description"]
    for name in names:
        scenario = load_scenario(name)
        wall = f"{walls[name]:.1f}" if name in walls else "-"
        text = textwrap.wrap(scenario.description, width - indent, break_on_hyphens=False) or [""]
        lines.append(columns.format(name, len(scenario.vehicles), f"{scenario.experiment.stop_time:g}", wall) + text[0])
        lines += [" " * indent + more for more in text[1:]]
    legend = ("sim: the simulated time (experiment.stop_time).  wall: the typical wall time of `auvsync run NAME --quiet "
              "--no-results-file`, measured by benchmarks/scenario_times.py into orchestrator/scenario/wall_times.toml, "
              "which names the machine (-: not measured).  `auvsync scenarios --show NAME` prints a scenario's TOML.")
    return lines + [""] + textwrap.wrap(legend, width, break_on_hyphens=False)


def schema(args) -> int:
    """``auvsync schema``: the JSON Schema (draft 2020-12) of a scenario file, to standard output or ``--out``."""
    import json

    from .common.atomic import write_text_atomic
    from .scenario import json_schema

    text = json.dumps(json_schema(), indent=2) + "\n"
    try:
        write_text_atomic(args.out, text) if args.out is not None else sys.stdout.write(text)
    except OSError as err:
        return error(_os_error(err))
    return 0


def export(args) -> int:
    """``auvsync export-ssp`` and ``export-osp``: the scenario's wired system for other tools (FMUs built when missing)."""
    from .fmus.export import ExportError, check_exportable, export_osp, export_ssp

    write = export_ssp if args.command == "export-ssp" else export_osp
    return export_with(args, lambda scenario: check_exportable(scenario, args.fmi), args.fmi,
                       lambda scenario: write(scenario, args.out, args.fmus, args.fmi, args.impl), ExportError)


def export_with(args, refusal, fmi: int, write, errors) -> int:
    """An export of ``args.scenario``: ``refusal(scenario)`` (a reason, or None) before any FMU is built, the missing
    FMUs of version ``fmi`` built into ``args.fmus``, then ``write(scenario)``; prints the path written.

    ``errors``: the exception type(s) of bad input the exporter raises (exit 2, as a refusal and an unknown scenario).
    ``args.impl``: the FMUs' implementation (python, c or role=impl,...), checked before anything is loaded.
    """
    from .fmus.build import BuildError
    from .fmus.impl import parse_impl
    from .scenario import ScenarioError, load_scenario

    try:
        args.impl = parse_impl(args.impl)
    except ValueError as err:
        return error(f"--impl: {err}")
    try:
        scenario = load_scenario(args.scenario)
        why = refusal(scenario)
        if why is not None:
            return error(why)
        _build_missing_fmus(args.fmus, scenario, fmi, args.impl)
        path = write(scenario)
    except (ScenarioError, errors) as err:
        return error(str(err))
    except BuildError as err:
        print(f"auvsync: {err}", file=sys.stderr)
        return 1
    except OSError as err:
        return error(_os_error(err))
    print(path)
    return 0


# --- run ---------------------------------------------------------------------------------


def _run_options(args) -> RunOptions:
    """The settings of ``auvsync run`` for :mod:`auvsync_orchestrator.api` (None: an option not given)."""
    return RunOptions(args.engine, args.master, args.stop_time, args.step, args.jobs, args.output_interval, args.format,
                      args.fmu_timeout, args.fmus, not _no_results(args), args.fmi, args.impl)


def _no_results(args) -> bool:
    """``--no-results-file``, or its deprecated spelling ``--no-results-csv``."""
    return args.no_results_csv or args.no_results_csv_old


def run(args, progress_bar) -> int:
    """``auvsync run``: check the options, load the scenario, print its pre-flight findings, run it, say what came out.

    The checks and the run are :mod:`auvsync_orchestrator.api`'s (:func:`~auvsync_orchestrator.api.runs.prepare`,
    :func:`~auvsync_orchestrator.api.runs.execute`), as for ``auvsync.run``; this prints between them.
    ``progress_bar(quiet)``: the progress bar of a run, or None.
    """
    from .api.options import RunOptionError
    from .api.runs import prepare
    from .scenario import ScenarioError
    from .scenario.preflight import report_lines

    try:
        prepared = prepare(args.scenario, _run_options(args), args.out, cli=True, fmus_default=DEFAULT_FMU_DIR, plot=args.plot,
                           animate=args.animate)
    except (RunOptionError, ScenarioError) as err:
        return error(str(err))
    if args.no_results_csv_old:
        print("auvsync: warning: --no-results-csv is deprecated, use --no-results-file (it writes neither results.parquet/ "
              "nor results.csv)", file=sys.stderr)
    print("\n".join(report_lines(prepared.findings)), flush=True)
    ran = _run_scenario(args, prepared, progress_bar(args.quiet))
    if isinstance(ran, int):
        return ran
    _print_outcome(args, prepared.scenario, ran.summary, prepared.findings, ran._view)
    if args.plot:
        _plot(args, prepared.scenario, ran, progress_bar)
    return _animate(args, prepared.scenario, ran._view) if args.animate else 0


def _close(bar) -> None:
    if bar is not None:
        bar.close()


def _announce(message: str) -> None:
    print(f"auvsync: {message}", file=sys.stderr, flush=True)


def _run_scenario(args, prepared, bar):
    """The run (FMUs built first when missing): its :class:`auvsync_orchestrator.api.Run`, or the exit code of a run that did not end."""
    from .api.callbacks import ProgressCallbackError
    from .api.runs import execute
    from .common.errors import RunInterrupted
    from .cosim.master import CoSimulationError, SystemError_
    from .fmus.build import BuildError

    try:
        ran = execute(prepared, progress=bar, announce=_announce)
    except ProgressCallbackError as err:  # (the bar failed: the run is complete all the same)
        _close(bar)
        print(f"auvsync: warning: {err}", file=sys.stderr)
        return err.run
    except (SystemError_, ValueError) as err:
        return error(str(err))
    except CoSimulationError as err:
        return _stopped(err, "failed", f"run failed: {err}", 1, args, bar)
    except BuildError as err:
        _close(bar)
        print(f"auvsync: {err}", file=sys.stderr)
        return 1
    except OSError as err:  # writing the results or building an FMU (disk full, permissions)
        _close(bar)
        print(f"auvsync: run failed: {_os_error(err)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # before the run took over the signals (building, loading FMUs)
        _close(bar)
        print("auvsync: interrupted (SIGINT) before the run started; no results written", file=sys.stderr)
        return 130
    except RunInterrupted as err:
        return _stopped(err, "interrupted", f"run {err}", err.exit_code, args, bar)
    _close(bar)
    return ran


def _stopped(err, status: str, headline: str, code: int, args, bar) -> int:
    """Say how a run ended early and what it kept (the rows written, summary.json); returns the exit code."""
    _close(bar)
    print(f"auvsync: {headline}", file=sys.stderr)
    if err.partial is not None and len(err.partial.time) and not _no_results(args):
        from .results.store import results_path

        print(f"auvsync: results up to t = {err.partial.time[-1]:g} s written to {results_path(args.out)}", file=sys.stderr)
    print(f"auvsync: summary (status: {status}) written to {args.out / 'summary.json'}", file=sys.stderr)
    return code


def _print_outcome(args, scenario, summary: dict, findings, results) -> None:
    """What a run that ended says: its final errors, the fleet's synchronisation, network and separation, warnings, files."""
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
    print(f"results: {'' if _no_results(args) else str(results.path) + ', '}{args.out / 'summary.json'}")


def _plot(args, scenario, ran, progress_bar) -> None:
    """``run --plot``: the figures (:meth:`auvsync_orchestrator.api.Run.plot`), with (over an acoustic network) one more run of the fleet over an ideal network."""
    from .common.errors import RunInterrupted
    from .cosim.master import CoSimulationError
    from .scenario import is_networked

    ideal = False
    if is_networked(scenario):
        if not args.quiet:
            print("auvsync: network_sync.png: the same fleet over an ideal network, for comparison (one more run)", file=sys.stderr)
        bar = progress_bar(args.quiet)
        try:
            ideal = ran.ideal_network(progress=bar)
        except (CoSimulationError, RunInterrupted) as err:
            print(f"auvsync: warning: network_sync.png without the ideal network: its run stopped ({err})", file=sys.stderr)
        finally:
            _close(bar)
    for path in ran.plot(ideal=ideal):
        print(f"figure: {path}")


def _animate(args, scenario, results) -> int:
    """``run --animate``: fleet.gif (and fleet.mp4 when ffmpeg is found) of the run, into ``--out``; 1 when it cannot be written."""
    from .results.figures.animate import animate_run

    problems = []
    try:
        written = animate_run(results, scenario, args.out, problems=problems)
    except OSError as err:
        print(f"auvsync: animation failed: {_os_error(err)} (the results and summary.json are written)", file=sys.stderr)
        return 1
    for path in written:
        print(f"animation: {path}")
    for problem in problems:
        print(f"auvsync: warning: {problem}", file=sys.stderr)
    return 0
