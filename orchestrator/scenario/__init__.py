"""The scenario: TOML files and built-ins, validated into typed objects, and checked before a run.

* :mod:`.models`: the file's schema, pydantic v2 models, one per table (:func:`json_schema`);
* :mod:`.errors`: :class:`ScenarioError` and pydantic's errors said one line each, naming the field, every
  error of a file in its order; :mod:`.placement`: the table a key at the wrong level belongs in;
* :mod:`.load`: :func:`parse_scenario`, :func:`load_scenario`, the built-ins (``builtin/``) by name
  (:func:`builtin_text`: one's TOML text; :func:`builtin_wall_times`: how long each takes);
* :mod:`.build`: a validated file built into the dataclasses of :mod:`.spec` (what the rest of
  auvsync sees: :class:`Scenario`, :class:`VehicleSpec`, ...);
* :mod:`.network`: consensus bounds of a graph;
* :mod:`.preflight` (+ ``preflight_*``): what theory says of a scenario before it runs.

May import: :mod:`auvsync_core`, :mod:`auvsync_orchestrator.common`. Knows nothing of FMUs,
masters or results.
"""

from .errors import ScenarioError, did_you_mean
from .load import MAX_SCENARIO_BYTES, builtin_names, builtin_text, builtin_wall_times, load_scenario, parse_scenario
from .models import COMPENSATIONS, MASTERS, json_schema
from .spec import (
    Experiment,
    Scenario,
    SyncSpec,
    VehicleSpec,
    base_arc_length,
    formation_offsets,
    is_networked,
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
    "builtin_text",
    "builtin_wall_times",
    "did_you_mean",
    "formation_offsets",
    "is_networked",
    "json_schema",
    "load_scenario",
    "parse_scenario",
    "ring_fleet",
    "vehicle_limits",
    "vehicle_params",
]
