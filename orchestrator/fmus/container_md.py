"""The container FMU's model description: its identity, variables, units, types and the algorithm it states.

:func:`model_description` turns a :class:`~.container.Plan` into fmpy's
``ModelDescription`` (written with fmpy's ``write_model_description``, then
:func:`finish_fmi3` adds what fmpy's FMI 3 writer leaves out):

* identity (:func:`identity`): a ``modelIdentifier`` ``auvsync_<scenario>_<8 hex>``
  and a name-based GUID / instantiation token (RFC 4122 version 5), both
  derived from what the container holds (the scenario's name, its step and
  stop time, each nested FMU's own token, every connection, every variable
  with its start value): the same scenario and FMUs give the same identity at
  every export, a changed parameter another one; no machine data and no
  randomness.  ``generationDateAndTime`` is the time of the export (UTC), or
  ``SOURCE_DATE_EPOCH`` when that is set (the reproducible-builds convention);
* every variable keeps its nested variable's unit, declared type, ``min``,
  ``max`` and ``nominal``; the container carries the nested FMUs' unit
  definitions and the type definitions its variables use (FMI 2 names
  translated to FMI 3 ones and back when the versions differ);
* ``canHandleMultipleSetPerTimeInstant`` is not written (FMI 2.0.4 section
  3.2: an attribute of Model Exchange inputs; the container is Co-Simulation
  only);
* the description states the algorithm the container binary runs (:data:`ALGORITHM`)
  and the communication step rule (:func:`step_rule`).
"""

from __future__ import annotations

import json
import os
import re
import time
import uuid

#: namespace of the container's name-based GUIDs (RFC 4122 section 4.3)
_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_DNS, "container.auvsync")
_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32"}
_FMI2_TYPES = {"Float64": "Real", "Int32": "Integer"}

#: what fmpy's container binary does at each fixed step, with the connections in our dependency order
ALGORITHM = ("at each fixed step every nested FMU steps from t to t + h on the inputs set before the step, then the "
             "connections are moved one by one (get the source output, set the target input) in dependency order: "
             "each connection after those feeding the inputs its source output depends on, so an output with direct "
             "feedthrough is read after its inputs were set; this is the Gauss-Seidel order of auvsync's master "
             "(auvsync run --master gauss-seidel)")


class IdentityError(ValueError):
    """Two nested FMUs define one unit or type name differently."""


def step_rule(step_size: float) -> str:
    """The communication step rule of a container of fixed step ``step_size`` [s], as its description states it."""
    return (f"communication step: a whole multiple of the fixed step h = {step_size!r} s (fmi2DoStep / fmi3DoStep "
            "refuse any other)")


def _canonical(p, scenario, fmi_version: int) -> str:
    comps = [[inst.name, str(p.descriptions[str(inst.fmu)].guid), p.descriptions[str(inst.fmu)].coSimulation.modelIdentifier]
             for inst in p.instances]
    return json.dumps({"scenario": scenario.name, "fmi": fmi_version, "step": p.step_size, "stop": p.stop_time,
                       "components": comps, "connections": [[c.source, c.target] for c in p.connections],
                       "variables": [[v.name, v.causality, v.type, None if v.start is None else str(v.start)] for v in p.variables]},
                      sort_keys=True)


def identity(p, scenario, fmi_version: int) -> tuple[str, str]:
    """(modelIdentifier, GUID) of the container of plan ``p``: derived from what it holds, the same at every export."""
    canonical = _canonical(p, scenario, fmi_version)
    guid = uuid.uuid5(_NAMESPACE, canonical)
    stem = re.sub(r"\W", "_", scenario.name, flags=re.ASCII)[:40] or "scenario"
    return f"auvsync_{stem}_{guid.hex[:8]}", "{" + str(guid) + "}"


def generation_date() -> str:
    """``generationDateAndTime``: ``SOURCE_DATE_EPOCH`` when set, else now (UTC, ISO 8601 as FMI asks)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    seconds = int(epoch) if epoch.isdigit() else time.time()
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(seconds))


_BASE_DEFAULTS = {"kg": 0, "m": 0, "s": 0, "A": 0, "K": 0, "mol": 0, "cd": 0, "rad": 0, "factor": 1.0, "offset": 0.0}


def _exponents(base) -> tuple:
    if base is None:
        return ()
    return tuple(float(default if getattr(base, f, None) is None else getattr(base, f)) for f, default in _BASE_DEFAULTS.items())


def _same(a, b) -> bool:
    return _exponents(a) == _exponents(b)


def unit_definitions(p, time_unit: bool):
    """The nested FMUs' unit definitions, each name once (a name defined two ways is an :class:`IdentityError`)."""
    from fmpy.model_description import BaseUnit, Unit

    units = {}
    if time_unit:
        units["s"] = (Unit(name="s", baseUnit=BaseUnit(s=1)), "the container's time")
    for path, md in p.descriptions.items():
        for u in md.unitDefinitions:
            if u.name in units and not _same(units[u.name][0].baseUnit, u.baseUnit):
                raise IdentityError(f"unit {u.name!r}: {path} and {units[u.name][1]} define it with other base units")
            units.setdefault(u.name, (u, path))
    return [u for u, _ in units.values()]


def _type_of(simple_type, fmi_version: int):
    """``simple_type`` as a type definition of an FMI ``fmi_version`` model description (a copy: the nested one is kept)."""
    from fmpy.model_description import SimpleType

    names = _FMI3_TYPES if fmi_version == 3 else _FMI2_TYPES
    fields = ("name", "description", "quantity", "unit", "displayUnit", "relativeQuantity", "min", "max", "nominal",
              "unbounded")
    copy = SimpleType(type=names.get(simple_type.type, simple_type.type), **{f: getattr(simple_type, f) for f in fields})
    copy.items = list(simple_type.items)
    return copy


def type_definitions(variables, fmi_version: int) -> dict:
    """{type name: SimpleType} of the declared types the container's variables use."""
    types, where = {}, {}
    for v in variables:
        t = v.source.declaredType
        if t is None or _retyped(v, fmi_version):
            continue
        mine = _type_of(t, fmi_version)
        if t.name in types and _signature(types[t.name]) != _signature(mine):
            raise IdentityError(f"type {t.name!r}: {v.name} and {where[t.name]} declare it differently")
        types.setdefault(t.name, mine)
        where.setdefault(t.name, v.name)
    return types


def _signature(t) -> tuple:
    return (t.type, t.unit, t.min, t.max, tuple((i.name, str(i.value)) for i in t.items))


def _retyped(v, fmi_version: int) -> bool:
    """An enumeration of an FMU of the other FMI version: read through another C type, so the container declares an integer."""
    return v.type == "Enumeration" and v.nested_fmi != fmi_version


def _variable(v, vr: int, fmi_version: int, types: dict, literal):
    from fmpy.model_description import ModelVariable

    names = _FMI3_TYPES if fmi_version == 3 else _FMI2_TYPES
    src = v.source
    declared = types.get(src.declaredType.name) if src.declaredType is not None else None
    fmi_type = names.get(v.type, v.type)
    if _retyped(v, fmi_version):  # FMI 2 enumerations are fmi2Integer (C int), FMI 3 ones fmi3Int64
        fmi_type = "Int32" if fmi_version == 3 else "Integer"
    initial = {"parameter": "exact", "input": None, "output": "calculated"}[v.causality]
    mv = ModelVariable(name=v.name, valueReference=vr, type=fmi_type, causality=v.causality,
                       variability=v.variability, initial=initial, description=v.description,
                       start=None if v.start is None else literal(v.start, v.type))
    mv.canHandleMultipleSetPerTimeInstant = False
    mv.declaredType = declared
    mv.unit = src.unit or (src.declaredType.unit if src.declaredType is not None else None)
    for attr in ("min", "max", "nominal", "displayUnit", "quantity"):
        setattr(mv, attr, getattr(src, attr, None))
    if _retyped(v, fmi_version) and src.declaredType is not None:  # the enumeration's bounds: its type's, else its items'
        values = [int(i.value) for i in src.declaredType.items]
        low, high = src.declaredType.min, src.declaredType.max
        mv.min = mv.min if mv.min is not None else (low if low is not None else (str(min(values)) if values else None))
        mv.max = mv.max if mv.max is not None else (high if high is not None else (str(max(values)) if values else None))
    return mv


def model_description(p, scenario, fmi_version: int, literal):
    """fmpy's ModelDescription of the container of plan ``p``: its variables numbered from 1 (0 is FMI 3's ``time``)."""
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown

    model_identifier, token = identity(p, scenario, fmi_version)
    types = type_definitions(p.variables, fmi_version)
    model_vars = []
    if fmi_version == 3:
        time_var = ModelVariable(name="time", valueReference=0, type="Float64", causality="independent",
                                 variability="continuous", description="simulation time", unit="s")
        time_var.canHandleMultipleSetPerTimeInstant = False
        model_vars.append(time_var)
    model_vars += [_variable(v, vr, fmi_version, types, literal) for vr, v in enumerate(p.variables, start=1)]
    outputs = [m for m in model_vars if m.causality == "output"]
    md = ModelDescription(
        fmiVersion=f"{fmi_version}.0", modelName=f"auvsync_{scenario.name}", instantiationToken=token,
        description=f"auvsync scenario {scenario.name}: its wired system of {len(p.instances)} FMU instances as one "
                    f"container FMU (fmpy.container_fmu): {ALGORITHM}; {step_rule(p.step_size)}",
        generationTool="auvsync export-fmu (fmpy.container_fmu)", generationDateAndTime=generation_date(),
        defaultExperiment=DefaultExperiment(startTime="0.0", stopTime=repr(p.stop_time), stepSize=repr(p.step_size)),
        coSimulation=CoSimulation(modelIdentifier=model_identifier,
                                  fixedInternalStepSize=p.step_size if fmi_version == 3 else None),
        modelVariables=model_vars,
    )
    md.unitDefinitions = unit_definitions(p, fmi_version == 3)
    md.typeDefinitions = list(types.values())
    md.outputs = [Unknown(variable=m) for m in outputs]
    md.initialUnknowns = [Unknown(variable=m) for m in outputs]
    return md


def finish_fmi3(md, path) -> None:
    """Finish an FMI 3 model description written by fmpy: the ``min``, ``max``, ``nominal`` its writer leaves out, and a
    String's start value as the ``<Start value=...>`` element FMI 3 asks for (fmpy writes an attribute)."""
    from lxml import etree

    tree = etree.parse(str(path))
    by_vr = {v.valueReference: v for v in md.modelVariables}
    for element in tree.getroot().find("ModelVariables"):
        v = by_vr[int(element.get("valueReference"))]
        for attr in ("min", "max", "nominal"):
            value = getattr(v, attr, None)
            if value is not None and element.get(attr) is None:
                element.set(attr, str(value))
        if element.tag == "String" and element.get("start") is not None:
            start = element.attrib.pop("start")
            etree.SubElement(element, "Start", value=start)
    tree.write(str(path), encoding="utf-8", xml_declaration=True, pretty_print=True)


__all__ = ["ALGORITHM", "IdentityError", "finish_fmi3", "generation_date", "identity", "model_description", "step_rule",
           "type_definitions", "unit_definitions"]
