"""Command-line interface: parses arguments and delegates to one handler per subcommand.

    auvsync [--version] COMMAND ...       (auvsync COMMAND --help: its options, units and defaults)
    auvsync build [--out DIR] [--vehicles N ...] [--python PATH|none] [--impl python|c]
    auvsync validate [DIR]
    auvsync run SCENARIO [--out DIR] [--stop-time T] [--step H]
                [--master gauss-seidel|jacobi] [--engine cosim|reference]
                [--plot] [--animate] [--quiet] [--no-results-file] [--fmu-timeout S]
                [--output-interval T] [--format parquet|csv] [--jobs N]
    auvsync check SCENARIO [--strict]
    auvsync scenarios [--show NAME]
    auvsync schema [--out FILE]
    auvsync export-ssp SCENARIO OUT.ssp [--impl python|c]
    auvsync export-osp SCENARIO DIR [--impl python|c]
    auvsync export-fmu SCENARIO OUT.fmu [--fmi 2|3] [--impl python|c]
    auvsync doctor [FMU ...] [--dir DIR] [--impl python|c]
    auvsync campaign run SPEC.toml [--out DIR] [--workers N] [--scheduler ADDRESS] [--fresh]
                [--dashboard-address HOST:PORT | --no-dashboard] [--tls-ca-file CA --tls-cert CERT [--tls-key KEY]]
    auvsync campaign status DIR
    auvsync campaign report DIR
    auvsync report [RUN_DIR] [--out FILE]
    auvsync help [COMMAND [SUBCOMMAND]]

The exit codes are :data:`EXIT_CODES` (the epilog of ``auvsync --help``).

A subcommand is its entry in :func:`_parser` and its handler in
:data:`HANDLERS` (parsed arguments -> exit code); the handlers are
:mod:`auvsync_orchestrator.commands`' and, for ``campaign``,
:mod:`auvsync_orchestrator.campaign.commands`'.  Every argument has a help text
(tests/test_cli_help.py walks the parser to hold that rule).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from . import PROJECT_VERSION, commands, commands_tools
from .commands import DEFAULT_FMU_DIR, DEFAULT_FMU_TIMEOUT, FMU_DIR_WHERE
from .common.progress import ProgressBar
from .report.command import report as report_command

#: the epilog of ``auvsync --help``: what each exit code of every command means
EXIT_CODES = """\
exit codes:
  0         success
  1         a run failed (an FMU call failed, an output diverged, a call
            outlived --fmu-timeout, the results could not be written); an FMU
            build failed; validate found a problem; check --strict found a
            pre-flight warning; a campaign could not run some of its runs
  2         bad input: an unknown scenario, an invalid field, a bad option, an
            unusable file or folder (one line on stderr names it)
  130, 143  a run stopped by Ctrl-C (SIGINT) / SIGTERM: once it has started,
            its results so far and summary.json are written; a campaign
            stopped by Ctrl-C exits 130 and resumes with the same command
"""

#: the epilog of ``auvsync run --help``
RUN_EXIT_CODES = """\
exit codes (and the "status" of summary.json):
  0         the run reached its stop time ("completed")
  1         the run failed ("failed": an FMU call failed, an output diverged,
            or a call outlived --fmu-timeout; the results up to the last row
            recorded are kept), an FMU could not be built, or the results
            could not be written
  2         bad input: an unknown scenario, an invalid field, a bad or refused
            option, an unusable --out or --fmus (one line on stderr names it);
            nothing is run
  130, 143  stopped by Ctrl-C (SIGINT) / SIGTERM at the end of a step
            ("interrupted"): the results so far and summary.json are written
            (before the run started, while FMUs are built or loaded: 130,
            nothing written)
"""


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs keep their lines; commands' and options' help is aligned past the longest command name.

    (argparse measures the names of subcommands at a smaller indent than it
    prints them, so a long one would put its help on the next line.)
    """

    def __init__(self, prog):
        super().__init__(prog)
        self._action_max_length = 4 + len("export-ssp")


def _command(sub, name: str, help: str, description: str, **kwargs) -> argparse.ArgumentParser:
    """A subcommand with its one-line help (in ``auvsync --help``) and its description (in ``auvsync NAME --help``)."""
    return sub.add_parser(name, help=help, description=description, formatter_class=_Formatter, **kwargs)


def _scenario_argument(p) -> None:
    p.add_argument("scenario", metavar="SCENARIO",
                   help="a built-in scenario's name (auvsync scenarios lists them) or the path of a scenario TOML file")


def _fmus_option(p, default, when: str = "") -> None:
    p.add_argument("--fmus", type=Path, default=default, metavar="DIR",
                   help=f"folder of built FMUs, the missing or stale ones built into it first ({when}default: {FMU_DIR_WHERE})")


def _build_parsers(sub) -> None:
    b = _command(sub, "build", "build the FMUs (vehicle, controller, synchronisation)",
                 "Build the vehicle and controller FMUs, and the synchronisation FMU of each\n"
                 "fleet size given, into a folder; prints one path per line.  (auvsync run\n"
                 "builds what a run needs by itself.)")
    b.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR, metavar="DIR",
                   help=f"folder to write the FMUs into (default: {FMU_DIR_WHERE}: %(default)s)")
    b.add_argument("--vehicles", type=int, nargs="*", default=[], metavar="N",
                   help="also build the synchronisation FMU for fleets of N vehicles, one per N (N >= 2; default: none)")
    b.add_argument("--python", default=None, metavar="PATH|none",
                   help="the python3 that non-Python hosts start for the FMUs, recorded in each FMU's .shim.cfg "
                        "(default: none in the FMUs, and this interpreter, its venv included, written into "
                        "$XDG_CONFIG_HOME/auvsync/fmu-python3.X.cfg, ~/.config/... without it, which hosts on this "
                        "machine read; none: record no interpreter and write no such file)")
    b.add_argument("--fmi", type=int, choices=(2, 3), default=None,
                   help="FMI version of the FMUs: 2 (pythonfmu), or 3 (pythonfmu3, written into the fmi3/ subfolder "
                        "of --out; the sync FMU with array variables) (default: 2; with --impl c both)")
    b.add_argument("--impl", choices=("python", "c"), default="python",
                   help="python: the FMUs of src/ run in a Python interpreter; c: their C99 twin (src/auvsync_c), "
                        "FMUs that need nothing from the host, written into the c/ subfolder of --out "
                        "(c/fmi3/ for FMI 3) with binaries for every platform whose compiler is installed "
                        "(default: %(default)s)")
    b.add_argument("--platform", action="append", default=None, metavar="NAME",
                   choices=("x86_64-linux", "aarch64-linux", "x86_64-windows"),
                   help="with --impl c: a platform whose binary must be built (an error when its compiler is "
                        "missing); repeat for more (default: every platform with a compiler, the others named)")

    v = _command(sub, "validate", "check built FMUs with fmpy's validator",
                 "Check every .fmu file of a folder with fmpy's validator and auvsync's unit\n"
                 "and description checks; exit 1 when one has a problem.")
    v.add_argument("dir", nargs="?", type=Path, default=DEFAULT_FMU_DIR, metavar="DIR",
                   help=f"folder of .fmu files (default: {FMU_DIR_WHERE}: %(default)s)")


def _run_parser(sub) -> None:
    r = _command(sub, "run", "run a scenario (a built-in by name, or a TOML file)",
                 "Run a scenario: print its pre-flight findings, co-simulate it (the FMUs\n"
                 "built first when missing) or integrate it with the reference engine, then\n"
                 "print what came out.  The results and summary.json go into --out, cleared\n"
                 "first of what an earlier run wrote there (and nothing else).",
                 epilog=RUN_EXIT_CODES)
    _scenario_argument(r)
    r.add_argument("--out", type=Path, default=Path("out"), metavar="DIR",
                   help="folder for the results, summary.json and figures, the same one each run (auvsync.run from "
                        "Python keeps every run instead, in runs/<name>-<time>/) (default: %(default)s/)")
    r.add_argument("--stop-time", type=float, default=None, metavar="T",
                   help="simulated time to stop at [s] (default: the scenario's experiment.stop_time)")
    r.add_argument("--step", type=float, default=None, metavar="H",
                   help="communication step size [s] (default: the scenario's experiment.step_size)")
    r.add_argument("--master", choices=("gauss-seidel", "jacobi"), default=None,
                   help="co-simulation master: gauss-seidel resolves the inputs in dependency order (no delay), jacobi "
                        "steps every FMU on the previous outputs (one step of delay); cosim only (default: the scenario's "
                        "experiment.master, gauss-seidel unless it says otherwise)")
    r.add_argument("--engine", choices=("cosim", "reference"), default="cosim",
                   help="cosim: the FMUs run by auvsync's FMI master; reference: the same closed loop as one ODE "
                        "(scipy's DOP853, no FMUs) (default: %(default)s)")
    _fmus_option(r, None, "cosim only; ")
    r.add_argument("--fmi", type=int, choices=(2, 3), default=None,
                   help="FMI version of the FMUs to co-simulate: 2, or 3 (the FMI 3.0 builds in the fmi3/ subfolder of "
                        "--fmus, built there when missing); cosim only (default: 2)")
    r.add_argument("--impl", default=None, metavar="python|c|ROLE=IMPL,...",
                   help="the FMUs' implementation: python, c (their C99 twin, built into the c/ subfolder of --fmus when "
                        "missing), or per role, e.g. vehicle=python,controller=python,sync=c; cosim only (default: python)")
    r.add_argument("--output-interval", type=float, default=None, metavar="T",
                   help="record every T seconds of simulated time [s], a multiple of the step (default: every step)")
    r.add_argument("--format", choices=("parquet", "csv"), default=None,
                   help="results file: results.parquet/ (default) or results.csv; load either with "
                        "auvsync_orchestrator.results.load_results")
    r.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="co-simulate a fleet in N processes, with the same results (cosim, gauss-seidel; default: 1)")
    r.add_argument("--plot", action="store_true", help="also write PNG figures into --out (default: no figures)")
    r.add_argument("--animate", action="store_true",
                   help="also write fleet.gif into --out, the run replayed in 12 s at 20 frames/s whatever its length "
                        "(vehicles, trails, formation lines, packets in flight, current, synchronisation error), and "
                        "fleet.mp4 when an ffmpeg binary is on the PATH (default: no animation)")
    r.add_argument("--quiet", action="store_true",
                   help="no progress bar (default: a bar on stderr when it is a terminal and the run takes over 2 s)")
    r.add_argument("--no-results-file", dest="no_results_csv", action="store_true",
                   help="write no results file (neither results.parquet/ nor results.csv): summary.json, scenario.json "
                        "and, over an acoustic network, network_events.csv only; the rows are kept in memory for --plot "
                        "and --animate (default: the results file too)")
    r.add_argument("--no-results-csv", dest="no_results_csv_old", action="store_true",
                   help="deprecated spelling of --no-results-file (it turns off Parquet too); warns (default: not given)")
    r.add_argument("--fmu-timeout", type=float, default=None, metavar="S",
                   help=f"end the run when one FMU call takes longer than S seconds [s] (cosim only; default: "
                        f"{DEFAULT_FMU_TIMEOUT:g}; 0: no watchdog)")


def _scenario_parsers(sub) -> None:
    c = _command(sub, "check", "validate a scenario and print its pre-flight findings",
                 "Validate a scenario (a built-in name or a TOML file) without running it,\n"
                 "and print what the pre-flight analysis finds: steady speeds, network\n"
                 "feasibility, warnings.")
    _scenario_argument(c)
    c.add_argument("--strict", action="store_true",
                   help="exit 1 when the pre-flight analysis finds a warning (default: warnings exit 0)")

    s = _command(sub, "scenarios", "list the built-in scenarios, or print one's TOML",
                 "List the built-in scenarios: name, vehicles, simulated time, typical wall\n"
                 "time (measured by benchmarks/scenario_times.py) and description.  With\n"
                 "--show, print one's TOML text, the start of a scenario of your own:\n"
                 "  auvsync scenarios --show line > my.toml")
    s.add_argument("--show", default=None, metavar="NAME",
                   help="print the TOML text of the built-in scenario NAME, exactly as shipped (default: list them all)")

    j = _command(sub, "schema", "print the JSON Schema of a scenario file, for editors",
                 "Print the JSON Schema (draft 2020-12) of a scenario file: every table and\n"
                 "key with its type, bounds, default and description, for an editor's\n"
                 "completion and checks.")
    j.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="write it to this file instead (default: standard output)")

    for name, help, what, out_help in (
        ("export-ssp", "write an SSP 1.0 archive of a scenario's wired system",
         "an SSP 1.0 archive (.ssp: the FMUs, their parameters and connections)", "the .ssp file to write"),
        ("export-osp", "write a libcosim system: the FMUs, OspSystemStructure.xml",
         "a folder of the FMUs and an OspSystemStructure.xml, for libcosim", "the folder to write"),
    ):
        e = _command(sub, name, help, f"Write the wired system of a scenario (the FMUs built first when missing)\nas {what}.")
        _scenario_argument(e)
        e.add_argument("out", type=Path, metavar="OUT", help=out_help)
        _fmus_option(e, DEFAULT_FMU_DIR)
        e.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                       help="FMI version of the FMUs it carries: 2, or 3 (those in the fmi3/ subfolder of --fmus; "
                            "not for a fleet, whose FMI 3 sync FMU has array inputs) (default: %(default)s)")
        _impl_option(e, "the FMUs it carries")
    _tools_parsers(sub)


def _impl_option(p, what: str) -> None:
    p.add_argument("--impl", default="python", metavar="python|c|ROLE=IMPL,...",
                   help=f"implementation of {what}: python, c (their C99 twin, which needs nothing of the host; built "
                        "into the c/ subfolder of --fmus when missing), or per role, e.g. sync=c (default: %(default)s)")


def _tools_parsers(sub) -> None:
    """``export-fmu`` and ``doctor`` (handlers in :mod:`auvsync_orchestrator.commands_tools`)."""
    f = _command(sub, "export-fmu", "write the whole fleet as one FMU (a container FMU of the wired system)",
                 "Write the wired system of a scenario (the FMUs built first when missing) as one\n"
                 "Co-Simulation FMU made with fmpy.container_fmu: every FMU inside, the\n"
                 "connections inside, every parameter of every FMU (the scenario's values, else\n"
                 "the FMU's defaults), the fixed step the scenario's step size (a host steps it\n"
                 "by whole multiples of it).  Its master is our gauss-seidel one.  Inputs: each\n"
                 "vehicle's current_x/current_y (and a lone vehicle's u_d), the formation\n"
                 "offsets; outputs: every recorded output, named <instance>.<variable>.\n"
                 "A [[formation]] schedule (offsets changed over time) is refused.")
    _scenario_argument(f)
    f.add_argument("out", type=Path, metavar="OUT.fmu", help="the container FMU to write (a path ending in .fmu)")
    f.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version of the container itself; the FMUs inside stay FMI 2.0 (default: %(default)s)")
    _fmus_option(f, DEFAULT_FMU_DIR)
    _impl_option(f, "the FMUs inside")
    d = _command(sub, "doctor", "check that this machine can run the FMUs inside another tool",
                 "Check what a non-Python FMI tool needs to run the FMUs: which libpython the\n"
                 "loader shim loads (AUVSYNC_FMU_PYTHON, else the interpreter the FMU records,\n"
                 "else the user file auvsync build writes, else the library search path) and\n"
                 "its version, that the FMU's Python modules import\n"
                 "there, that its binary loads and instantiates in a fresh C process, which\n"
                 "platform binaries it carries and what each is; inside a container (ours,\n"
                 "fmpy's, fmu-manipulation-toolbox's) every nested FMU too; with notes per\n"
                 "tool.  Every .fmu file of --dir is reported.  Exit 0 only when every FMU\n"
                 "would load, 1 otherwise; 2 for a path that does not exist.")
    d.add_argument("fmus", nargs="*", type=Path, metavar="FMU",
                   help="FMU files to check (default: every .fmu file of --dir and of its fmi3/ subfolder)")
    d.add_argument("--dir", type=Path, default=DEFAULT_FMU_DIR, metavar="DIR",
                   help=f"folder whose .fmu files are checked when no FMU is named (default: {FMU_DIR_WHERE}: "
                        "%(default)s)")
    d.add_argument("--impl", choices=("python", "c"), default="python",
                   help="with no FMU named: python checks the .fmu files of --dir and --dir/fmi3, c the C FMUs of "
                        "--dir/c and --dir/c/fmi3 (a C FMU is also run under an empty environment, as env -i starts "
                        "it, to prove it needs nothing of the host) (default: %(default)s)")


def _report_parser(sub) -> None:
    r = _command(sub, "report", "write one self-contained HTML page of a run: summary, figures, replay",
                 "Write report.html into a run's folder: summary.json as tables, the figures\n"
                 "(made for the page when the run had no --plot), and a replay of the fleet\n"
                 "with a time slider and a play button, the packets in flight drawn over an\n"
                 "acoustic network.  Everything is inlined: it opens offline from file://.")
    r.add_argument("run_dir", type=Path, nargs="?", default=None, metavar="RUN_DIR",
                   help="the folder of a run (the --out of auvsync run, with its summary.json) (default: the last run's "
                        "folder: the newest of out/, out/*/ and runs/*/ here holding a summary.json)")
    r.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="the HTML file to write (default: RUN_DIR/report.html)")


def make_parser() -> argparse.ArgumentParser:
    """The parser of ``auvsync`` and its commands (what :func:`main` parses with)."""
    return _parser()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="auvsync", formatter_class=_Formatter, epilog=EXIT_CODES,
        description="FMI co-simulation of fleets of underactuated AUVs following paths in\n"
                    "synchronisation: vehicle, controller and consensus FMUs run by an FMI\n"
                    "master, or the same closed loop integrated by a reference engine.\n"
                    "auvsync COMMAND --help: a command's options, units and defaults.")
    p.add_argument("--version", action="version", version=f"auvsync {PROJECT_VERSION}",
                   help="print auvsync's version and exit")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", title="commands")
    _build_parsers(sub)
    _run_parser(sub)
    _scenario_parsers(sub)

    _report_parser(sub)
    h = _command(sub, "help", "print the help of a command (auvsync help run)",
                 "Print the help of COMMAND, as auvsync COMMAND --help does; without one, auvsync's own.")
    h.add_argument("topic", nargs="*", metavar="COMMAND",
                   help="the command, and for a group its subcommand (campaign run) (default: none, auvsync's help)")
    from .campaign.commands import add_parser as add_campaign_parser

    add_campaign_parser(sub, DEFAULT_FMU_DIR, _command)
    return p


def _progress_bar(quiet: bool):
    """The run's progress bar on stderr; none with --quiet or when stderr is not a terminal (a log gets no \\r frames)."""
    if quiet or not sys.stderr.isatty():
        return None
    return ProgressBar(sys.stderr)


def _run(args) -> int:
    """``auvsync run``, its progress bars drawn by :class:`ProgressBar` (looked up here when the run starts)."""
    return commands.run(args, _progress_bar)


def _campaign(args) -> int:
    from .campaign.commands import main as campaign_main

    return campaign_main(args)


#: the handler of each subcommand: its parsed arguments -> the exit code
HANDLERS = {
    "build": commands.build,
    "validate": commands.validate,
    "campaign": _campaign,
    "check": commands.check,
    "scenarios": commands.scenarios,
    "schema": commands.schema,
    "export-ssp": commands.export,
    "export-osp": commands.export,
    "export-fmu": commands_tools.export_fmu,
    "doctor": commands_tools.doctor,
    "run": _run,
    "report": report_command,
}


def _commands(parser) -> list:
    """The names of the subcommands, in ``auvsync --help``'s order."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(sub.choices)


def _unknown_command(parser, argv) -> str | None:
    """What is wrong with the command word of ``argv`` (the first word not an option), with a suggestion; None: nothing."""
    from .scenario.errors import did_you_mean

    word = next((a for a in argv if not a.startswith("-")), None)
    names = _commands(parser)
    if word is None or word in names or any(a in ("-h", "--help", "--version") for a in argv[:argv.index(word)]):
        return None
    hint = did_you_mean(word, names) or f"; the commands: {', '.join(names)}"
    return f"unknown command {word!r}{hint}"


def _help(parser, topic) -> int:
    """``auvsync help [COMMAND]``: the help of COMMAND (2 and a suggestion for an unknown one), or auvsync's."""
    if not topic:
        parser.print_help()
        return 0
    wrong = _unknown_command(parser, topic[:1])
    if wrong:
        return commands.error(f"help: {wrong}")
    try:
        _parser().parse_args([*topic, "--help"])
    except SystemExit as exit_:
        return int(exit_.code or 0)
    return 0  # pragma: no cover


def main(argv=None, parser: argparse.ArgumentParser | None = None) -> int:
    """``auvsync`` with the arguments ``argv`` (default: the command line's); returns the exit code.

    ``parser``: one :func:`make_parser` made before (a process that runs many commands, a campaign's worker,
    makes it once: it costs about 10 ms); default: a new one.
    """
    parser = parser if parser is not None else _parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    wrong = _unknown_command(parser, argv)
    if wrong:
        parser.print_usage(sys.stderr)
        return commands.error(wrong)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    if args.command == "help":
        return _help(parser, args.topic)
    handler = HANDLERS.get(args.command)
    if handler is None:  # pragma: no cover
        return commands.error(f"unknown command {args.command}")
    return handler(args)


def entry() -> None:
    """The ``auvsync`` command: :func:`main`, then leave without the interpreter's teardown.

    pythonfmu 0.7.0 does not survive that teardown reliably once its FMUs ran
    in this process: "corrupted double-linked list" (SIGABRT) or a
    segmentation fault in the final garbage collection, after every result
    was written (2 of 30 case1 runs here).  Everything the command writes is
    closed by the time :func:`main` returns, so the process ends there with
    its exit code, once the run's extracted FMUs are removed
    (:func:`auvsync_orchestrator.common.tempdirs.leave`).

    A reader of standard output that leaves early (``auvsync scenarios | head``)
    ends the command quietly with 141 (128 + SIGPIPE, as a shell reports it).
    """
    from .common.tempdirs import leave

    try:
        code = main()
        sys.stdout.flush()  # here, so that a reader gone is seen whether or not the output filled the buffer
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python flushes stdout
        code = 141
    leave(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
