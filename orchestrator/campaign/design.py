"""From a spec to the list of runs: design points, seeds, validated scenario data.

* **Design.**  ``grid``: the product of the parameters' values (the first
  parameter varies slowest); a distribution in a grid gets one independent
  draw per point.  ``random``, ``lhs`` and ``sobol`` (``scipy.stats.qmc``)
  draw ``n`` points in the unit cube, mapped through each parameter's
  inverse CDF (a list or range: its values equally likely).  ``saltelli``
  and ``morris`` take SALib's samples of the unit cube the same way
  (:mod:`.sensitivity`); ``design.json`` keeps each run's ``unit`` sample.
* **Seeds.**  One numpy ``SeedSequence(seed)`` is the root; its first child
  drives the design draws, its second spawns one child per run.  A run's
  ``seed`` is its child's first 32-bit word; the scenario's random parts get
  seeds derived from it through :data:`SEED_FIELDS` (:func:`field_seed`:
  31 bits, the range an FMU's Integer holds).
* **Validation.**  The runs are made when asked for (:class:`Runs`), so a
  large campaign starts at once.  Each design point's scenario data is
  checked by :func:`auvsync_orchestrator.scenario.parse_scenario` once: the first
  :data:`EAGER_POINTS` points before anything runs (a failure is a
  :class:`CampaignError` naming the parameter, for an unknown path, or the
  design point and the field), the others as their first run is made (such a
  run is recorded as failed, with the same words, and no process started).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..scenario import ScenarioError, builtin_names, parse_scenario
from .paths import PathError, set_path
from .spec import DEFAULT_METRICS, FLEET_METRICS, MAX_RUNS, SENSITIVITY, TEST_FIELDS, CampaignError, CampaignSpec, check_size

#: the design points a plan validates before anything runs (the others: as their first run is made, :class:`Runs`)
EAGER_POINTS = 100

#: Where a run's seed goes in the scenario: (table, key).  A seed is set only
#: when the scenario has that table (a scenario without packet losses or a
#: current has nothing random to seed), and never over a value the campaign's
#: parameters set.  Field k gets :func:`field_seed` (run seed, k), so the
#: streams of different fields are independent.  These are every seed field a
#: scenario has (``auvsync_orchestrator.scenario.network.SEED_RANGE`` bounds them).
SEED_FIELDS = (
    ("network", "seed"),               # packet losses / delays of the communication network
    ("environment.current", "seed"),   # stochastic ocean current
)


@dataclass(frozen=True)
class Run:
    index: int
    run_id: str
    point: int
    repetition: int
    seed: int
    #: parameter path -> value at this run's design point
    parameters: dict
    #: the scenario's TOML data with the parameters, experiment overrides and seeds applied
    scenario: dict
    #: why the scenario refuses this run's design point (one line naming it and the field), "" when it does not
    invalid: str = ""


class Runs(Sequence):
    """The runs of a plan, each made when asked for: a campaign of a million runs starts at once.

    Run k is repetition ``k % repetitions`` of design point ``k // repetitions``, with the seed of
    child k of the runs' SeedSequence (made as ``spawn`` would, from its spawn key).  A point's
    scenario is validated when its first run is made (the plan validated the first
    :data:`EAGER_POINTS` points already); a point the scenario refuses gives runs whose
    ``invalid`` says why, recorded as failed without a process.
    """

    def __init__(self, spec: CampaignSpec, base: dict, name: str, points: Points, runs_ss: np.random.SeedSequence):
        self.spec, self.base, self.name, self.points, self.runs_ss = spec, base, name, points, runs_ss
        self.reps = spec.repetitions
        self.fixed = {p.path for p in spec.parameters}
        self._point = (-1, None, "", None)  # the last point made: (k, data, invalid, its scenario or None)

    def __len__(self) -> int:
        return len(self.points) * self.reps

    def seed(self, index: int) -> int:
        child = np.random.SeedSequence(self.runs_ss.entropy, spawn_key=(*self.runs_ss.spawn_key, index),
                                       pool_size=self.runs_ss.pool_size)
        return int(child.generate_state(1, np.uint32)[0])

    def entry(self, index: int) -> dict:
        """What the design file keeps of run ``index``: its place in the design, seed and parameters (nothing validated)."""
        point, rep = divmod(index, self.reps)
        entry = {"index": index, "run_id": f"r{index:06d}", "point": point, "repetition": rep, "seed": self.seed(index),
                 "parameters": dict(self.points[point])}
        if getattr(self.points, "keeps_unit", False):  # what SALib's analysis reads back (auvsync_orchestrator.campaign.sensitivity)
            entry["unit"] = [float(u) for u in self.points.unit[point]]
        return entry

    def point_data(self, k: int) -> tuple:
        """(scenario data, why it is refused or "") of design point ``k``."""
        self._validate(k)
        return self._point[1], self._point[2]

    def point_scenario(self, k: int):
        """The validated scenario of design point ``k`` (a ScenarioError when it is refused)."""
        self._validate(k)
        if self._point[3] is None:
            raise ScenarioError(self._point[2])
        return self._point[3]

    def _validate(self, k: int) -> None:
        """Design point ``k``'s data, parsed once (the last point asked for is kept)."""
        if self._point[0] != k:
            values = self.points[k]
            data = _apply(self.base, self.spec, values)
            try:
                scenario = parse_scenario(data, self.name)
                invalid = ""
            except ScenarioError as err:
                scenario, invalid = None, f"{_point_text(k, values)}: {err}"
            self._point = (k, data, invalid, scenario)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(len(self))[index]]
        if not 0 <= index < len(self):
            raise IndexError(index)
        entry = self.entry(index)
        data, invalid = self.point_data(entry["point"])
        run_data = copy.deepcopy(data)
        apply_seeds(run_data, entry["seed"], self.fixed)
        return Run(entry["index"], entry["run_id"], entry["point"], entry["repetition"], entry["seed"], entry["parameters"],
                   run_data, invalid)


@dataclass(frozen=True)
class Plan:
    spec: CampaignSpec
    base: dict
    scenario_name: str
    runs: Runs
    metrics: tuple
    n_vehicles: int
    fleet: bool
    #: sha256 of the spec and the base scenario: a changed spec is refused on resume
    spec_hash: str


def scenario_data(name_or_path: str) -> tuple:
    """(name, TOML data) of a built-in scenario or a scenario file."""
    if name_or_path in builtin_names():
        text = (resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name_or_path}.toml").read_text()
        name = name_or_path
    elif Path(name_or_path).is_dir():  # a run's folder: the scenario it kept (auvsync_orchestrator.results.folder)
        from ..results.folder import kept_document
        from ..scenario import ScenarioError

        try:
            name, _, document = kept_document(Path(name_or_path))
        except ScenarioError as err:
            raise CampaignError(f"campaign.scenario: {err}") from None
        return name, document
    else:
        path = Path(name_or_path)
        text = path.read_text()
        name = path.stem
    try:
        return name, tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CampaignError(f"campaign.scenario: {name_or_path} is not valid TOML: {err}") from None


class Points:
    """The design points of a spec, each made when asked for (``points[k]``: {path: value}).

    A grid's point k is found from k by the product's mixed radix (the first parameter varies
    slowest); its distributions' draws, and the unit-cube samples of the other designs, are drawn
    once, in the order a point-by-point loop would draw them (one float per distribution and point).
    """

    def __init__(self, spec: CampaignSpec, rng: np.random.Generator):
        self.params = spec.parameters
        self.grid = spec.method == "grid"
        if self.grid:
            self.levels = [p for p in self.params if p.discrete]
            self.n = math.prod(len(p.values) for p in self.levels)
            drawn = [p for p in self.params if not p.discrete]
            self.draws = rng.random((self.n, len(drawn))) if drawn else None
            return
        self.n, d = spec.n, len(self.params)
        self.keeps_unit = spec.method in SENSITIVITY
        if self.keeps_unit:
            from .sensitivity import sample

            self.unit = sample(spec, int(rng.integers(2**32)))
            self.n = len(self.unit)
        elif spec.method == "random" or d == 0:
            self.unit = rng.random((spec.n, d))
        else:
            from scipy.stats import qmc

            engine = qmc.LatinHypercube if spec.method == "lhs" else qmc.Sobol
            try:
                sampler = engine(d, rng=rng)
            except TypeError:  # scipy < 1.15 calls it seed
                sampler = engine(d, seed=rng)
            self.unit = sampler.random(spec.n)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, k: int) -> dict:
        if not 0 <= k < self.n:
            raise IndexError(k)
        if not self.grid:
            return {p.path: p.from_unit(float(u)) for p, u in zip(self.params, self.unit[k])}
        chosen, rest = {}, k
        for p in reversed(self.levels):
            rest, i = divmod(rest, len(p.values))
            chosen[p.path] = p.values[i]
        draws = iter(self.draws[k]) if self.draws is not None else iter(())
        return {p.path: chosen[p.path] if p.discrete else p.from_unit(float(next(draws))) for p in self.params}


def _apply(base: dict, spec: CampaignSpec, values: dict) -> dict:
    data = copy.deepcopy(base)
    experiment = data.setdefault("experiment", {})
    for key in ("stop_time", "step_size", "master"):
        if getattr(spec, key) is not None:
            experiment[key] = getattr(spec, key)
    for path, value in values.items():
        try:
            set_path(data, path, value)
        except PathError as err:
            raise CampaignError(f'parameters."{path}": {err}') from None
    return data


def _table(data: dict, dotted: str):
    node = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or not isinstance(node.get(part), dict):
            return None
        node = node[part]
    return node


def field_seed(run_seed: int, k: int) -> int:
    """The seed of field k of :data:`SEED_FIELDS` for a run: SeedSequence([run seed, k])'s first
    32-bit word without its top bit, in 0..SEED_MAX (an FMU holds a seed in a 32-bit signed Integer)."""
    return int(np.random.SeedSequence([run_seed, k]).generate_state(1, np.uint32)[0]) >> 1


def apply_seeds(data: dict, run_seed: int, fixed_paths=()) -> list:
    """Set the seed fields present in ``data`` from ``run_seed``; returns the fields set."""
    done = []
    for k, (table, key) in enumerate(SEED_FIELDS):
        node = _table(data, table)
        if node is None or f"{table}.{key}" in fixed_paths:
            continue
        node[key] = field_seed(run_seed, k)
        done.append(f"{table}.{key}")
    return done


def _point_text(k: int, values: dict) -> str:
    return f"design point {k} (" + ", ".join(f"{p} = {v!r}" for p, v in values.items()) + ")"


def plan_hash(spec: CampaignSpec, base: dict) -> str:
    """sha256 of the spec and its base scenario (a changed spec is refused on resume)."""
    doc = json.dumps({"spec": spec.data, "scenario": spec.scenario, "base": base}, sort_keys=True, default=str)
    return hashlib.sha256(doc.encode()).hexdigest()


def make_plan(spec: CampaignSpec, max_runs: int = MAX_RUNS) -> Plan:
    """Design, seeds and validated scenario data of every run (nothing runs).

    A spec of more than ``max_runs`` runs is refused first (:func:`~.spec.check_size`), before anything is drawn.
    """
    if spec.tune is not None:
        raise CampaignError("tune: this spec searches with Optuna instead of a design: run it with `auvsync campaign tune SPEC`")
    check_size(spec, max_runs)
    name, base, _ = check_base(spec)
    design_ss, runs_ss = np.random.SeedSequence(spec.seed).spawn(2)
    points = Points(spec, np.random.default_rng(design_ss))
    if not len(points):
        raise CampaignError("design: empty (no design points)")
    runs = Runs(spec, base, name, points, runs_ss)
    n_runs = len(runs)
    for k in range(min(len(points), EAGER_POINTS)):
        _, invalid = runs.point_data(k)
        if invalid:
            raise CampaignError(invalid)
    scenario = runs.point_scenario(0)
    for key in TEST_FIELDS:
        for i, r in enumerate(getattr(spec, key)):
            if r >= n_runs:
                raise CampaignError(f"campaign.{key}[{i}]: run {r} does not exist; the campaign has {n_runs} runs")
    metrics = spec.metrics or (DEFAULT_METRICS + (FLEET_METRICS if scenario.fleet else ()))
    return Plan(spec, base, name, runs, tuple(metrics), len(scenario.vehicles), scenario.fleet, plan_hash(spec, base))


def check_base(spec: CampaignSpec) -> tuple:
    """(name, TOML data, parsed scenario) of the spec's scenario, checked with the experiment overrides and each
    parameter alone (an unknown path is a :class:`CampaignError` naming the parameter)."""
    name, base = scenario_data(spec.scenario)
    try:
        scenario = parse_scenario(_apply(base, spec, {}), name)
    except ScenarioError as err:
        raise CampaignError(f"campaign: the experiment overrides do not fit {name}: {err}") from None
    for p in spec.parameters:  # one parameter at a time: an unknown path is named as the parameter's
        try:
            parse_scenario(_apply(base, spec, {p.path: p.from_unit(0.5)}), name)
        except ScenarioError as err:
            if "unknown field" in str(err) or "must be a table" in str(err):
                raise CampaignError(f'parameters."{p.path}": {err}') from None
    return name, base, scenario
