"""Scenarios: TOML files parsed into typed, validated objects.

A scenario names its experiment, the vehicle model, the controller gains and
the vehicles (initial state, path, desired speed).  Built-in scenarios are
TOML files in ``orchestrator/scenario/builtin/`` and are loaded by name.  Every
error names the field it is about (``vehicles[0].path.R: must be > 0``) and
is raised as :class:`ScenarioError`; unknown fields are errors too, with a
suggestion when a known field is close.  Nothing in a scenario is evaluated
as code.  The format is documented in the README.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

from auvsync_core.consensus import Graph, GraphError, SpeedBand, check_bands
from auvsync_core.control import Gains
from auvsync_core.current import MODELS as CURRENT_MODELS
from auvsync_core.current import CurrentModel
from auvsync_core.formation import Phase, check_schedule, offsets_at
from auvsync_core.network import NetworkConfig, links_from_edges
from auvsync_core.paths import Circle, Line, Offset, Polynomial
from auvsync_core.vehicle_model import LIMIT_PRESETS, NO_LIMITS, PARAMETER_SETS, ActuatorLimits, VehicleParameters

from .network import SEED_RANGE, parse_network
from .survey import SURVEY_PATHS as _SURVEY_PATHS
from .survey import survey_path

MASTERS = ("gauss-seidel", "jacobi")


class ScenarioError(ValueError):
    """A scenario is invalid; the message names the field."""


#: Largest scenario file read [bytes]: the biggest fleets are a few hundred kB.
MAX_SCENARIO_BYTES = 16 * 1024 * 1024


def did_you_mean(word, choices) -> str:
    """" (did you mean 'x'?)" for the closest of ``choices`` to a misspelt ``word``, or "".

    A close match (difflib's ratio >= 0.6) is named alone; failing that, the
    few names at ratio >= 0.4 (``kk`` -> ``k0`` ... ``k4``), since a short key
    has no close match by that ratio.
    """
    if not isinstance(word, str) or len(word) >= 100:
        return ""
    names = [c for c in choices if isinstance(c, str)]
    near = difflib.get_close_matches(word, names, n=1) or sorted(difflib.get_close_matches(word, names, n=5, cutoff=0.4))
    if not near:
        return ""
    return f" (did you mean {near[0]!r}?)" if len(near) == 1 else " (did you mean one of " + ", ".join(map(repr, near)) + "?)"


def _show(value) -> str:
    """A value for an error message: its repr, shortened (a field may hold a huge number or string)."""
    try:
        text = repr(value)
    except ValueError:  # an integer too long to print (Python's int_max_str_digits)
        return "an integer of more than 4300 digits"
    return text if len(text) <= 60 else f"{text[:40]}... ({len(text)} characters)"


def _as_float(value, where: str) -> float:
    try:
        return float(value)
    except OverflowError:
        raise ScenarioError(f"{where}: must be a finite number, got an integer too large for a float ({_show(value)})") from None


class _Table:
    """A TOML table being read, which knows where it is and what was read."""

    def __init__(self, data, where: str):
        if not isinstance(data, dict):
            raise ScenarioError(f"{where or 'scenario'}: must be a table, got {type(data).__name__} {_show(data)}")
        self.data = data
        self.where = where
        self.read = set()
        self.known = set()

    def _path(self, key) -> str:
        return f"{self.where}.{key}" if self.where else key

    def has(self, key) -> bool:
        return key in self.data

    def raw(self, key, default=...):
        self.known.add(key)
        if key not in self.data:
            if default is ...:
                near = [k for k in self.data if isinstance(k, str) and len(k) < 100 and k not in self.known]
                hint = difflib.get_close_matches(key, near, n=1)
                extra = f" (there is an unknown field {hint[0]!r}: misspelt?)" if hint else ""
                raise ScenarioError(f"{self._path(key)}: missing{extra}")
            return default
        self.read.add(key)
        return self.data[key]

    def number(self, key, default=..., positive=False, nonnegative=False) -> float:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{self._path(key)}: must be a number, got {_show(value)}")
        value = _as_float(value, self._path(key))
        if not math.isfinite(value):
            raise ScenarioError(f"{self._path(key)}: must be finite, got {value!r}")
        if positive and not value > 0.0:
            raise ScenarioError(f"{self._path(key)}: must be > 0, got {value!r}")
        if nonnegative and value < 0.0:
            raise ScenarioError(f"{self._path(key)}: must be >= 0, got {value!r}")
        return value

    def integer(self, key, default=..., choices=None, minimum=None, maximum=None, why="") -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{self._path(key)}: must be an integer, got {_show(value)}")
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            span = f"in {minimum}..{maximum}" if minimum is not None and maximum is not None else (
                f">= {minimum}" if minimum is not None else f"<= {maximum}")
            raise ScenarioError(f"{self._path(key)}: must be an integer {span}{why}, got {_show(value)}")
        if choices is not None and value not in choices:
            raise ScenarioError(f"{self._path(key)}: must be one of {list(choices)}, got {_show(value)}")
        return value

    def string(self, key, default=..., choices=None) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise ScenarioError(f"{self._path(key)}: must be a string, got {_show(value)}")
        if choices is not None and value not in choices:
            raise ScenarioError(f"{self._path(key)}: unknown value {_show(value)}{did_you_mean(value, choices)}; expected one of {list(choices)}")
        return value

    def numbers(self, key, default=..., length=None) -> tuple:
        value = self.raw(key, default)
        if not isinstance(value, list):
            raise ScenarioError(f"{self._path(key)}: must be a list of numbers, got {_show(value)}")
        if length is not None and len(value) != length:
            raise ScenarioError(f"{self._path(key)}: must have {length} entries, got {len(value)}")
        out = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(_as_float(item, f"{self._path(key)}[{i}]")):
                raise ScenarioError(f"{self._path(key)}[{i}]: must be a finite number, got {_show(item)}")
            out.append(float(item))
        return tuple(out)

    def table(self, key, default=...) -> "_Table":
        value = self.raw(key, default)
        return _Table(value, self._path(key))

    def tables(self, key) -> list:
        value = self.raw(key)
        if not isinstance(value, list) or not value:
            raise ScenarioError(f"{self._path(key)}: must be a non-empty array of tables ([[{key}]])")
        return [_Table(v, f"{self._path(key)}[{i}]") for i, v in enumerate(value)]

    def done(self) -> None:
        """Every key must have been read: the rest are unknown (often misspelt) fields."""
        for key in self.data:
            if key not in self.read:
                extra = did_you_mean(key, sorted(self.known))
                raise ScenarioError(f"{self._path(key if len(key) <= 60 else key[:40] + '...')}: unknown field{extra}")


@dataclass(frozen=True)
class Experiment:
    stop_time: float
    step_size: float
    master: str = "gauss-seidel"


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle: initial state, path, initial virtual target and desired speed."""

    name: str
    x0: float
    y0: float
    psi0: float
    u0: float
    v0: float
    r0: float
    path: object
    lambda0: float
    #: constant desired surge speed [m/s] (used when there is no synchronisation)
    u_d: float
    #: synchronisation only: normalisation length rho [m], normalised speed
    #: band [1/s] and constant formation offset (units of xi / rho)
    rho: float = 1.0
    speed_band: tuple | None = None
    formation_offset: float = 0.0
    #: [vehicles.model]: this vehicle's own coefficients and limits (None: the scenario's)
    model: VehicleParameters | None = None
    limits: ActuatorLimits | None = None

    @property
    def xi0(self) -> float:
        """Arc length of the base curve from lambda = 0 to lambda0 [m] (the synchronised coordinate)."""
        return base_arc_length(self.path, self.lambda0)


@dataclass(frozen=True)
class SyncSpec:
    """The consensus block: graph, bands per vehicle, optional formation schedule."""

    graph: Graph
    bands: tuple
    schedule: tuple = ()
    #: distance [m] below which two vehicles are reported as too close (None: no check)
    safety_distance: float | None = None


@dataclass(frozen=True)
class Scenario:
    name: str
    experiment: Experiment
    vehicle: VehicleParameters
    gains: Gains
    vehicles: tuple
    description: str = ""
    source: str = ""
    #: "surge" (u -> u_d, eq. (18)) or "total" (v_t -> u_d)
    speed_reference: str = "surge"
    sync: SyncSpec | None = None
    #: the fleet's network (:mod:`orchestrator.network_table`); "ideal" when the scenario has no [network]
    network: NetworkConfig | None = None
    #: [environment.current] (None: still water)
    current: CurrentModel | None = None
    #: [controller] current_compensation: "none", "feedforward" or "estimate"
    current_compensation: str = "none"
    #: [controller] estimator_k_p [1/s], estimator_k_c [1/s^2]
    estimator_gains: tuple = (0.4, 0.04)
    #: [vehicle_model.limits] (NO_LIMITS: ideal actuators)
    limits: ActuatorLimits = NO_LIMITS

    @property
    def fleet(self) -> bool:
        return self.sync is not None


_PATH_FIELDS = {
    "line": ("x0", "y0", "chi"),
    "circle": ("x_c", "y_c", "R", "direction", "theta0"),
    "polynomial": ("a", "b"),
    "waypoints": ("points", "turn_radius"),
    "lawnmower": ("x0", "y0", "heading", "lanes", "lane_spacing", "lane_length", "turn_radius", "side"),
    "spline": ("points",),
    "lissajous": ("x_c", "y_c", "A", "B", "a", "b", "phase"),
}


def _path(t: _Table):
    kind = t.string("type", choices=tuple(_PATH_FIELDS))
    try:
        if kind == "line":
            base = Line(t.number("x0", 0.0), t.number("y0", 0.0), t.number("chi", 0.0))
        elif kind == "circle":
            R = t.number("R", positive=True)
            base = Circle(t.number("x_c", 0.0), t.number("y_c", 0.0), R, t.integer("direction", 1, choices=(1, -1)), t.number("theta0", 0.0))
        elif kind in _SURVEY_PATHS:
            base = survey_path(t, kind)
        else:
            a = t.numbers("a")
            b = t.numbers("b")
            if len(a) > 5 or len(b) > 5:
                raise ScenarioError(f"{t.where}: a and b take at most 5 coefficients each (the controller FMU's polynomial)")
            base = Polynomial(a, b)
        offset = t.number("offset", 0.0)
        path = Offset(base, offset) if offset != 0.0 else base
    except ValueError as err:
        if isinstance(err, ScenarioError):
            raise
        raise ScenarioError(f"{t.where}: {err}") from None
    t.done()
    return path


def _vehicle_model(t: _Table) -> VehicleParameters:
    name = t.string("parameter_set", "REMUS100_PRESTERO2001", choices=tuple(PARAMETER_SETS))
    params = PARAMETER_SETS[name]
    if t.has("coefficients"):
        params = _coefficients(t.table("coefficients"), params, name)
    t.done()
    return params


def _coefficients(c: _Table, params: VehicleParameters, name: str) -> VehicleParameters:
    allowed = params.coefficients()
    updates = {}
    for key in list(c.data):
        if key not in allowed:
            raise ScenarioError(f"{c.where}.{key}: unknown coefficient{did_you_mean(key, allowed)}")
        updates[key] = c.number(key)
    try:
        return replace(params, name=f"{name}+overrides", **updates)
    except ValueError as err:
        raise ScenarioError(f"{c.where}: {err}") from None


def _gains(t: _Table) -> Gains:
    defaults = Gains()
    values = {}
    for name in ("k0", "k1", "k2", "k3", "k4"):
        values[name] = t.number(name, getattr(defaults, name), positive=True)
    t.done()
    return Gains(**values)


def parse_scenario(data: dict, name: str, source: str = "") -> Scenario:
    """Validate a scenario given as a TOML document (a dict)."""
    top = _Table(data, "")
    description = top.string("description", "")
    e = top.table("experiment")
    experiment = Experiment(
        stop_time=e.number("stop_time", positive=True),
        step_size=e.number("step_size", 0.01, positive=True),
        master=e.string("master", "gauss-seidel", choices=MASTERS),
    )
    e.done()
    vm = top.table("vehicle_model", {})
    limits = _limits(vm.table("limits"), NO_LIMITS) if vm.has("limits") else NO_LIMITS
    vehicle = _vehicle_model(vm)
    gains = _gains(top.table("gains", {}))
    vehicles = []
    for v in top.tables("vehicles"):
        name_v = v.string("name", f"auv{len(vehicles) + 1}")
        if not name_v.isidentifier():
            raise ScenarioError(f"{v.where}.name: must be an identifier (letters, digits, _), got {name_v!r}")
        spec = VehicleSpec(
            name=name_v,
            x0=v.number("x0"),
            y0=v.number("y0"),
            psi0=v.number("psi0"),
            u0=v.number("u0"),
            v0=v.number("v0", 0.0),
            r0=v.number("r0", 0.0),
            path=_path(v.table("path")),
            lambda0=v.number("lambda0", 0.0),
            u_d=v.number("u_d", 1.0, positive=True),
            rho=v.number("rho", 1.0, positive=True),
            speed_band=v.numbers("speed_band", None, length=2) if v.has("speed_band") else None,
            formation_offset=v.number("formation_offset", 0.0),
        )
        if v.has("model"):
            model, own_limits = _vehicle_override(v.table("model"), vehicle, limits)
            spec = replace(spec, model=model, limits=own_limits)
        if spec.u0 * spec.u0 + spec.v0 * spec.v0 <= 0.0:
            raise ScenarioError(f"{v.where}: u0 and v0 are both zero; the controller needs a moving vehicle (v_t > 0)")
        vehicles.append(spec)
        v.done()
    names = [v.name for v in vehicles]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ScenarioError(f"vehicles: names must be unique, repeated: {repeated}")
    c = top.table("controller", {})
    speed_reference = c.string("speed_reference", "surge", choices=("surge", "total"))
    compensation = c.string("current_compensation", "none", choices=COMPENSATIONS)
    estimator_gains = (c.number("estimator_k_p", 0.4, positive=True), c.number("estimator_k_c", 0.04, positive=True))
    c.done()
    current = _environment(top.table("environment")) if top.has("environment") else None
    network_data = top.data.get("network")
    topology = isinstance(network_data, dict) and "topology" in network_data
    sync = _sync(top.table("sync"), vehicles, top, topology) if top.has("sync") else None
    network = None
    if sync is not None:
        network, union = parse_network(top.table("network", {}), len(vehicles), sync.graph, ScenarioError)
        sync = replace(sync, graph=union)
    elif top.has("network"):
        raise ScenarioError("network: a network needs a fleet with a [sync] table")
    if sync is None:
        for k, v in enumerate(vehicles):
            if v.speed_band is not None:
                raise ScenarioError(f"vehicles[{k}].speed_band: only used with a [sync] table, and there is none")
        if top.has("formation"):
            raise ScenarioError("formation: a formation schedule needs a [sync] table")
    top.done()
    return Scenario(name, experiment, vehicle, gains, tuple(vehicles), description, source, speed_reference, sync, network,
                    current=current, current_compensation=compensation, estimator_gains=estimator_gains, limits=limits)


# --- the sea and the vehicles as they are (issue 8) ---------------------------

COMPENSATIONS = ("none", "feedforward", "estimate")
_LIMIT_FIELDS = ("F_min", "F_max", "Gamma_max", "tau_F", "tau_Gamma")
_GAUSS_MARKOV_FIELDS = ("mu", "sigma", "speed_min", "speed_max", "seed", "dt")


def _limits(t: _Table, base: ActuatorLimits) -> ActuatorLimits:
    """[...limits]: a preset and/or values (on top of ``base``); F_min may be negative (reverse thrust)."""
    if t.has("preset"):
        start = LIMIT_PRESETS[t.string("preset", choices=tuple(LIMIT_PRESETS))]
    else:
        start = base
        if not any(t.has(k) for k in _LIMIT_FIELDS):
            raise ScenarioError(f"{t.where}: give a preset ({list(LIMIT_PRESETS)}) or at least one of {list(_LIMIT_FIELDS)}")
    values = {}
    for key in _LIMIT_FIELDS:
        if t.has(key):
            if key == "F_min":
                values[key] = t.number(key)
            elif key in ("F_max", "Gamma_max"):
                values[key] = t.number(key, positive=True)
            else:
                values[key] = t.number(key, nonnegative=True)
        else:
            t.known.add(key)
    t.done()
    F_min = values.get("F_min", start.F_min)
    F_max = values.get("F_max", start.F_max)
    if not F_min < F_max:
        raise ScenarioError(f"{t.where}.F_min: must be < F_max = {F_max!r}, got {F_min!r}")
    name = start.name if not values else f"{start.name or 'custom'}+overrides"
    return replace(start, name=name, **values)


def _vehicle_override(t: _Table, params: VehicleParameters, limits: ActuatorLimits):
    """[vehicles.model]: parameter_set, coefficients and limits of one vehicle, on top of the scenario's."""
    if t.has("parameter_set"):
        name = t.string("parameter_set", choices=tuple(PARAMETER_SETS))
        params = PARAMETER_SETS[name]
    else:
        name = params.name
    if t.has("coefficients"):
        params = _coefficients(t.table("coefficients"), params, name)
    if t.has("limits"):
        limits = _limits(t.table("limits"), limits)
    t.done()
    return params, limits


def _environment(t: _Table) -> CurrentModel | None:
    t.known.add("current")
    current = _current(t.table("current")) if t.has("current") else None
    t.done()
    return current


def _current(t: _Table) -> CurrentModel:
    model = t.string("model", "constant", choices=CURRENT_MODELS)
    values = {
        "model": model,
        "speed": t.number("speed", nonnegative=True),
        "direction": t.number("direction", 0.0),
        "shear": t.number("shear", 0.0),
        "shear_direction": t.number("shear_direction", 0.0),
    }
    if model == "gauss_markov":
        values.update(
            mu=t.number("mu", positive=True),
            sigma=t.number("sigma", nonnegative=True),
            speed_min=t.number("speed_min", 0.0, nonnegative=True),
            speed_max=t.number("speed_max", positive=True),
            seed=t.integer("seed", 0, **SEED_RANGE),
            dt=t.number("dt", 1.0, positive=True),
        )
        if not values["speed_min"] <= values["speed"]:
            raise ScenarioError(f"{t.where}.speed_min: must be <= speed = {values['speed']!r}, got {values['speed_min']!r}")
        if not values["speed"] <= values["speed_max"]:
            raise ScenarioError(f"{t.where}.speed_max: must be >= speed = {values['speed']!r}, got {values['speed_max']!r}")
    else:
        for key in _GAUSS_MARKOV_FIELDS:
            if t.has(key):
                raise ScenarioError(f"{t.where}.{key}: only used with model = \"gauss_markov\"")
    t.done()
    try:
        return CurrentModel(**values)
    except ValueError as err:
        raise ScenarioError(f"{t.where}: {err}") from None


def vehicle_params(scenario: Scenario, spec: VehicleSpec) -> VehicleParameters:
    """The coefficients of one vehicle (its own [vehicles.model], else the scenario's)."""
    return spec.model if spec.model is not None else scenario.vehicle


def vehicle_limits(scenario: Scenario, spec: VehicleSpec) -> ActuatorLimits:
    """The actuator limits of one vehicle (its own, else the scenario's)."""
    return spec.limits if spec.limits is not None else scenario.limits


def _edge_graph(t: _Table, key: str, n: int) -> Graph:
    """``t.key``: a list of [i, j] or [i, j, weight] with vehicle numbers 1..n, as a Graph (every error names the field)."""
    where = t._path(key)
    edges = t.raw(key)
    if not isinstance(edges, list) or not all(isinstance(e, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in e) for e in edges):
        raise ScenarioError(f"{where}: must be a list of [i, j] pairs of vehicle numbers 1..{n}")
    for k, e in enumerate(edges):
        if len(e) >= 2 and not all(isinstance(x, int) or (math.isfinite(x) and x.is_integer()) for x in e[:2]):
            raise ScenarioError(f"{where}[{k}]: vehicle numbers must be integers, got {_show(e)}")
        if len(e) > 2 and not math.isfinite(_as_float(e[2], f"{where}[{k}][2]")):
            raise ScenarioError(f"{where}[{k}][2]: the weight must be a finite number, got {_show(e[2])}")
    try:
        return Graph.from_edges(n, [tuple(int(x) if i < 2 else float(x) for i, x in enumerate(e)) for e in edges])
    except GraphError as err:
        raise ScenarioError(f"{where}: {err}") from None


def _sync(t: _Table, vehicles, top: _Table, topology: bool = False) -> SyncSpec:
    n = len(vehicles)
    if n < 2:
        raise ScenarioError(f"{t.where}: synchronisation needs at least 2 vehicles, got {n}")
    graph = None
    from_topology = topology and not (t.has("edges") or t.has("adjacency"))  # the graph is [[network.topology]]'s
    if not from_topology and t.has("edges") == t.has("adjacency"):
        raise ScenarioError(f"{t.where}: give the graph as exactly one of 'edges' (list of [i, j]) or 'adjacency' (N x N matrix)")
    try:
        if from_topology:
            pass
        elif t.has("edges"):
            where = f"{t.where}.edges"
            graph = _edge_graph(t, "edges", n)
        else:
            where = f"{t.where}.adjacency"
            matrix = t.raw("adjacency")
            if not isinstance(matrix, list) or not all(isinstance(row, list) for row in matrix):
                raise ScenarioError(f"{where}: must be a list of rows")
            if len(matrix) != n:
                raise ScenarioError(f"{where}: a {len(matrix)} x {len(matrix)} matrix for {n} vehicles; the vehicle count must match the graph")
            for i, row in enumerate(matrix):
                for j, a in enumerate(row):
                    if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(float(a)):
                        raise ScenarioError(f"{where}[{i}][{j}]: must be a finite number, got {a!r}")
            graph = Graph.from_adjacency(matrix)
        if graph is not None:
            graph.check_connected()
    except GraphError as err:
        raise ScenarioError(f"{where}: {err}") from None
    bands = []
    for k, v in enumerate(vehicles):
        if v.speed_band is None:
            raise ScenarioError(f"vehicles[{k}].speed_band: missing ([u_min, u_max] of the normalised speed, 1/s)")
        band = SpeedBand(*v.speed_band)
        if not band.u_min < band.u_max:
            raise ScenarioError(f"vehicles[{k}].speed_band: needs u_min < u_max, got {list(v.speed_band)}")
        bands.append(band)
    try:
        check_bands(bands)
    except ValueError as err:
        raise ScenarioError(f"vehicles[*].speed_band: {err}") from None
    safety = t.number("safety_distance", positive=True) if t.has("safety_distance") else None
    t.done()
    schedule = ()
    if top.has("formation"):
        phases = []
        for ph in top.tables("formation"):
            phases.append(Phase(ph.number("t_start", nonnegative=True), ph.numbers("offsets", length=n), ph.number("transition", 0.0, nonnegative=True)))
            ph.done()
        try:
            check_schedule(phases, n)
        except ValueError as err:
            raise ScenarioError(f"formation: {err}") from None
        schedule = tuple(phases)
    return SyncSpec(graph, tuple(bands), schedule, safety_distance=safety)


def builtin_names() -> list:
    folder = resources.files("orchestrator.scenario") / "builtin"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path."""
    path = Path(name_or_path)
    if name_or_path in builtin_names():
        text = (resources.files("orchestrator.scenario") / "builtin" / f"{name_or_path}.toml").read_text()
        source = f"built-in:{name_or_path}"
        name = name_or_path
    elif path.suffix == ".toml" or path.exists():
        text = _read_scenario_file(path)
        source = str(path)
        name = path.stem
    else:
        extra = did_you_mean(name_or_path, builtin_names())
        raise ScenarioError(f"scenario {name_or_path!r}: no built-in scenario of that name{extra} and no such file; built-in: {builtin_names()}")
    try:
        data = tomllib.loads(text)
    except ValueError as err:  # TOMLDecodeError, or an integer of more than 4300 digits
        raise ScenarioError(f"{source}: not valid TOML: {' '.join(str(err).split())}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: not valid TOML for a scenario: nested too deeply") from None
    return parse_scenario(data, name, source)


def _read_scenario_file(path: Path) -> str:
    """The text of a scenario file, or a ScenarioError saying what the file is not."""
    if path.is_dir():
        raise ScenarioError(f"scenario file {path} is a folder, not a file")
    if not path.is_file():
        raise ScenarioError(f"scenario file {path} does not exist" if not path.exists() else f"scenario file {path} is not a regular file")
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise ScenarioError(f"scenario file {path}: {size} bytes, too large for a scenario (at most {MAX_SCENARIO_BYTES})")
        data = path.read_bytes()
    except OSError as err:
        raise ScenarioError(f"scenario file {path} cannot be read: {err.strerror or err}") from None
    if b"\x00" in data:
        raise ScenarioError(f"{path}: a binary file (it holds NUL bytes), not a TOML scenario")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start}), so not a TOML scenario") from None


def formation_offsets(scenario):
    """f(t) -> offsets followed by their rates, one per vehicle (constant or scheduled)."""
    if scenario.sync.schedule:
        phases = scenario.sync.schedule
        return lambda t: sum(offsets_at(t, phases), [])
    constant = [v.formation_offset for v in scenario.vehicles] + [0.0] * len(scenario.vehicles)
    return lambda t: constant


def base_arc_length(path, lam: float) -> float:
    """Arc length of a path's base curve (the path itself unless it is an offset) from 0 to lam [m]."""
    base = path
    while isinstance(base, Offset):
        base = base.base
    if isinstance(base, (Line, Circle)) or base.kind == "waypoints":  # arc-length parameterised
        return float(lam)
    from scipy.integrate import quad

    value, _ = quad(lambda l: base.at(l).sigma, 0.0, lam, epsabs=1e-12, epsrel=1e-12, limit=200)
    return float(value)


def ring_fleet(n: int, stop_time: float, step_size: float = 0.01) -> Scenario:
    """A generated fleet for scaling runs: n vehicles on parallel lines 6 m apart, ring graph.

    Each vehicle starts 1 m left of its line, slightly out of step with its
    neighbours, heading 0.2 rad off the line at 1 m/s; speed band [0.5, 1.5] m/s.
    """
    if n < 2:
        raise ScenarioError(f"a ring fleet needs at least 2 vehicles, got {n}")
    vehicles = tuple(
        VehicleSpec(name=f"v{i + 1}", x0=0.3 * (i % 5), y0=6.0 * i + 1.0, psi0=0.2, u0=1.0, v0=0.0, r0=0.0,
                    path=Line(0.0, 6.0 * i, 0.0), lambda0=0.0, u_d=1.0, rho=1.0, speed_band=(0.5, 1.5))
        for i in range(n)
    )
    graph = Graph.ring(n)
    sync = SyncSpec(graph, tuple(SpeedBand(0.5, 1.5) for _ in range(n)))
    network = NetworkConfig(links=links_from_edges((i + 1, j + 1, w) for i, j, w in graph.weights))
    return Scenario(f"ring{n}", Experiment(stop_time, step_size), PARAMETER_SETS["REMUS100_PRESTERO2001"], Gains(),
                    vehicles, f"{n} vehicles on parallel lines, ring graph", "generated", "total", sync, network)


def is_networked(scenario) -> bool:
    """A fleet whose vehicles exchange packets (not the paper's ideal network)."""
    return scenario.fleet and scenario.network is not None and scenario.network.mac != "ideal"
