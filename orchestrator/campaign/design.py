"""From a spec to the list of runs: design points, seeds, validated scenario data.

* **Design.**  ``grid``: the product of the parameters' values (the first
  parameter varies slowest); a distribution in a grid gets one independent
  draw per point.  ``random``, ``lhs`` and ``sobol`` (``scipy.stats.qmc``)
  draw ``n`` points in the unit cube, mapped through each parameter's
  inverse CDF (a list or range: its values equally likely).
* **Seeds.**  One numpy ``SeedSequence(seed)`` is the root; its first child
  drives the design draws, its second spawns one child per run.  A run's
  ``seed`` is its child's first 32-bit word; the scenario's random parts get
  seeds derived from it through :data:`SEED_FIELDS` (:func:`field_seed`:
  31 bits, the range an FMU's Integer holds).
* **Validation.**  Every run's scenario data is checked by
  :func:`orchestrator.scenario.parse_scenario` before anything runs; a
  failure names the parameter (unknown path) or the design point (a value
  the scenario rejects) and the field.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..scenario import ScenarioError, builtin_names, parse_scenario
from .paths import PathError, set_path
from .spec import DEFAULT_METRICS, FLEET_METRICS, MAX_RUNS, TEST_FIELDS, CampaignError, CampaignSpec, check_size

#: Where a run's seed goes in the scenario: (table, key).  A seed is set only
#: when the scenario has that table (a scenario without packet losses or a
#: current has nothing random to seed), and never over a value the campaign's
#: parameters set.  Field k gets :func:`field_seed` (run seed, k), so the
#: streams of different fields are independent.  These are every seed field a
#: scenario has (``orchestrator.scenario.network.SEED_RANGE`` bounds them).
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


@dataclass(frozen=True)
class Plan:
    spec: CampaignSpec
    base: dict
    scenario_name: str
    runs: tuple
    metrics: tuple
    n_vehicles: int
    fleet: bool
    #: sha256 of the spec and the base scenario: a changed spec is refused on resume
    spec_hash: str


def scenario_data(name_or_path: str) -> tuple:
    """(name, TOML data) of a built-in scenario or a scenario file."""
    if name_or_path in builtin_names():
        text = (resources.files("orchestrator.scenario") / "builtin" / f"{name_or_path}.toml").read_text()
        name = name_or_path
    else:
        path = Path(name_or_path)
        text = path.read_text()
        name = path.stem
    try:
        return name, tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CampaignError(f"campaign.scenario: {name_or_path} is not valid TOML: {err}") from None


def design_points(spec: CampaignSpec, rng: np.random.Generator) -> list:
    """A list of {path: value} dicts, one per design point."""
    params = spec.parameters
    if spec.method == "grid":
        discrete = [p for p in params if p.discrete]
        points = []
        for combo in itertools.product(*(p.values for p in discrete)):
            chosen = dict(zip((p.path for p in discrete), combo))
            points.append({p.path: chosen[p.path] if p.discrete else p.from_unit(float(rng.random())) for p in params})
        return points
    d = len(params)
    if spec.method == "random" or d == 0:
        unit = rng.random((spec.n, d))
    else:
        from scipy.stats import qmc

        engine = qmc.LatinHypercube if spec.method == "lhs" else qmc.Sobol
        try:
            sampler = engine(d, rng=rng)
        except TypeError:  # scipy < 1.15 calls it seed
            sampler = engine(d, seed=rng)
        unit = sampler.random(spec.n)
    return [{p.path: p.from_unit(float(u)) for p, u in zip(params, row)} for row in unit]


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


def _hash(spec: CampaignSpec, base: dict) -> str:
    doc = json.dumps({"spec": spec.data, "scenario": spec.scenario, "base": base}, sort_keys=True, default=str)
    return hashlib.sha256(doc.encode()).hexdigest()


def make_plan(spec: CampaignSpec, max_runs: int = MAX_RUNS) -> Plan:
    """Design, seeds and validated scenario data of every run (nothing runs).

    A spec of more than ``max_runs`` runs is refused first (:func:`~.spec.check_size`), before anything is drawn.
    """
    check_size(spec, max_runs)
    name, base = scenario_data(spec.scenario)
    try:
        parse_scenario(_apply(base, spec, {}), name)
    except ScenarioError as err:
        raise CampaignError(f"campaign: the experiment overrides do not fit {name}: {err}") from None
    for p in spec.parameters:  # one parameter at a time: an unknown path is named as the parameter's
        try:
            parse_scenario(_apply(base, spec, {p.path: p.from_unit(0.5)}), name)
        except ScenarioError as err:
            if "unknown field" in str(err) or "must be a table" in str(err):
                raise CampaignError(f'parameters."{p.path}": {err}') from None
    design_ss, runs_ss = np.random.SeedSequence(spec.seed).spawn(2)
    points = design_points(spec, np.random.default_rng(design_ss))
    if not points:
        raise CampaignError("design: empty (no design points)")
    n_runs = len(points) * spec.repetitions
    seeds = [int(s.generate_state(1, np.uint32)[0]) for s in runs_ss.spawn(n_runs)]
    runs, scenario = [], None
    fixed = {p.path for p in spec.parameters}
    for k, values in enumerate(points):
        data = _apply(base, spec, values)
        try:
            scenario = parse_scenario(data, name)
        except ScenarioError as err:
            raise CampaignError(f"{_point_text(k, values)}: {err}") from None
        for rep in range(spec.repetitions):
            index = k * spec.repetitions + rep
            run_data = copy.deepcopy(data)
            if apply_seeds(run_data, seeds[index], fixed):
                try:
                    parse_scenario(run_data, name)
                except ScenarioError as err:
                    raise CampaignError(f"{_point_text(k, values)}, repetition {rep}: {err}") from None
            runs.append(Run(index, f"r{index:06d}", k, rep, seeds[index], dict(values), run_data))
    for key in TEST_FIELDS:
        for i, r in enumerate(getattr(spec, key)):
            if r >= n_runs:
                raise CampaignError(f"campaign.{key}[{i}]: run {r} does not exist; the campaign has {n_runs} runs")
    metrics = spec.metrics or (DEFAULT_METRICS + (FLEET_METRICS if scenario.fleet else ()))
    return Plan(spec, base, name, tuple(runs), tuple(metrics), len(scenario.vehicles), scenario.fleet, _hash(spec, base))
