"""The scenario file: ``[experiment]``, ``[gains]``, ``[controller]``, ``[environment.current]``,
``[sync]``, ``[[formation]]`` and the top level (:class:`ScenarioFile`) with its cross-table rules.

Validate with ``ScenarioFile.model_validate(data, context={"n": <vehicles>, "topology": <bool>})``
(:func:`auvsync_orchestrator.scenario.load.parse_scenario` does): the vehicle count sizes the graphs,
phases and offsets.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal

from pydantic import Discriminator, Field, PlainValidator, Tag, ValidationInfo, WithJsonSchema, model_validator

from auvsync_core.consensus import Graph, GraphError
from auvsync_core.control import Gains as _Gains

from .base import Msg, Seed, Table, fail, key, number, numbers
from .network import Edges, _tag

MASTERS = ("gauss-seidel", "jacobi")
COMPENSATIONS = ("none", "feedforward", "estimate")


#: the longest simulated duration [s] (116 days) and the most steps of a run (a day at 1 ms; at the master's
#: ~10 us per FMU step, hours of wall time): beyond them a run would not end, or its times lose their steps in a float
MAX_STOP_TIME = 1e7
MAX_STEPS = 10**8
_STOP = Msg(rules={"greater_than": "must be > 0, got {number}",
                   "less_than_equal": f"must be at most {MAX_STOP_TIME:g} s (116 days), got {{number}}"})


class Experiment(Table):
    """The experiment: how long, in which steps, with which master algorithm."""

    stop_time: Annotated[float, Field(gt=0, le=MAX_STOP_TIME), _STOP] = number(
        f"simulated duration, > 0, at most {MAX_STOP_TIME:g} s and {MAX_STEPS:g} steps", unit="s")
    step_size: float = number("communication step, > 0", 0.01, gt=0, unit="s")
    master: Literal[MASTERS] = key("gauss-seidel", description=f"co-simulation algorithm: one of {list(MASTERS)}", unit="-")

    @model_validator(mode="after")
    def _steps(self):
        steps = self.stop_time / self.step_size
        if steps > MAX_STEPS:
            raise fail(f"{self.stop_time:g} s in steps of {self.step_size:g} s is {steps:.3g} steps, more than {MAX_STEPS:g}"
                       " (a longer step, or a shorter run)", at="stop_time")
        return self


_G = _Gains()


class GainsTable(Table):
    """The path-following controller's gains, all > 0."""

    k0: float = number("look-ahead curvature gain, eq. (5), > 0", _G.k0, gt=0, unit="m")
    k1: float = number("virtual-target gain, eq. (7), > 0", _G.k1, gt=0, unit="1/s")
    k2: float = number("heading gain, eq. (7), > 0", _G.k2, gt=0, unit="1/s")
    k3: float = number("yaw-rate gain, eq. (13), > 0", _G.k3, gt=0, unit="1/s")
    k4: float = number("surge-speed gain, eq. (18), > 0", _G.k4, gt=0, unit="1/s")


class Controller(Table):
    """What the controller regulates and how it treats a current."""

    speed_reference: Literal["surge", "total"] = key(
        "surge", description='"surge": u -> u_d (eq. (18)); "total": the total speed v_t -> u_d', unit="-")
    current_compensation: Literal[COMPENSATIONS] = key(
        "none", description='"none" (the paper\'s law), "feedforward" (the current is known) or "estimate" (an estimator finds it)', unit="-")
    estimator_k_p: float = number("current estimator's proportional gain, > 0 (estimate only)", 0.4, gt=0, unit="1/s")
    estimator_k_c: float = number("current estimator's integral gain, > 0 (estimate only)", 0.04, gt=0, unit="1/s^2")


_GAUSS_MARKOV_FIELDS = ("mu", "sigma", "speed_min", "speed_max", "seed", "dt")


class _Current(Table):
    speed: float = number("current speed, >= 0 (the mean speed for gauss_markov)", ge=0, unit="m/s")
    direction: float = number("direction the current flows towards, from the x axis", 0.0, unit="rad")
    shear: float = number("linear shear: the speed grows by shear m/s per metre along shear_direction", 0.0, unit="1/s")
    shear_direction: float = number("direction along which the shear grows", 0.0, unit="rad")


class ConstantCurrent(_Current):
    TAG: ClassVar[str] = "constant"
    EXTRA_RULES: ClassVar[dict] = {k: 'only used with model = "gauss_markov"' for k in _GAUSS_MARKOV_FIELDS}
    model: Literal["constant"] = key("constant", description="current model: constant in time", unit="-")


class GaussMarkovCurrent(_Current):
    """A first-order Gauss-Markov speed V' + mu V = w (Fossen 2011, Sec. 8.3.1), clipped to [speed_min, speed_max]."""

    TAG: ClassVar[str] = "gauss_markov"
    model: Literal["gauss_markov"] = key(description="current model: a first-order Gauss-Markov process (Fossen 2011, Sec. 8.3.1)", unit="-")
    mu: float = number("rate of the process, V' + mu V = w, > 0", gt=0, unit="1/s")
    sigma: float = number("noise intensity, >= 0; stationary std sigma / sqrt(2 mu) before clipping", ge=0, unit="m/s^(3/2)")
    speed_min: float = number("least speed of every sample, >= 0, <= speed", 0.0, ge=0, unit="m/s")
    speed_max: float = number("greatest speed of every sample, > 0, >= speed", gt=0, unit="m/s")
    seed: Seed = key(0, description="seed of the process (an integer): same seed, same current", unit="1")
    dt: float = number("time grid of the process, > 0 (linear in between)", 1.0, gt=0, unit="s")

    @model_validator(mode="after")
    def _speed_inside(self):
        if not self.speed_min <= self.speed:
            raise fail(f"must be <= speed = {self.speed!r}, got {self.speed_min!r}", at="speed_min")
        if not self.speed <= self.speed_max:
            raise fail(f"must be >= speed = {self.speed!r}, got {self.speed_max!r}", at="speed_max")
        return self


CurrentTable = Annotated[
    Annotated[ConstantCurrent, Tag("constant")] | Annotated[GaussMarkovCurrent, Tag("gauss_markov")],
    Discriminator(_tag("model", "constant")),
]


class Environment(Table):
    """The sea the vehicles move in."""

    current: CurrentTable | None = key(None, description="a horizontal current in the inertial frame (default: still water)", unit="-")


def _adjacency(matrix: Any, info: ValidationInfo) -> Graph:
    n = (info.context or {}).get("n", 0)
    if not isinstance(matrix, list) or not all(isinstance(row, list) for row in matrix):
        raise fail("must be a list of rows")
    if len(matrix) != n:
        raise fail(f"a {len(matrix)} x {len(matrix)} matrix for {n} vehicles; the vehicle count must match the graph")
    for i, row in enumerate(matrix):
        for j, a in enumerate(row):
            try:
                finite = not isinstance(a, bool) and isinstance(a, (int, float)) and math.isfinite(float(a))
            except OverflowError:  # an integer beyond the largest float
                finite = False
            if not finite:
                raise fail(f"must be a finite number, got {a!r}", at=[i, j])
    try:
        return Graph.from_adjacency(matrix)
    except GraphError as err:
        raise fail(str(err)) from None


_MATRIX = {"type": "array", "items": {"type": "array", "items": {"type": "number", "minimum": 0}}}


class Sync(Table):
    """Synchronisation of the fleet (eq. (21)): the communication graph and a safety distance."""

    edges: Edges = key(None, description="undirected links [i, j] or [i, j, weight] between vehicle numbers 1..N (weights dimensionless)", unit="-")
    adjacency: Annotated[Any, PlainValidator(_adjacency), WithJsonSchema(_MATRIX)] = key(
        None, description="or the graph as a symmetric N x N matrix of weights with a zero diagonal (dimensionless)", unit="1")
    safety_distance: float | None = number("distance below which two vehicles are reported as too close, > 0", None, gt=0, unit="m")

    @model_validator(mode="before")
    @classmethod
    def _a_fleet(cls, data, info: ValidationInfo):
        n = (info.context or {}).get("n", 0)
        if n < 2:
            raise fail(f"synchronisation needs at least 2 vehicles, got {n}")
        if isinstance(data, dict) and not (info.context or {}).get("topology") and ("edges" in data) == ("adjacency" in data):
            raise fail("give the graph as exactly one of 'edges' (list of [i, j]) or 'adjacency' (N x N matrix)")
        return data

    @model_validator(mode="after")
    def _connected(self):
        for name in ("edges", "adjacency"):
            graph = getattr(self, name)
            if graph is not None:
                try:
                    graph.check_connected()
                except GraphError as err:
                    raise fail(str(err), at=name) from None
        return self


class FormationPhase(Table):
    """One phase of the formation schedule."""

    t_start: float = number("start of the phase, >= 0; the first phase starts at 0", ge=0, unit="s")
    offsets: numbers("n") = key(description="formation offset of each vehicle, one per vehicle", unit="xi/rho")
    transition: float = number("duration of the quintic blend from the previous offsets, >= 0", 0.0, ge=0, unit="s")
