"""The settings of one run, checked once for the API and the CLI: `RunOptions`, where the FMUs and results go.

``auvsync run`` (`auvsync_orchestrator.commands`) and [`run`][auvsync.run] both
fill a `RunOptions` and call `check_options`; the message of a
refused option names it as the caller spelled it (``--jobs`` on the command
line, ``jobs`` in Python).
"""

from __future__ import annotations

import numbers
import os
import sys
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path

#: the FMU folder of a source checkout (``make fmus`` builds into it): ``fmus/`` beside ``orchestrator/``
CHECKOUT_FMU_DIR = Path(__file__).resolve().parent.parent.parent / "fmus"
#: the environment variable that names the API's FMU folder (see [`default_fmu_dir`][auvsync.default_fmu_dir])
FMU_DIR_ENV = "AUVSYNC_FMU_DIR"
#: the watchdog when ``fmu_timeout`` is not given [s]
DEFAULT_FMU_TIMEOUT = 600.0
#: the largest ``fmu_timeout`` [s] (a week: a bound, so that the watchdog's arithmetic stays finite)
MAX_FMU_TIMEOUT = 7 * 24 * 3600.0
#: the folder, below the current one, of the runs whose ``out`` is not given
RUNS_DIR = "runs"

#: how the command line spells each setting (the API spells it as its keyword argument)
CLI_FLAGS = {"stop_time": "--stop-time", "step_size": "--step", "output_interval": "--output-interval", "fmu_timeout": "--fmu-timeout",
             "master": "--master", "jobs": "--jobs", "fmus": "--fmus", "format": "--format", "results_file": "--no-results-file",
             "out": "--out", "fmi": "--fmi", "impl": "--impl"}


class RunOptionError(ValueError):
    """A setting of a run is invalid or cannot be honoured with the others; the message names it."""


@dataclass(frozen=True)
class RunOptions:
    """The settings of one run as given: None means "not given" (the default applies, see `check_options`).

    Attributes:
        engine: ``"cosim"`` (the FMUs run by auvsync's FMI master) or ``"reference"`` (one ODE, no FMUs).
        master: ``"gauss-seidel"`` or ``"jacobi"``; None: the scenario's ``experiment.master``.
        stop_time: simulated time to stop at [s]; None: the scenario's ``experiment.stop_time``.
        step_size: communication step [s]; None: the scenario's ``experiment.step_size``.
        jobs: processes of the co-simulation of a fleet; None: 1.
        output_interval: simulated seconds between recorded rows [s], a multiple of the step; None: every step.
        format: ``"parquet"`` or ``"csv"``; None: Parquet.
        fmu_timeout: end the run when one FMU call takes longer [s]; 0: no watchdog; None: `DEFAULT_FMU_TIMEOUT`.
        fmus: folder of the built FMUs; None: the caller's default.
        results_file: write the results file (False: only ``summary.json``, the rows kept in memory).
        fmi: FMI version of the FMUs to co-simulate, 2 or 3 (the FMI 3.0 builds, in the ``fmi3/`` subfolder of ``fmus``); None: 2.
        impl: the FMUs' implementation: ``"python"``, ``"c"`` (the C twin, in the ``c/`` subfolder of ``fmus``) or per
            role ``"vehicle=c,sync=python"`` (see `auvsync_orchestrator.fmus.impl`); None: python.
    """

    engine: str = "cosim"
    master: str | None = None
    stop_time: float | None = None
    step_size: float | None = None
    jobs: int | None = None
    output_interval: float | None = None
    format: str | None = None
    fmu_timeout: float | None = None
    fmus: Path | None = None
    results_file: bool = True
    fmi: int | None = None
    impl: str | None = None


def _name(option: str, cli: bool) -> str:
    return CLI_FLAGS[option] if cli else option


def _is_number(value) -> bool:
    """A real number (int, float, a numpy scalar of either), not a bool and not a string."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and type(value).__name__ != "bool_"


def bad_number(opts: RunOptions, cli: bool = False) -> str | None:
    """What is wrong with a number of ``opts`` (None: nothing), naming the option."""
    for option in ("stop_time", "step_size", "output_interval", "fmu_timeout"):
        value = getattr(opts, option)
        if value is not None and not _is_number(value):
            return f"{_name(option, cli)} must be a number of seconds, got {value!r} ({type(value).__name__})"
    for option in ("stop_time", "step_size", "output_interval"):
        value = getattr(opts, option)
        if value is not None and not (value > 0 and value < float("inf")):
            return f"{_name(option, cli)} must be a positive finite number, got {value}"
    if opts.fmu_timeout is not None and not (opts.fmu_timeout >= 0 and opts.fmu_timeout < float("inf")):
        return f"{_name('fmu_timeout', cli)} must be a finite number of seconds >= 0 (0: no watchdog), got {opts.fmu_timeout}"
    if opts.fmu_timeout is not None and opts.fmu_timeout > MAX_FMU_TIMEOUT:
        return (f"{_name('fmu_timeout', cli)} must be at most {MAX_FMU_TIMEOUT:g} s (a week; 0: no watchdog), "
                f"got {opts.fmu_timeout:g}")
    if not cli:  # (argparse checks these on the command line)
        for option, value, choices in (("engine", opts.engine, ("cosim", "reference")), ("master", opts.master, ("gauss-seidel", "jacobi", None)),
                                       ("format", opts.format, ("parquet", "csv", None)), ("fmi", opts.fmi, (2, 3, None))):
            if not (value is None or isinstance(value, (str, numbers.Integral))) or isinstance(value, bool) or value not in choices:
                return f"{option} must be one of {[c for c in choices if c is not None]}, got {value!r}"
        if opts.jobs is not None and (not isinstance(opts.jobs, numbers.Integral) or isinstance(opts.jobs, bool)
                                      or type(opts.jobs).__name__ == "bool_"):
            return f"jobs must be an integer, got {opts.jobs!r}"
        flag = check_flags(results_file=opts.results_file)
        if flag:
            return flag
    if opts.impl is not None:
        from ..fmus.impl import parse_impl

        try:
            parse_impl(opts.impl)
        except ValueError as err:
            return f"{_name('impl', cli)}: {err}"
    return None


def check_flags(**flags) -> str | None:
    """What is wrong with a yes/no argument of the API (``plot``, ``animate``, ``results_file``): it must be a bool."""
    for name, value in flags.items():
        if not (isinstance(value, bool) or type(value).__name__ == "bool_"):
            return f"{name} must be True or False, got {value!r} ({type(value).__name__})"
    return None


def plain(opts: RunOptions) -> RunOptions:
    """``opts`` with its numbers as Python floats and ints (a numpy scalar given becomes one); checked first."""
    floats = {k: float(getattr(opts, k)) for k in ("stop_time", "step_size", "output_interval", "fmu_timeout") if getattr(opts, k) is not None}
    ints = {k: int(getattr(opts, k)) for k in ("jobs", "fmi") if getattr(opts, k) is not None}
    return replace(opts, **floats, **ints, results_file=bool(opts.results_file))


def _divides(stop: float, step: float) -> bool:
    n = round(stop / step)
    return n >= 1 and abs(n * step - stop) <= 1e-9 * max(1.0, stop)


def _step_hint(stop: float, step: float, name: str) -> str:
    """"; the nearest that divides it: --step H (N steps)", H of at most three significant digits ("": none found)."""
    import math

    from ..common.errors import MAX_STEPS

    exponent = math.floor(math.log10(step)) - 2
    found = []
    for e in (exponent, exponent + 1, exponent + 2):
        for mantissa in range(1, 1000):
            h = float(f"{mantissa * 10.0 ** e:.3g}")
            if h <= stop and _divides(stop, h) and round(stop / h) <= MAX_STEPS:
                found.append((abs(h - step), h))
    if not found:
        return ""
    h = min(found)[1]
    return f"; the nearest step that divides it: {name} {h:g} ({round(stop / h)} steps)"


def bad_horizon(spec, opts: RunOptions, cli: bool = False) -> str | None:
    """What is wrong with the run's stop time, step, output interval and jobs for the scenario ``spec`` (None: nothing).

    The stop time a whole number of steps from t = 0, at most `auvsync_orchestrator.common.errors.MAX_STEPS` of them; the output
    interval a whole number of steps; ``jobs`` above 1 only for a fleet, at most one process per vehicle.
    """
    from ..common.errors import MAX_STEPS

    exp = spec.experiment
    stop, step = (opts.stop_time or exp.stop_time), (opts.step_size or exp.step_size)
    stop_name = _name("stop_time", cli) if opts.stop_time is not None else "experiment.stop_time"
    step_name = _name("step_size", cli) if opts.step_size is not None else "experiment.step_size"
    ratio = stop / step
    if not ratio <= MAX_STEPS:
        return (f"{stop_name} {stop:g} s in steps of {step_name} {step:g} s is {ratio:.3g} steps, more than {MAX_STEPS:.0e}; "
                "use a larger step size or a shorter stop time")
    n_steps = round(ratio)
    if n_steps < 1 or abs(n_steps * step - stop) > 1e-9 * max(1.0, stop):
        return (f"{stop_name} {stop:g} s is not a whole number of steps of {step_name} {step:g} s"
                + _step_hint(stop, step, _name("step_size", cli)))
    if opts.output_interval is not None:
        every = round(opts.output_interval / step)
        if every < 1 or abs(every * step - opts.output_interval) > 1e-9 * max(1.0, opts.output_interval):
            return f"{_name('output_interval', cli)} {opts.output_interval:g} s must be a whole multiple of the step {step:g} s"
    if opts.jobs is not None and opts.jobs != 1:
        n = len(spec.vehicles)
        if opts.jobs > 1 and not spec.fleet:
            return f"{_name('jobs', cli)} needs a fleet scenario (vehicles with a [sync] block); {spec.name} has none"
        if opts.jobs < 1 or opts.jobs > n:
            return (f"{_name('jobs', cli)} must be a whole number from 2 to the number of vehicles ({n}), got {opts.jobs} "
                    "(1: this process only)")
        if opts.master is None and exp.master != "gauss-seidel" and opts.engine != "reference":
            return (f"{_name('jobs', cli)} runs the gauss-seidel master only, not experiment.master {exp.master} "
                    f"(give {_name('master', cli)} gauss-seidel)")
    return None


def refused_options(opts: RunOptions, cli: bool = False) -> str | None:
    """Why the settings cannot all be honoured (None when they can): one line naming the option.

    The rule: an option is honoured or refused, never ignored.
    """
    if opts.engine == "reference":
        why = "the reference engine integrates the closed loop as one ODE in this process, without FMUs"
        for option, given in (("master", opts.master is not None), ("jobs", opts.jobs is not None and opts.jobs != 1),
                              ("fmu_timeout", opts.fmu_timeout is not None), ("fmus", opts.fmus is not None),
                              ("fmi", opts.fmi is not None), ("impl", opts.impl is not None)):
            if given:
                return f"{_name(option, cli)} is for {'--engine' if cli else 'engine'} cosim: {why}"
    if opts.jobs is not None and opts.jobs != 1 and (opts.master or "gauss-seidel") != "gauss-seidel":
        return f"{_name('jobs', cli)} runs the gauss-seidel master only, not {_name('master', cli)} {opts.master}"
    if not opts.results_file and opts.format is not None:  # (plots draw the recorded rows, kept in memory)
        return (f"{_name('format', cli)} needs the results file, which "
                + ("--no-results-file leaves out" if cli else "results_file=False leaves out"))
    return None


def in_api_words(message: str) -> str | None:
    """A message that names options as the command line spells them (``--output-interval``), in the API's words; None if it names none."""
    flags = sorted(((flag, name) for name, flag in CLI_FLAGS.items() if name != "results_file"), key=lambda fn: -len(fn[0]))
    if not any(flag in message for flag, _ in flags):
        return None
    for flag, name in flags:
        message = message.replace(flag, name)
    return message


def check_options(opts: RunOptions, cli: bool = False) -> RunOptions:
    """Raise [`RunOptionError`][auvsync.RunOptionError] for a bad type, a bad number or a refused combination of
    ``opts``; returns them with plain Python numbers (`plain`)."""
    refused = bad_number(opts, cli) or refused_options(opts, cli)
    if refused:
        raise RunOptionError(refused)
    return plain(opts)


def usable_folders(out: Path, fmus: Path, cli: bool = False, files=()) -> None:
    """Raise [`RunOptionError`][auvsync.RunOptionError] when ``out`` or ``fmus`` cannot be used, or when one of
    ``files`` (the names the run writes) is in ``out`` and is not an earlier run's (`auvsync_orchestrator.results.folder.check`);
    then makes ``out`` (when missing), so that the results have somewhere to go.  Nothing in ``out`` is changed."""
    from ..results.folder import FolderError, check

    for option, folder in (("out", out), ("fmus", fmus)):
        if folder.exists() and not folder.is_dir():
            raise RunOptionError(f"{_name(option, cli)} {folder}: not a folder")
    try:
        check(out, files)
    except FolderError as err:
        raise RunOptionError(f"{_name('out', cli)}: {err}") from None
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RunOptionError(f"{_name('out', cli)} {out}: the folder cannot be created ({err.strerror or err})") from None


def cache_dir() -> Path:
    """The user's cache folder for auvsync: ``$XDG_CACHE_HOME/auvsync`` (``~/.cache/auvsync``).

    On macOS ``~/Library/Caches/auvsync``, on Windows ``%LOCALAPPDATA%\\auvsync``.
    """
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = str(Path.home() / "Library" / "Caches")
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "auvsync"


def is_checkout() -> bool:
    """Is auvsync running from a source checkout (an editable install: ``pyproject.toml`` and ``src/`` beside ``orchestrator/``)?"""
    root = CHECKOUT_FMU_DIR.parent
    return (root / "pyproject.toml").is_file() and (root / "src" / "vehicle_fmu").is_dir()


#: where [`default_fmu_dir`][auvsync.default_fmu_dir] is, in words (the command line's help texts)
FMU_DIR_WHERE = "$AUVSYNC_FMU_DIR, else fmus/ of a source checkout, else ~/.cache/auvsync/fmus"


def default_fmu_dir() -> Path:
    """Where the API finds (and builds, on first use) the FMUs when ``fmus`` is not given.

    In order: the folder named by the environment variable ``AUVSYNC_FMU_DIR``;
    in a source checkout, its ``fmus/`` (the command line's default, which
    ``make fmus`` fills); otherwise ``fmus/`` in the user's cache folder
    ([`cache_dir`][auvsync.cache_dir], e.g. ``~/.cache/auvsync/fmus``).  A missing or stale
    FMU is built there before the run (a few seconds each).
    """
    named = os.environ.get(FMU_DIR_ENV)
    if named:
        return Path(named).expanduser()
    return CHECKOUT_FMU_DIR if is_checkout() else cache_dir() / "fmus"


def default_out(scenario_name: str, base: Path | None = None) -> Path:
    """A new run folder ``runs/<scenario>-<YYYYmmdd-HHMMSS>`` below ``base`` (the current folder), ``-2``, ``-3``... when taken.

    The folder is created here, atomically, so that two runs started in the same second (two
    processes, two notebooks) never share one.
    """
    base = Path.cwd() if base is None else Path(base)
    stem = f"{scenario_name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    (base / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    n = 1
    while True:
        out = base / RUNS_DIR / (stem if n == 1 else f"{stem}-{n}")
        try:
            out.mkdir()
            return out
        except FileExistsError:
            n += 1


def build_missing_fmus(fmu_dir: Path, scenario, announce=None, fmi: int = 2, impl="python") -> list:
    """Build the FMUs ``scenario`` needs that are missing in ``fmu_dir`` or built from other sources; returns their paths.

    ``announce(message)``, when given, is told of each build before it starts (it takes seconds).
    ``fmi``: 2, or 3 for the FMI 3.0 builds (in the ``fmi3/`` subfolder of ``fmu_dir``).  ``impl``: python or c per
    role (`auvsync_orchestrator.fmus.impl.parse_impl`; the C FMUs in ``fmu_dir/c``).
    Raises `auvsync_orchestrator.fmus.build.BuildError` when one cannot be built.
    """
    from ..fmus.system import build_stale, stale_fmus

    built = []
    for item in stale_fmus(fmu_dir, len(scenario.vehicles) if scenario.fleet else None, fmi, impl):
        if announce is not None:
            name = f"c/{item[0].file_name} (C)" if isinstance(item, tuple) else item.file_name
            announce(f"building {name} into {fmu_dir} (missing or built from other sources) ...")
        built += build_stale(fmu_dir, [item])
    return built
