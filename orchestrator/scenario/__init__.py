"""The scenario: TOML files and built-ins, validated into typed objects, and checked before a run.

* :mod:`.tables`: the scenario's tables read and validated (every error names its field);
* :mod:`.network`, :mod:`.survey`: the ``[network]`` table and the survey path types;
* :mod:`.preflight`, :mod:`.preflight_network`: what theory says of a scenario before it runs;
* ``builtin/``: the built-in scenarios, loaded by name.

May import: :mod:`auvsync_core` and :mod:`orchestrator.common`. Knows nothing of FMUs,
masters or results.
"""

from .tables import (
    COMPENSATIONS,
    MASTERS,
    MAX_SCENARIO_BYTES,
    Experiment,
    Scenario,
    ScenarioError,
    SyncSpec,
    VehicleSpec,
    base_arc_length,
    builtin_names,
    did_you_mean,
    formation_offsets,
    is_networked,
    load_scenario,
    parse_scenario,
    ring_fleet,
    vehicle_limits,
    vehicle_params,
)

__all__ = [
    "COMPENSATIONS",
    "MASTERS",
    "MAX_SCENARIO_BYTES",
    "Experiment",
    "Scenario",
    "ScenarioError",
    "SyncSpec",
    "VehicleSpec",
    "base_arc_length",
    "builtin_names",
    "did_you_mean",
    "formation_offsets",
    "is_networked",
    "load_scenario",
    "parse_scenario",
    "ring_fleet",
    "vehicle_limits",
    "vehicle_params",
]
