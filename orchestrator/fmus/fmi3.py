"""FMI 3.0 builds with pythonfmu3: the slave source staged for it, and its model description corrected.

``auvsync build --fmi 3`` builds the same three FMUs from the same slave
sources and the same declarations as the FMI 2 build (:mod:`.build`), with
pythonfmu3 0.3.4, into the ``fmi3/`` subfolder of the FMU folder (same model
identifiers, so an FMI 2 and an FMI 3 FMU never share a file; their bundled
packages are named apart, ``auvsync_vehicle_fmi3_<hash>``).  The slave
source is staged with its base class replaced by the adapter
:class:`auvsync_fmu_support.fmi3.Fmi3Slave` (:func:`stage_source`).

What pythonfmu3 writes, and what is corrected here
(:func:`finish_model_description`), as pythonfmu's FMI 2 output is
corrected in :mod:`.build`:

* ``canHandleVariableCommunicationStepSize`` is written from a leftover loop
  variable (it equals ``canSerializeFMUState``): set to true (the slaves
  take any step size);
* ``instantiationToken`` is a ``uuid1`` of the build: random, and it
  carries the build machine's MAC address.  It becomes a token derived from
  the bundled sources (the bundle's hash) and the declarations, the same for
  the same sources (:func:`instantiation_token`, also the FMI 2 GUID), which
  the loader shim checks at instantiation;
* array start values longer than 1000 characters are cut to their *first
  character* (``"1e+30 1e+30 ..."`` becomes ``"1"``): the start values
  are written again, in full, from the declarations;
* no units, no min/max, no output dependencies (every output then depends
  on every input): ``UnitDefinitions``, ``unit``, ``min``/``max`` and the
  ``dependencies`` of each ``Output`` come from the declarations;
* a ``DefaultExperiment`` is added.

The FMU also carries ``resources/arrays.json``: for each array variable the
pattern of its elements' FMI 2 names (``{"xi": "xi_{i}", "link_i":
"link_{i}_i", ...}``), by which the master addresses element i of an array
by the name the FMI 2 FMU gives it (:mod:`auvsync_orchestrator.cosim.fmi3`).

May import: the standard library and the slave sources' declarations (through its callers) only.
"""

from __future__ import annotations

import hashlib
import json
import re
import uuid
from xml.etree import ElementTree as ET

#: the pythonfmu3 release the FMI 3 FMUs are built with (pinned in pyproject.toml)
PYTHONFMU3_VERSION = "0.3.4"
#: where pythonfmu3 puts its Linux binary, relative to the FMU's root
LINUX_BINARY = "binaries/x86_64-linux/{model_identifier}.so"
#: the resource that maps each array to the FMI 2 names of its elements
ARRAYS_RESOURCE = "resources/arrays.json"


class StageError(RuntimeError):
    """The slave source does not have the lines the FMI 3 staging replaces."""


def stage_source(text: str, tag: str, package: str) -> str:
    """The slave source as the FMI 3 build stages it: its base class and status enum from the adapter."""
    adapter = f"{tag}.support.fmi3"
    text, n_base = re.subn(r"^from pythonfmu import Fmi2Slave$", f"from {adapter} import Fmi3Slave", text, count=1, flags=re.MULTILINE)
    text = re.sub(r"^from pythonfmu\.enums import Fmi2Status$", f"from {adapter} import Fmi2Status", text, count=1, flags=re.MULTILINE)
    text, n_class = re.subn(r"^(class \w+\([^)]*)\bFmi2Slave\)", r"\1Fmi3Slave)", text, count=1, flags=re.MULTILINE)
    if n_base != 1 or n_class != 1:
        raise StageError(f"{package}/slave.py: expected 'from pythonfmu import Fmi2Slave' and one class on Fmi2Slave")
    if re.search(r"^\s*(from|import) pythonfmu\b(?!3)", text, flags=re.MULTILINE):
        raise StageError(f"{package}/slave.py imports pythonfmu beyond Fmi2Slave and Fmi2Status: the FMI 3 FMU would not have it")
    return text


def build_options() -> list:
    """The pythonfmu3 build options: no external tool, FMU state (get/set and serialised)."""
    return ["--no-external-tool", "--handle-state", "--serialize-state"]


def instantiation_token(tag: str, variables=()) -> str:
    """The identity of an FMU built from the bundle ``tag`` (the hash of its sources) with these declarations: a UUID
    in braces, the FMI 2 GUID and the FMI 3 instantiationToken alike.  Nothing of the machine or the time goes in:
    the same sources and declarations give the same identity on every build."""
    declared = hashlib.sha256(repr(tuple(variables)).encode()).hexdigest()[:16]
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"https://auvsync/fmu/{tag}/{declared}")) + "}"


def _fmt(value) -> str:
    return f"{value:.16g}"


def _value(var, value) -> str:
    return _fmt(float(value)) if var.kind == "Real" else str(int(value))


def element_pattern(array: str, names) -> str:
    """The pattern ``...{i}...`` whose i-th expansion (1-based) is the i-th of ``names``."""
    first = names[0]
    for m in re.finditer(r"(?<![0-9])1(?![0-9])", first):
        pattern = first[:m.start()] + "{i}" + first[m.end():]
        if all(pattern.replace("{i}", str(i)) == name for i, name in enumerate(names, start=1)):
            return pattern
    raise ValueError(f"array {array}: its elements {names[0]}, {names[-1]}, ... are not numbered 1..{len(names)} in their names")


def arrays_json(layout) -> str:
    """``resources/arrays.json`` of a layout (:func:`auvsync_fmu_support.declare.layout`)."""
    arrays = {name: element_pattern(name, [v.name for v in members]) for name, members, _ in layout if members[0].array}
    return json.dumps(arrays, indent=1, sort_keys=True) + "\n"


def declared_attributes(node, var, used: list, fmi: int = 3) -> None:
    """What a declaration says on its model-description node: a Real's ``quantity`` and ``unit`` (appended to
    ``used``), an Integer's ``quantity``, an FMI 3 enumeration's element and ``declaredType``, ``min`` and ``max``.

    ``node`` is the type element: FMI 2's child of the ScalarVariable, FMI 3's variable element.  In FMI 2 an
    enumeration stays an Integer with its bounds (its items in its description): OSP's libcosim ignores FMI 2
    Enumeration variables (libcosim issue 246) and Vico's ecos finds no Integer of that name, so an OSP or
    SSP host could not set the code at all.
    """
    if var.items and fmi == 3:
        node.tag = "Enumeration"
        node.set("declaredType", var.type_name)
    elif var.kind in ("Real", "Integer"):
        if var.the_quantity:
            node.set("quantity", var.the_quantity)
        if var.kind == "Real":
            node.set("unit", var.unit)
            if var.unit not in used:
                used.append(var.unit)
    if var.min is not None:
        node.set("min", _value(var, var.min))
    if var.max is not None:
        node.set("max", _value(var, var.max))


def unit_definitions(used, units: dict) -> ET.Element:
    """``UnitDefinitions`` of the units ``used`` (their base-unit exponents in ``units``); the same element in FMI 2 and 3.

    A unit whose exponents are None (not integers, see ``auvsync_fmu_support.declare.UNITS``) is defined without a BaseUnit.
    """
    node = ET.Element("UnitDefinitions")
    for name in used:
        unit = ET.SubElement(node, "Unit", name=name)
        if units[name] is not None:
            ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in units[name].items()})
    return node


def type_definitions(types: dict, fmi: int) -> ET.Element | None:
    """``TypeDefinitions`` of the enumerations (``auvsync_fmu_support.declare.enumeration_types``), or None for none.

    FMI 2: ``SimpleType`` holding an ``Enumeration`` of ``Item``; FMI 3: ``EnumerationType`` of ``Item``.
    """
    if not types:
        return None
    node = ET.Element("TypeDefinitions")
    for name, items in types.items():
        holder = ET.SubElement(ET.SubElement(node, "SimpleType", name=name), "Enumeration") if fmi == 2 else \
            ET.SubElement(node, "EnumerationType", name=name)
        for value, item, text in items:
            attrs = {"name": item, "value": str(value)}
            if text:
                attrs["description"] = text
            ET.SubElement(holder, "Item", attrs)
    return node


def insert_definitions(root, units: ET.Element, types: ET.Element | None) -> None:
    """Units and types where both standards put them: right after the CoSimulation element, in that order."""
    for tag in ("UnitDefinitions", "TypeDefinitions"):
        old = root.find(tag)
        if old is not None:
            root.remove(old)
    at = list(root).index(root.find("CoSimulation")) + 1
    root.insert(at, units)
    if types is not None:
        root.insert(at + 1, types)


def finish_model_description(xml_text: bytes, layout, units: dict, token: str, stop_time: float, step_size: float) -> bytes:
    """pythonfmu3's model description corrected and completed (see the module); ``layout`` as :func:`arrays_json`'s."""
    from auvsync_fmu_support.declare import enumeration_types

    root = ET.fromstring(xml_text)
    root.set("instantiationToken", token)
    cosim = root.find("CoSimulation")
    cosim.set("canHandleVariableCommunicationStepSize", "true")
    by_name = {name: members for name, members, _ in layout}
    variables = list(root.find("ModelVariables"))
    vr_of = {v.get("name"): v.get("valueReference") for v in variables}
    used = []
    for node in variables:
        if node.get("causality") == "independent":  # time (auvsync_fmu_support.fmi3): no declaration
            node.set("unit", "s")
            used += [] if "s" in used else ["s"]
            continue
        members = by_name[node.get("name")]
        first = members[0]
        declared_attributes(node, first, used)
        if node.get("start") is not None and first.kind != "String" and not first.items:
            node.set("start", " ".join(_value(first, v.start) for v in members))
    insert_definitions(root, unit_definitions(used, units), type_definitions(enumeration_types(v for m in by_name.values() for v in m), 3))
    if root.find("DefaultExperiment") is None:
        experiment = ET.Element("DefaultExperiment", startTime="0", stopTime=_fmt(stop_time), stepSize=_fmt(step_size))
        root.insert(list(root).index(root.find("ModelVariables")), experiment)
    name_of = {vr: name for name, vr in vr_of.items()}
    array_of = {v.name: name for name, members, _ in layout for v in members}
    for output in root.find("ModelStructure").findall("Output"):
        first = by_name[name_of[output.get("valueReference")]][0]
        if first.depends_on is not None:  # None: every input (no attribute)
            deps = sorted({int(vr_of[array_of[name]]) for name in first.depends_on})
            output.set("dependencies", " ".join(map(str, deps)))
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")
