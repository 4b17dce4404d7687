"""Campaign specifications: a TOML file parsed into a frozen :class:`CampaignSpec`.

::

    [campaign]
    scenario = "case1"        # built-in name, a scenario file or a run folder (relative to the spec's folder)
    stop_time = 60.0          # optional: experiment.stop_time / step_size / master of every run
    engine = "cosim"          # or "reference"
    impl = "python"           # the FMUs: "python", "c" (their C twin) or per role "vehicle=c,sync=python" (cosim)
    repetitions = 2           # runs per design point, each with its own child seed
    seed = 1                  # root of numpy's SeedSequence (design draws and run seeds)
    timeout_s = 300           # wall-clock limit of one run [s]
    memory_mb = 4096          # address-space limit of one run's process [MiB]
    [design]
    method = "grid"           # grid | random | lhs | sobol | saltelli | morris
    n = 64                    # points, for random / lhs / sobol (sobol: a power of 2); saltelli: its base sample
                              # (a power of 2, n (2 d + 2) runs); morris: its trajectories (n (d + 1) runs)
    second_order = true       # saltelli only: also the second-order indices S2 (false: n (d + 2) runs)
    levels = 4                # morris only: the grid levels of each parameter (an even number >= 2)
    [parameters]              # dotted path into the scenario's data = values or distribution
    "gains.k1" = [0.5, 1.0, 2.0]                       # values
    "vehicles[*].u0" = { range = [1.0, 3.0], num = 3 } # num evenly spaced values
    "vehicles[0].x0" = { uniform = [-2.0, 2.0] }       # also loguniform = [a, b], normal = [mean, sd]
    [metrics]
    names = ["final.sync_error_abs_max", "wall_time_s"] # dotted paths into each run's summary.json
    [tune]                    # instead of [design]: ``auvsync campaign tune`` (auvsync_orchestrator.campaign.tune_spec)
    minimize = ["final.sync_settling_time_s"]           # and/or maximize = [...]: several give a Pareto front
    n_trials = 40
    sampler = "tpe"           # tpe | random | qmc | nsga2

Every error is a :class:`CampaignError` naming the entry (``design.n: ...``,
``parameters."gains.k1": ...``).  The test-only fields ``test_crash_runs``,
``test_hang_runs`` and ``test_lost_worker_runs`` (run indices) make those
runs' child processes segfault, hang, or kill their worker on the first
attempt; they exist to test the isolation and are empty by default.  They
are refused unless the environment variable ``AUVSYNC_TEST_HOOKS`` names a
folder (the tests set it to a private temporary one, which also holds the
lost-worker markers): a spec alone cannot switch them on.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..scenario import MASTERS, did_you_mean
from .errors import CampaignError
from .limits import MAX_MEMORY_MB, MAX_RUNS, MAX_RUNS_CEILING, MAX_SEED, MAX_TIMEOUT_S
from .paths import PathError, parse_path, parse_paths

METHODS = ("grid", "random", "lhs", "sobol", "saltelli", "morris")
#: the designs whose points are SALib's samples, analysed by SALib (auvsync_orchestrator.campaign.sensitivity)
SENSITIVITY = ("saltelli", "morris")
ENGINES = ("cosim", "reference")
DISTRIBUTIONS = ("uniform", "loguniform", "normal")
DEFAULT_METRICS = ("final.cross_track_abs_max", "final.along_track_abs_max", "final.heading_error_abs_max", "wall_time_s")
FLEET_METRICS = ("final.sync_error_abs_max",)

#: the environment variable that enables the test-only fields; its value is a private folder for their markers
TEST_HOOKS_ENV = "AUVSYNC_TEST_HOOKS"
TEST_FIELDS = ("test_crash_runs", "test_hang_runs", "test_lost_worker_runs")

_CAMPAIGN_KEYS = ("scenario", "stop_time", "step_size", "master", "engine", "impl", "repetitions", "seed", "timeout_s",
                  "memory_mb") + TEST_FIELDS


@dataclass(frozen=True)
class Parameter:
    """One varied scenario field: a dotted path and its values or distribution.

    ``kind`` is ``"values"`` (a list, or a range's evenly spaced levels:
    ``values`` holds them) or a distribution (``uniform`` and ``loguniform``
    on [a, b], ``normal`` with mean a and standard deviation b).
    """

    path: str
    kind: str
    values: tuple = ()
    a: float = 0.0
    b: float = 0.0

    @property
    def discrete(self) -> bool:
        return self.kind == "values"

    def from_unit(self, u: float):
        """The value at quantile ``u`` in [0, 1) (the inverse CDF; values are equally likely)."""
        if self.kind == "values":
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.kind == "uniform":
            return self.a + u * (self.b - self.a)
        if self.kind == "loguniform":
            return math.exp(math.log(self.a) + u * (math.log(self.b) - math.log(self.a)))
        from statistics import NormalDist

        return NormalDist(self.a, self.b).inv_cdf(min(max(u, 1e-12), 1.0 - 1e-12))


@dataclass(frozen=True)
class CampaignSpec:
    scenario: str
    parameters: tuple
    metrics: tuple
    method: str = "grid"
    n: int | None = None
    repetitions: int = 1
    seed: int = 0
    timeout_s: float = 300.0
    memory_mb: int = 4096
    engine: str = "cosim"
    #: the FMUs' implementation of every run (auvsync_orchestrator.fmus.impl: "python", "c", "vehicle=c,...")
    impl: str = "python"
    #: experiment overrides applied to every run (None: the scenario's own)
    stop_time: float | None = None
    step_size: float | None = None
    master: str | None = None
    test_crash_runs: tuple = ()
    test_hang_runs: tuple = ()
    test_lost_worker_runs: tuple = ()
    #: saltelli: the second-order indices too; morris: the levels of its grid
    second_order: bool = True
    levels: int = 4
    #: the ``[tune]`` table (a :class:`~.tune_spec.TuneSpec`), None for a design
    tune: object = None
    #: the TOML document as read, and where it came from (for the manifest and the change check)
    data: dict | None = None
    source: str = ""


def _unknown(where: str, keys, known) -> None:
    for key in keys:
        if key not in known:
            raise CampaignError(f"{where}{key}: unknown field{did_you_mean(key, known)}; expected one of {list(known)}")


def _shown(value) -> str:
    text = repr(value) if not isinstance(value, int) or value.bit_length() < 200 else f"an integer of {value.bit_length()} bits"
    return text if len(text) <= 60 else f"{text[:40]}... ({len(text)} characters)"


def _number(where, value, positive=False, maximum=None, why="") -> float:
    try:
        finite = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(float(value))
    except OverflowError:  # an integer beyond the largest float
        finite = False
    if not finite:
        raise CampaignError(f"{where}: must be a finite number, got {_shown(value)}")
    if positive and not value > 0:
        raise CampaignError(f"{where}: must be > 0, got {_shown(value)}")
    if maximum is not None and value > maximum:
        raise CampaignError(f"{where}: must be at most {maximum:g}{why}, got {_shown(value)}")
    return float(value)


def _integer(where, value, minimum=None, maximum=None, why="") -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise CampaignError(f"{where}: must be an integer, got {_shown(value)}")
    if minimum is not None and value < minimum:
        raise CampaignError(f"{where}: must be >= {minimum}, got {_shown(value)}")
    if maximum is not None and value > maximum:
        raise CampaignError(f"{where}: must be at most {maximum}{why}, got {_shown(value)}")
    return value


def _choice(where, value, choices) -> str:
    if value not in choices:
        raise CampaignError(f"{where}: unknown value {value!r}; expected one of {list(choices)}")
    return value


def parse_parameter(path: str, entry) -> Parameter:
    where = f'parameters."{path}"'
    try:
        parse_path(path)
    except PathError as err:
        raise CampaignError(f"{where}: {err}") from None
    if isinstance(entry, list):
        if not entry:
            raise CampaignError(f"{where}: an empty list of values gives an empty design")
        kinds = {"number" if isinstance(v, (int, float)) and not isinstance(v, bool) else type(v).__name__ for v in entry}
        if len(kinds) != 1 or kinds.pop() not in ("number", "str", "bool"):
            raise CampaignError(f"{where}: values must be all numbers, all strings or all booleans, got {entry!r}")
        for i, v in enumerate(entry):
            if isinstance(v, float) and not math.isfinite(v):
                raise CampaignError(f"{where}[{i}]: must be finite, got {v!r}")
        return Parameter(path, "values", tuple(entry))
    if not isinstance(entry, dict):
        raise CampaignError(f"{where}: must be a list of values or a table (range / uniform / loguniform / normal), got {entry!r}")
    kinds = [k for k in ("range",) + DISTRIBUTIONS if k in entry]
    if len(kinds) != 1:
        raise CampaignError(f"{where}: give exactly one of range = [a, b] (with num), uniform, loguniform or normal; got {sorted(entry)}")
    kind = kinds[0]
    _unknown(f"{where}.", entry, ("range", "num") if kind == "range" else (kind,))
    pair = entry[kind]
    if not isinstance(pair, list) or len(pair) != 2:
        raise CampaignError(f"{where}.{kind}: must be a list of two numbers, got {pair!r}")
    a, b = (_number(f"{where}.{kind}[{i}]", x) for i, x in enumerate(pair))
    if kind == "range":
        if "num" not in entry:
            raise CampaignError(f"{where}.num: missing (how many evenly spaced values in the range)")
        num = _integer(f"{where}.num", entry["num"], maximum=MAX_RUNS_CEILING, why=" (the most runs of any campaign)")
        if num < 1:
            raise CampaignError(f"{where}.num: must be >= 1 (0 gives an empty design), got {num}")
        if num > 1 and not a < b:
            raise CampaignError(f"{where}.range: needs a < b, got {pair!r}")
        levels = (a,) if num == 1 else tuple(a + (b - a) * k / (num - 1) for k in range(num))
        return Parameter(path, "values", levels)
    if kind == "normal":
        if not b > 0:
            raise CampaignError(f"{where}.normal: [mean, standard deviation] needs a standard deviation > 0, got {pair!r}")
    elif not a < b:
        raise CampaignError(f"{where}.{kind}: [low, high] needs low < high, got {pair!r}")
    if kind == "loguniform" and not a > 0:
        raise CampaignError(f"{where}.loguniform: [low, high] needs low > 0, got {pair!r}")
    return Parameter(path, kind, (), a, b)


def parse_spec(data: dict, base_dir: Path = Path("."), source: str = "") -> CampaignSpec:
    """Validate a campaign spec given as a TOML document (a dict)."""
    if not isinstance(data, dict):
        raise CampaignError("spec: must be a TOML document")
    _unknown("", data, ("campaign", "design", "parameters", "metrics", "tune"))
    c = data.get("campaign")
    if not isinstance(c, dict):
        raise CampaignError("campaign: missing ([campaign] table with at least scenario = ...)")
    _unknown("campaign.", c, _CAMPAIGN_KEYS)
    scenario = _scenario(c, base_dir)
    kw = _campaign_fields(c)
    if "tune" in data:
        from .tune_spec import parse_tune

        if "design" in data:
            raise CampaignError("design: a spec with [tune] has no design (Optuna chooses the points); remove [design], "
                                "or [tune] for a campaign of a design")
        parameters = _parameters(data.get("parameters", {}), "tune")
        metrics = _metrics(data.get("metrics", {}))
        tune = parse_tune(data["tune"], parameters, metrics, kw.get("repetitions", 1))
        return CampaignSpec(scenario=scenario, parameters=parameters, metrics=tune.metrics, method="tune", n=tune.n_trials, tune=tune,
                            data=data, source=source, **kw)
    method, n, extra = _design(data.get("design", {}))
    parameters = _parameters(data.get("parameters", {}), method)
    metrics = _metrics(data.get("metrics", {}))
    if method in SENSITIVITY:
        from .sensitivity import check_parameters

        check_parameters(method, parameters)
    return CampaignSpec(scenario=scenario, parameters=parameters, metrics=metrics, method=method, n=n, data=data, source=source,
                        **extra, **kw)


def _scenario(c: dict, base_dir: Path) -> str:
    """``campaign.scenario``: a built-in name as given, or a file's resolved path (relative to ``base_dir``)."""
    if "scenario" not in c:
        raise CampaignError("campaign.scenario: missing (a built-in scenario name or a scenario file)")
    scenario = c["scenario"]
    if not isinstance(scenario, str) or not scenario:
        raise CampaignError(f"campaign.scenario: must be a non-empty string, got {scenario!r}")
    from ..scenario import builtin_names

    if scenario not in builtin_names():
        path = Path(scenario)
        path = path if path.is_absolute() else Path(base_dir) / path
        if not (path.is_file() or (path.is_dir() and (path / "scenario.json").is_file())):  # (a run's folder: the scenario it ran)
            raise CampaignError(f"campaign.scenario: {scenario!r} is neither a built-in scenario {builtin_names()}, a file "
                                "nor a run's folder (with its scenario.json)")
        scenario = str(path.resolve())
    return scenario


def _impl(value, engine: str) -> str:
    """``campaign.impl``, checked (:func:`auvsync_orchestrator.fmus.impl.parse_impl`), in its short form."""
    from ..fmus.impl import describe, parse_impl

    if not isinstance(value, str):
        raise CampaignError(f"campaign.impl: a string (python, c or role=impl,...), got {value!r}")
    try:
        choice = parse_impl(value)
    except ValueError as err:
        raise CampaignError(f"campaign.impl: {err}") from None
    if engine == "reference":
        raise CampaignError('campaign.impl: the reference engine runs no FMUs (drop campaign.impl, or use engine = "cosim")')
    return describe(choice)


def _campaign_fields(c: dict) -> dict:
    """The other fields of ``[campaign]`` that are given, checked: keyword arguments of :class:`CampaignSpec`."""
    kw = {}
    from ..scenario.models.scenario import MAX_STOP_TIME

    for key, maximum, why in (("stop_time", MAX_STOP_TIME, " s (116 days)"), ("step_size", MAX_STOP_TIME, " s"),
                              ("timeout_s", MAX_TIMEOUT_S, " s (a week)")):
        if key in c:
            kw[key] = _number(f"campaign.{key}", c[key], positive=True, maximum=maximum, why=why)
    if "master" in c:
        kw["master"] = _choice("campaign.master", c["master"], MASTERS)
    if "engine" in c:
        kw["engine"] = _choice("campaign.engine", c["engine"], ENGINES)
    if kw.get("engine") == "reference" and "master" in kw:  # honoured or refused, never ignored
        raise CampaignError('campaign.master: the reference engine integrates the closed loop as one ODE; it has no co-simulation '
                            'master (drop campaign.master, or use engine = "cosim")')
    if "impl" in c:
        kw["impl"] = _impl(c["impl"], kw.get("engine", "cosim"))
    if "repetitions" in c:
        kw["repetitions"] = _integer("campaign.repetitions", c["repetitions"], minimum=1, maximum=MAX_RUNS_CEILING,
                                     why=" (the most runs of any campaign)")
    if "seed" in c:
        kw["seed"] = _integer("campaign.seed", c["seed"], minimum=0, maximum=MAX_SEED, why=" (64 bits)")
    if "memory_mb" in c:
        kw["memory_mb"] = _integer("campaign.memory_mb", c["memory_mb"], minimum=64, maximum=MAX_MEMORY_MB, why=" MiB (1 TiB)")
    for key in TEST_FIELDS:
        if key in c:
            if not hook_folder():
                raise CampaignError(f"campaign.{key}: a test-only field, refused outside the test suite (which enables it "
                                    f"with the environment variable {TEST_HOOKS_ENV}); remove it from the spec")
            runs = c[key]
            if not isinstance(runs, list):
                raise CampaignError(f"campaign.{key}: must be a list of run indices, got {runs!r}")
            kw[key] = tuple(_integer(f"campaign.{key}[{i}]", r, minimum=0, maximum=MAX_RUNS_CEILING) for i, r in enumerate(runs))
    return kw


def _design(d) -> tuple:
    """``[design]``: its method, but for a grid its number of points n (None for a grid), and the keyword arguments
    of :class:`CampaignSpec` of a saltelli or morris design (``second_order``, ``levels``)."""
    if not isinstance(d, dict):
        raise CampaignError(f"design: must be a table, got {d!r}")
    _unknown("design.", d, ("method", "n", "second_order", "levels"))
    method = _choice("design.method", d.get("method", "grid"), METHODS)
    extra = {}
    if "second_order" in d:
        if method != "saltelli":
            raise CampaignError(f"design.second_order: for method = \"saltelli\" only (the method is {method!r})")
        if not isinstance(d["second_order"], bool):
            raise CampaignError(f"design.second_order: must be true or false, got {_shown(d['second_order'])}")
        extra["second_order"] = d["second_order"]
    if "levels" in d:
        if method != "morris":
            raise CampaignError(f"design.levels: for method = \"morris\" only (the method is {method!r})")
        extra["levels"] = _integer("design.levels", d["levels"], minimum=2, maximum=1000)
        if extra["levels"] % 2:
            raise CampaignError(f"design.levels: Morris's levels must be even (its step is levels / (2 (levels - 1))), got {d['levels']}")
    if method == "grid":
        if "n" in d:
            raise CampaignError("design.n: a grid's size is the product of its parameters' value counts; n is for random / lhs / sobol")
        return method, None, extra
    if "n" not in d:
        raise CampaignError(f"design.n: missing (the number of {method} design points)")
    n = _integer("design.n", d["n"], maximum=MAX_RUNS_CEILING, why=" (the most runs of any campaign)")
    if n < 1:
        raise CampaignError(f"design.n: must be >= 1 (0 gives an empty design), got {n}")
    if method in ("sobol", "saltelli") and n & (n - 1):
        raise CampaignError(f"design.n: a {method.capitalize()} design needs a power of 2 (keeps its balance), got {n}")
    if method == "morris" and n < 2:
        raise CampaignError(f"design.n: Morris needs at least 2 trajectories (the spread of the effects), got {n}")
    return method, n, extra


def _parameters(p, method: str) -> tuple:
    """``[parameters]``: one :class:`Parameter` per entry (a grid needs one with values)."""
    if not isinstance(p, dict):
        raise CampaignError(f"parameters: must be a table of \"dotted.path\" = values, got {p!r}")
    parameters = tuple(parse_parameter(path, entry) for path, entry in p.items())
    if method == "grid" and parameters and not any(q.discrete for q in parameters):
        raise CampaignError("parameters: a grid needs at least one list or range; distributions alone need method = random, lhs or sobol")
    return parameters


def _metrics(m) -> tuple | None:
    """``[metrics] names``: dotted paths into each run's ``summary.json`` (None: not given, the defaults)."""
    if not isinstance(m, dict):
        raise CampaignError(f"metrics: must be a table, got {m!r}")
    _unknown("metrics.", m, ("names",))
    names = m.get("names")
    if names is None:
        return None
    if not isinstance(names, list) or not names or not all(isinstance(x, str) for x in names):
        raise CampaignError(f"metrics.names: must be a non-empty list of dotted paths into summary.json, got {names!r}")
    try:
        parse_paths(names)
    except PathError as err:
        raise CampaignError(f"metrics.names{err}") from None
    if len(set(names)) != len(names):
        raise CampaignError(f"metrics.names: repeated names in {names!r}")
    return tuple(names)


def count_runs(spec: CampaignSpec) -> tuple:
    """(design points, runs) of ``spec``, counted without planning (a grid: the product of its value counts)."""
    d = len(spec.parameters)
    if spec.method == "grid":
        points = math.prod(len(p.values) for p in spec.parameters if p.discrete)
    elif spec.method == "saltelli":  # SALib's Saltelli scheme: A, B and one mixed matrix per parameter (and per pair's)
        points = spec.n * (2 * d + 2 if spec.second_order else d + 2)
    elif spec.method == "morris":  # a trajectory moves one parameter at a time
        points = spec.n * (d + 1)
    else:
        points = spec.n
    return points, points * spec.repetitions


def check_size(spec: CampaignSpec, max_runs: int = MAX_RUNS) -> int:
    """The number of runs of ``spec``; a :class:`CampaignError` when it is above ``max_runs`` (``--max-runs``)."""
    if isinstance(max_runs, bool) or not isinstance(max_runs, int) or not 1 <= max_runs <= MAX_RUNS_CEILING:
        raise CampaignError(f"--max-runs: must be an integer in 1..{MAX_RUNS_CEILING}, got {_shown(max_runs)}")
    points, runs = count_runs(spec)
    if runs > max_runs:
        raise CampaignError(f"design: {runs} runs ({points} design points x {spec.repetitions} repetitions), more than "
                            f"{max_runs}" + (f": raise the bound with --max-runs (at most {MAX_RUNS_CEILING}), or "
                                             if max_runs < MAX_RUNS_CEILING and runs <= MAX_RUNS_CEILING else ": ")
                            + "shrink the design or the repetitions")
    return runs


def load_spec(path) -> CampaignSpec:
    path = Path(path)
    if not path.is_file():
        raise CampaignError(f"{path}: no such campaign spec")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise CampaignError(f"{path}: not valid TOML: {err}") from None
    return parse_spec(data, path.parent, str(path.resolve()))


def hook_folder() -> Path | None:
    """The folder named by ``AUVSYNC_TEST_HOOKS`` when it is one (the test hooks are on), else None."""
    value = os.environ.get(TEST_HOOKS_ENV)
    return Path(value) if value and Path(value).is_dir() else None
