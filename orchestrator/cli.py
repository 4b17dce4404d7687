"""Command-line interface: parses arguments and delegates to one handler per subcommand.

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

A subcommand is its entry in :func:`_parser` and its handler in
:data:`HANDLERS` (parsed arguments -> exit code); the handlers are
:mod:`orchestrator.commands`' and, for ``campaign``,
:mod:`orchestrator.campaign.commands`'.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import commands
from .commands import DEFAULT_FMU_DIR, DEFAULT_FMU_TIMEOUT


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
    "run": _run,
}


def main(argv=None) -> int:
    """``auvsync`` with the arguments ``argv`` (default: the command line's); returns the exit code."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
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
    (:func:`orchestrator.common.tempdirs.leave`).
    """
    from .common.tempdirs import leave

    leave(main())


if __name__ == "__main__":  # pragma: no cover
    entry()
