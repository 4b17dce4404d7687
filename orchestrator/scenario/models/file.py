"""The top level of a scenario file and the rules that join its tables."""

from __future__ import annotations

from pydantic import ValidationInfo, model_validator

from auvsync_core.consensus import SpeedBand, check_bands
from auvsync_core.formation import Phase, check_schedule

from .base import MAX_VEHICLES, Table, fail, key, tables
from .network import NetworkTable
from .scenario import Controller, Environment, Experiment, FormationPhase, GainsTable, Sync
from .vehicle import Vehicle, VehicleModel


class ScenarioFile(Table):
    """A scenario: the experiment, the vehicle model, the controller, the vehicles, and for a fleet its sync and network."""

    model_config = {**Table.model_config, "title": "auvsync scenario"}
    description: str = key("", description="free text about the scenario", unit="-")
    experiment: Experiment = key(description="the experiment: stop time, step size, master algorithm", unit="-")
    vehicle_model: VehicleModel = key(VehicleModel(), description="the model of every vehicle (default: REMUS 100, ideal actuators)", unit="-")
    gains: GainsTable = key(GainsTable(), description="the path-following controller's gains", unit="-")
    vehicles: tables(Vehicle, "vehicles", MAX_VEHICLES) = key(
        description=f"one table per vehicle ([[vehicles]]), at most {MAX_VEHICLES:,}", unit="-")
    controller: Controller = key(Controller(), description="the controller's speed reference and current compensation", unit="-")
    environment: Environment | None = key(None, description="the sea: a current (default: still water)", unit="-")
    sync: Sync | None = key(None, description="synchronisation of a fleet of at least 2 vehicles (eq. (21))", unit="-")
    formation: tables(FormationPhase, "formation") | None = key(
        None, description="a schedule of formation offsets ([[formation]]); needs [sync]", unit="-")
    network: NetworkTable | None = key(None, description="the fleet's acoustic network (default: ideal); needs [sync]", unit="-")

    def names(self) -> list:
        return [v.name or f"auv{k + 1}" for k, v in enumerate(self.vehicles)]

    @model_validator(mode="after")
    def _joined(self, info: ValidationInfo):
        names = self.names()
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise fail(f"names must be unique, repeated: {repeated}", at="vehicles")
        if self.sync is not None:
            self._bands()
            self._graph_once()
            if self.formation is not None:
                phases = [Phase(p.t_start, tuple(p.offsets), p.transition) for p in self.formation]
                try:
                    check_schedule(phases, len(self.vehicles))
                except ValueError as err:
                    raise fail(f"formation: {err}") from None
            return self
        if self.network is not None:
            raise fail("network: a network needs a fleet with a [sync] table")
        for k, v in enumerate(self.vehicles):
            if v.speed_band is not None:
                raise fail(f"vehicles[{k}].speed_band: only used with a [sync] table, and there is none")
        if self.formation is not None:
            raise fail("formation: a formation schedule needs a [sync] table")
        return self

    def _bands(self) -> None:
        for k, v in enumerate(self.vehicles):
            if v.speed_band is None:
                raise fail(f"vehicles[{k}].speed_band: missing ([u_min, u_max] of the normalised speed, 1/s)")
            if not v.speed_band[0] < v.speed_band[1]:
                raise fail(f"vehicles[{k}].speed_band: needs u_min < u_max, got {list(v.speed_band)}")
        try:
            check_bands([SpeedBand(*v.speed_band) for v in self.vehicles])
        except ValueError as err:
            raise fail(f"vehicles[*].speed_band: {err}") from None

    def _graph_once(self) -> None:
        topology = self.network is not None and self.network.topology is not None
        if topology and (self.sync.edges is not None or self.sync.adjacency is not None):
            raise fail("network.topology: the graph is given in [sync] already; give it in one place only")
