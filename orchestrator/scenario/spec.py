"""The scenario as the rest of auvsync sees it: frozen dataclasses, and what is derived from them.

:func:`auvsync_orchestrator.scenario.parse_scenario` builds these from a validated file
(:mod:`.models`); :func:`ring_fleet` builds one without a file (scaling runs).
"""

from __future__ import annotations

from dataclasses import dataclass

from auvsync_core.consensus import Graph, SpeedBand
from auvsync_core.control import Gains
from auvsync_core.current import CurrentModel
from auvsync_core.formation import offsets_at
from auvsync_core.network import NetworkConfig, links_from_edges
from auvsync_core.paths import Circle, Line, Offset
from auvsync_core.vehicle_model import NO_LIMITS, PARAMETER_SETS, ActuatorLimits, VehicleParameters

from .errors import ScenarioError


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
    #: the fleet's network (:mod:`.models.network`); "ideal" when the scenario has no [network]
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


def vehicle_params(scenario: Scenario, spec: VehicleSpec) -> VehicleParameters:
    """The coefficients of one vehicle (its own [vehicles.model], else the scenario's)."""
    return spec.model if spec.model is not None else scenario.vehicle


def vehicle_limits(scenario: Scenario, spec: VehicleSpec) -> ActuatorLimits:
    """The actuator limits of one vehicle (its own, else the scenario's)."""
    return spec.limits if spec.limits is not None else scenario.limits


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
