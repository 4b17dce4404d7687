"""The scenario file's schema: pydantic v2 models, one per TOML table.

* :mod:`.base`: what every table shares (strict types, forbidden extras, how errors are worded);
* :mod:`.paths`: ``[vehicles.path]``, a union on ``type``;
* :mod:`.vehicle`: ``[vehicle_model]``, ``[[vehicles]]`` and their limits and coefficients;
* :mod:`.network`: ``[network]``, its loss models (a union on ``model``), trigger and topology;
* :mod:`.scenario`: experiment, gains, controller, current (a union on ``model``), sync, formation;
* :mod:`.file`: :class:`ScenarioFile`, the top level and the rules that join tables.

Bounds are field constraints and every field has a description and a unit (``"unit"`` in its
schema, and at the end of its description: :func:`.base.number`), so :func:`json_schema` is the
file format's reference (editors, and the docs' key reference, orchestrator/docgen).

May import: pydantic, :mod:`auvsync_core`; nothing of the orchestrator
(the models say what a file may hold, not what is done with it).
"""

from __future__ import annotations

from .file import ScenarioFile
from .scenario import COMPENSATIONS, MASTERS

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def json_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a scenario file."""
    schema = ScenarioFile.model_json_schema(mode="validation")
    return {"$schema": SCHEMA_DIALECT, **schema}


__all__ = ["COMPENSATIONS", "MASTERS", "SCHEMA_DIALECT", "ScenarioFile", "json_schema"]
