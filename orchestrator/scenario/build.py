"""A validated scenario file (:mod:`.models`) built into the dataclasses of :mod:`.spec`.

What is left here are the rules of the objects built (auvsync_core's): a path's
geometry, a current's consistency, coefficients, the network's joint settings
(:meth:`~auvsync_core.network.NetworkConfig.check`), and what a vehicle inherits
from the scenario (limits, coefficients).  Their errors name the table.
"""

from __future__ import annotations

from dataclasses import replace

from auvsync_core.consensus import Graph, SpeedBand
from auvsync_core.control import Gains
from auvsync_core.current import CurrentModel
from auvsync_core.formation import Phase
from auvsync_core.network import NEVER, Link, Loss, NetworkConfig, NetworkError, Trigger, links_from_edges
from auvsync_core.paths import Circle, Line, Offset, Polynomial
from auvsync_core.survey_paths import Lissajous, Spline, Waypoints, lawnmower
from auvsync_core.vehicle_model import LIMIT_PRESETS, NO_LIMITS, PARAMETER_SETS, ActuatorLimits, VehicleParameters

from .errors import ScenarioError
from .models import ScenarioFile
from .models.network import NetworkTable
from .spec import Experiment, Scenario, SyncSpec, VehicleSpec


def build(f: ScenarioFile, name: str, source: str) -> Scenario:
    """The Scenario of a validated file."""
    vm = f.vehicle_model
    limits = _limits(vm.limits, NO_LIMITS, "vehicle_model.limits") if vm.limits is not None else NO_LIMITS
    vehicle = PARAMETER_SETS[vm.parameter_set]
    if vm.coefficients is not None:
        vehicle = _coefficients(vm.coefficients.given(), vehicle, vm.parameter_set, "vehicle_model.coefficients")
    names = f.names()
    vehicles = tuple(_vehicle(v, names[k], f"vehicles[{k}]", vehicle, limits) for k, v in enumerate(f.vehicles))
    current = None
    if f.environment is not None and f.environment.current is not None:
        try:
            current = CurrentModel(**f.environment.current.model_dump())
        except ValueError as err:
            raise ScenarioError(f"environment.current: {err}") from None
    sync = network = None
    if f.sync is not None:
        sync = _sync(f)
        network, union = _network(f.network or NetworkTable(), len(vehicles), sync.graph)
        sync = replace(sync, graph=union)
    c = f.controller
    return Scenario(name, Experiment(f.experiment.stop_time, f.experiment.step_size, f.experiment.master), vehicle,
                    Gains(**f.gains.model_dump()), vehicles, f.description, source, c.speed_reference, sync, network,
                    current=current, current_compensation=c.current_compensation,
                    estimator_gains=(c.estimator_k_p, c.estimator_k_c), limits=limits)


def _vehicle(v, name: str, where: str, vehicle: VehicleParameters, limits: ActuatorLimits) -> VehicleSpec:
    spec = VehicleSpec(name=name, x0=v.x0, y0=v.y0, psi0=v.psi0, u0=v.u0, v0=v.v0, r0=v.r0, path=_path(v.path, f"{where}.path"),
                       lambda0=v.lambda0, u_d=v.u_d, rho=v.rho, formation_offset=v.formation_offset,
                       speed_band=tuple(v.speed_band) if v.speed_band is not None else None)
    if v.model is None:
        return spec
    m = v.model
    params = PARAMETER_SETS[m.parameter_set] if m.parameter_set is not None else vehicle
    if m.coefficients is not None:
        params = _coefficients(m.coefficients.given(), params, m.parameter_set or params.name, f"{where}.model.coefficients")
    own = _limits(m.limits, limits, f"{where}.model.limits") if m.limits is not None else limits
    return replace(spec, model=params, limits=own)


def _limits(t, base: ActuatorLimits, where: str) -> ActuatorLimits:
    """A limits table on top of its preset, else of ``base``; F_min < F_max once both are known."""
    start = LIMIT_PRESETS[t.preset] if t.preset is not None else base
    values = t.given()
    F_min = values.get("F_min", start.F_min)
    F_max = values.get("F_max", start.F_max)
    if not F_min < F_max:
        raise ScenarioError(f"{where}.F_min: must be < F_max = {F_max!r}, got {F_min!r}")
    name = start.name if not values else f"{start.name or 'custom'}+overrides"
    return replace(start, name=name, **values)


def _coefficients(updates: dict, params: VehicleParameters, name: str, where: str) -> VehicleParameters:
    try:
        return replace(params, name=f"{name}+overrides", **updates)
    except ValueError as err:
        raise ScenarioError(f"{where}: {err}") from None


def _path(p, where: str):
    """The path of a ``[vehicles.path]`` model (an Offset of its base curve when ``offset`` is not 0)."""
    kind = p.type
    try:
        if kind == "line":
            base = Line(p.x0, p.y0, p.chi)
        elif kind == "circle":
            base = Circle(p.x_c, p.y_c, p.R, p.direction, p.theta0)
        elif kind == "polynomial":
            base = Polynomial(tuple(p.a), tuple(p.b))
        else:
            base = _survey(p, where)
        return Offset(base, p.offset) if p.offset != 0.0 else base
    except ValueError as err:
        if isinstance(err, ScenarioError):
            raise
        raise ScenarioError(f"{where}: {err}") from None


_SURVEY_FIELDS = ("turn_radius", "lane_spacing", "lane_length", "lanes", "points", "a", "b", "A", "B")


def _survey(p, where: str):
    """A survey path's base curve; the geometry's errors name their parameter, so the message names the field."""
    try:
        if p.type == "waypoints":
            return Waypoints(p.points, p.turn_radius)
        if p.type == "spline":
            return Spline(p.points)
        if p.type == "lawnmower":
            return lawnmower(p.x0, p.y0, p.heading, p.lanes, p.lane_spacing, p.lane_length, p.turn_radius, p.side)
        return Lissajous(p.x_c, p.y_c, p.A, p.B, p.a, p.b, p.phase)
    except ValueError as err:
        message = str(err).split(": ", 1)[-1]
        field = _field_of(message, _SURVEY_FIELDS)
        if field is None:
            raise ScenarioError(f"{where}: {message}") from None
        if message.startswith(f"{field} must"):  # "a must be ..." -> "path.a: must be ..."
            message = message[len(field) + 1:]
        raise ScenarioError(f"{where}.{field}: {message}") from None


def _field_of(message: str, fields) -> str | None:
    """The scenario field a ValueError of the geometry is about (its messages name their parameter)."""
    for name in fields:
        if f" {name} " in f" {message} " or f"{name}[" in message or f"{name} =" in message:
            return name
    return None


def _sync(f: ScenarioFile) -> SyncSpec:
    s = f.sync
    graph = s.edges if s.edges is not None else s.adjacency
    bands = tuple(SpeedBand(*v.speed_band) for v in f.vehicles)
    schedule = tuple(Phase(p.t_start, tuple(p.offsets), p.transition) for p in f.formation) if f.formation is not None else ()
    return SyncSpec(graph, bands, schedule, safety_distance=s.safety_distance)


def _network(t: NetworkTable, n: int, graph: Graph | None) -> tuple:
    """(NetworkConfig, union graph) of the ``[network]`` table for n vehicles (``graph``: [sync]'s, or None)."""
    values = t.model_dump(exclude={"loss", "trigger", "topology"})
    values["phases"] = tuple(t.phases) if t.phases is not None else None
    loss = Loss(**t.loss.model_dump()) if t.loss is not None else Loss()
    trigger = Trigger(t.trigger.c0, t.trigger.c1, t.trigger.alpha) if t.trigger is not None else None
    if t.topology is not None:
        links, union = _schedule(t, n)
    else:
        links, union = links_from_edges((i + 1, j + 1, w) for i, j, w in graph.weights), graph
    config = NetworkConfig(loss=loss, trigger=trigger, links=links, **values)
    try:
        config.check(n)
    except NetworkError as err:
        raise ScenarioError(f"network.{err}") from None
    return config, union


def _schedule(t: NetworkTable, n: int) -> tuple:
    """Links with windows from ``[[network.topology]]`` (each phase holds until the next one)."""
    period = t.topology_period
    phases = []
    for k, ph in enumerate(t.topology):
        if phases and ph.t_start <= phases[-1][0]:
            raise ScenarioError(f"network.topology[{k}].t_start: phases must start in increasing order, got {ph.t_start:g} after {phases[-1][0]:g}")
        if period > 0.0 and ph.t_start >= period:
            raise ScenarioError(f"network.topology[{k}].t_start: {ph.t_start:g} s is not inside the topology period of {period:g} s")
        phases.append((ph.t_start, ph.edges))
    if phases[0][0] != 0.0:
        raise ScenarioError(f"network.topology[0].t_start: the first phase must start at 0 s, got {phases[0][0]:g}")
    windows = {}  # (i, j, w) -> list of [t_on, t_off]
    for k, (t_start, graph) in enumerate(phases):
        t_end = phases[k + 1][0] if k + 1 < len(phases) else (period if period > 0.0 else NEVER)
        for i, j, w in graph.weights:
            spans = windows.setdefault((i, j, w), [])
            if spans and spans[-1][1] == t_start:  # the link stays up: one window
                spans[-1][1] = t_end
            else:
                spans.append([t_start, t_end])
    links = tuple(Link(i, j, w, on, off) for (i, j, w), spans in sorted(windows.items()) for on, off in spans)
    union = Graph.from_edges(n, sorted({(i + 1, j + 1, w) for i, j, w in windows}))
    return links, union
