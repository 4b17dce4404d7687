"""Typical wall time of each built-in scenario (not a test): writes the file ``auvsync scenarios`` reads.

    python benchmarks/scenario_times.py [NAME ...] [--repeat N] [--out FILE]

Runs every built-in scenario (or the NAMEs given) as a user would, ``auvsync run NAME --quiet
--no-results-file`` (the co-simulation, the scenario's own stop time, step and master), in a fresh
process each time, and measures the whole command from its start to its exit: the interpreter
starting, the pre-flight analysis, the FMUs loaded and the run.  The FMUs a scenario needs are built
first, outside the timing.  With ``--repeat N`` each scenario runs N times and the median is kept.

The times are written to ``orchestrator/scenario/wall_times.toml`` (or ``--out``), with a comment
naming this command, the date and the machine's CPU count; when NAMEs are given, the other
scenarios' entries of the file are kept.  A run that fails stops the script (exit 1), the file
unchanged.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from common import use_tree  # noqa: E402  (benchmarks/ is on sys.path: this script's folder)

ROOT = Path(__file__).resolve().parent.parent
use_tree(ROOT)

from auvsync_orchestrator.commands import DEFAULT_FMU_DIR  # noqa: E402
from auvsync_orchestrator.fmus.build import build_fmu  # noqa: E402
from auvsync_orchestrator.fmus.system import stale_fmus  # noqa: E402
from auvsync_orchestrator.scenario import builtin_names, load_scenario  # noqa: E402

WALL_TIMES = ROOT / "orchestrator" / "scenario" / "wall_times.toml"


def _command(name: str, out: Path) -> list[str]:
    """``auvsync run NAME`` as a user types it: the auvsync next to this interpreter, else ``python -m auvsync_orchestrator``."""
    auvsync = Path(sys.executable).with_name("auvsync")
    head = [str(auvsync)] if auvsync.is_file() else [sys.executable, "-m", "auvsync_orchestrator"]
    return [*head, "run", name, "--out", str(out), "--quiet", "--no-results-file"]


def measure(name: str, repeat: int) -> float:
    """The median wall time [s] of ``repeat`` runs of the built-in ``name``; RuntimeError when one fails."""
    scenario = load_scenario(name)
    for spec in stale_fmus(DEFAULT_FMU_DIR, len(scenario.vehicles) if scenario.fleet else None):
        build_fmu(spec, DEFAULT_FMU_DIR)
    times = []
    with tempfile.TemporaryDirectory(prefix=f"auvsync-times-{name}-") as tmp:
        for _ in range(repeat):
            start = time.perf_counter()
            done = subprocess.run(_command(name, Path(tmp)), capture_output=True, text=True)
            times.append(time.perf_counter() - start)
            if done.returncode != 0:
                tail = (done.stderr.strip().splitlines() or ["no message"])[-1]
                raise RuntimeError(f"{name}: auvsync run exited {done.returncode}: {tail}")
    return statistics.median(times)


def write(path: Path, times: dict[str, float], argv: list[str]) -> None:
    """The data file: a comment saying how it was made, then ``[wall_time_s]`` with one line per scenario."""
    today = datetime.datetime.now(datetime.timezone.utc).date().isoformat()
    lines = [
        "# Typical wall time [s] of each built-in scenario, as `auvsync scenarios` shows it: the whole command",
        "# `auvsync run NAME --quiet --no-results-file` (cosim, the scenario's own settings), start to exit.",
        f"# Made by `python benchmarks/scenario_times.py{''.join(' ' + a for a in argv)}` on {today},",
        f"# on a machine with {os.cpu_count()} CPUs ({platform.machine()}, Python {platform.python_version()}).",
        "[wall_time_s]",
    ]
    lines += [f"{name} = {times[name]:.1f}" for name in sorted(times)]
    path.write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", metavar="NAME", help="built-in scenarios to measure (default: all)")
    p.add_argument("--repeat", type=int, default=1, metavar="N", help="runs per scenario, the median kept (default %(default)s)")
    p.add_argument("--out", type=Path, default=WALL_TIMES, help="the file to write (default: %(default)s)")
    args = p.parse_args(argv)
    unknown = sorted(set(args.names) - set(builtin_names()))
    if unknown or args.repeat < 1:
        p.error(f"unknown built-in scenario(s) {unknown}" if unknown else f"--repeat must be >= 1, got {args.repeat}")
    times = {}
    if args.names and args.out.is_file():
        times = dict(tomllib.loads(args.out.read_text()).get("wall_time_s", {}))
    for name in args.names or builtin_names():
        try:
            times[name] = measure(name, args.repeat)
        except RuntimeError as err:
            print(f"scenario_times: {err}", file=sys.stderr)
            return 1
        print(f"{name:20s} {times[name]:8.1f} s", flush=True)
    write(args.out, times, sys.argv[1:] if argv is None else list(argv))
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
