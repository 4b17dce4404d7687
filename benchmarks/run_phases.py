"""Where the wall time of one ``auvsync.run`` goes: its phases, from cProfile's cumulative times.

``phases(scenario, **run_kwargs)`` runs once under cProfile and returns the seconds of each phase, each
measured as the cumulative time of the functions that own it (so what they call is included):

* ``pre-flight``: :func:`auvsync_orchestrator.scenario.preflight.analyse`;
* ``instantiate``: the FMUs loaded (``Execution.__init__``: unzipped, libraries opened), instantiated,
  initialised, and the master's calls prepared (``CoSimulation._prepare``);
* ``stepping``: the stepping loop (``take_steps``) less the recording within it;
* ``recording``: rows handed to the sinks (``Tee.write_block``/``write``: the results file's batches and
  the rows the summary keeps) and the last batch written at the end (``ResultWriter.close``);
* ``reading``: the results read back for the summary (``RunView.__init__`` and its column reads);
* ``summary``: :func:`auvsync_orchestrator.results.summary.summarise` less its reading, and ``write_summary``;
* ``other``: the rest (the scenario, the FMU paths, the run folder claimed, imports on first use).

The profiler slows Python calls down: these are shares for finding what grows, not timings to quote;
a benchmark times its runs without it.  Used by ``c_speed.py``.
"""

from __future__ import annotations

import cProfile
import pstats

import auvsync
from auvsync_orchestrator.cosim.algorithms.base import Algorithm
from auvsync_orchestrator.cosim.execution import Execution
from auvsync_orchestrator.cosim.master import CoSimulation
from auvsync_orchestrator.results import summary
from auvsync_orchestrator.results.store import ResultWriter, RunView, Tee
from auvsync_orchestrator.scenario import preflight

PHASES = ("pre-flight", "instantiate", "stepping", "recording", "reading", "summary", "other")


def _key(function):
    code = function.__code__
    return code.co_filename, code.co_firstlineno, code.co_name


def phases(scenario, **run_kwargs) -> tuple[dict, object]:
    """({phase: seconds} of one ``auvsync.run(scenario, **run_kwargs)``, with ``total``; and the run)."""
    profile = cProfile.Profile()
    profile.enable()
    try:
        run = auvsync.run(scenario, **run_kwargs)
    finally:
        profile.disable()
    stats = pstats.Stats(profile).stats  # {(file, line, name): (calls, primitive calls, own time, cumulative time, callers)}

    def cum(*functions) -> float:
        return sum(stats[_key(f)][3] for f in functions if _key(f) in stats)

    out = {
        "total": cum(auvsync.run),
        "pre-flight": cum(preflight.analyse),
        "instantiate": cum(Execution.__init__, Execution.instantiate, CoSimulation._prepare),
        "recording": cum(Tee.write_block, Tee.write, ResultWriter.close),
        "reading": cum(RunView.__init__, RunView._load),
    }
    out["stepping"] = cum(Algorithm.take_steps) - cum(Tee.write_block, Tee.write)
    out["summary"] = cum(summary.summarise, summary.write_summary) - cum(RunView._load)
    out["other"] = out["total"] - sum(out[p] for p in PHASES if p != "other")
    return out, run


def main(argv=None) -> None:
    """``python benchmarks/run_phases.py [SCENARIO] [--impl c] [--stop-time T]``: the phases of one run, printed."""
    import argparse
    import tempfile

    parser = argparse.ArgumentParser(description="Where the wall time of one auvsync run goes (cProfile's cumulative times; "
                                                 "shares for finding what grows, not timings to quote).")
    parser.add_argument("scenario", nargs="?", default="case1", help="a built-in scenario or a scenario file (default case1)")
    parser.add_argument("--impl", choices=("python", "c"), default="c", help="the FMUs' implementation (default c)")
    parser.add_argument("--stop-time", type=float, default=30.0, help="the run's horizon [s] (default 30)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="auvsync-phases-") as work:
        seconds, run = phases(args.scenario, stop_time=args.stop_time, impl=args.impl, out=f"{work}/run")
        print(f"{args.scenario}, {args.impl} FMUs, {args.stop_time:g} s: {run.summary['steps']} steps")
        for name in ("total", *PHASES):
            print(f"{name:>12s} {seconds[name]:8.3f} s")


if __name__ == "__main__":
    main()
