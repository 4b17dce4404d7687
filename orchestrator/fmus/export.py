"""Hand the wired system to other masters: SSP 1.0 archives and OSP system structures.

Both exports describe exactly what :func:`auvsync_orchestrator.run.system` wires for
our own master: every FMU instance with every parameter value of the
scenario, every connection, and the constant inputs (a single vehicle's
u_d) as start values.  Formation offsets (inputs of the sync FMU) are
constant start values when the scenario has no schedule; with a schedule
they become inputs of the system (SSP: system connectors ``offset_i`` and
``offset_dot_i``, to be driven by the host; OSP: left at their start values,
with the schedule written to ``formation_schedule.csv`` beside the
structure for a host that can drive them).

* SSP: ``SystemStructure.ssd`` at the root of a zip archive, the FMUs under
  ``resources/``; validated against the SSP 1.0 schema shipped with fmpy.
* OSP (Open Simulation Platform, libcosim): a folder with the FMUs and
  ``OspSystemStructure.xml``.

Instance names are ours except that vehicles are called ``<name>_vehicle``
(see :func:`_wired`).
"""

from __future__ import annotations

import re
import shutil
import zipfile
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree as ET

from fmpy import read_model_description

from ..common.atomic import atomic_path
from .system import Connection, fmu_paths, system

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"


#: Name of every component's parameter set in the SSD.  Hosts that gather
#: parameter sets by name across components (ecos) see one set of this name.
PARAMETER_SET = "initialValues"


class ExportError(ValueError):
    """The system cannot be exported as asked."""


def _fmt(value) -> str:
    return repr(float(value))


def _typed_value(parent, ns: str, fmi_type: str, value) -> None:
    """An SSV/OSP value element; an Enumeration's value as the Integer code it is set with (fmi2SetInteger)."""
    fmi_type = _FMI3_TYPES.get(fmi_type, fmi_type)
    if fmi_type in ("Integer", "Enumeration"):
        ET.SubElement(parent, f"{ns}Integer", value=str(int(value)))
    elif fmi_type == "String":
        ET.SubElement(parent, f"{ns}String", value=str(value))
    else:
        ET.SubElement(parent, f"{ns}Real", value=_fmt(value))


#: FMI 3 type names as the SSP/OSP value elements name them
_FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Int64": "Integer"}


def check_exportable(scenario, fmi: int) -> None:
    """Raise :class:`ExportError` when the scenario's system cannot be exported with FMUs of FMI version ``fmi``."""
    if fmi == 3 and scenario.fleet:
        raise ExportError("--fmi 3: SSP 1.0 and OSP connect scalar variables, and the FMI 3 sync FMU's inputs are arrays "
                          "(xi, ...): export a fleet with the FMI 2 FMUs")


def _wired(scenario, fmu_dir, fmi=2, impl="python"):
    check_exportable(scenario, fmi)
    fmus = fmu_paths(fmu_dir, len(scenario.vehicles) if scenario.fleet else None, fmi, impl)
    instances, connections, fixed, signals = system(scenario, fmus)
    # Exported instance names: no name may be a prefix of another, because
    # fmpy.ssp matches parameter names to components by prefix ("auv1" would
    # also take "auv1_ctrl.m").  Vehicles become "<name>_vehicle".
    rename = {v.name: f"{v.name}_vehicle" for v in scenario.vehicles}

    def ref(r):
        inst, var = r.split(".")
        return f"{rename.get(inst, inst)}.{var}"

    instances = [replace(i, name=rename.get(i.name, i.name)) for i in instances]
    connections = [Connection(ref(c.source), ref(c.target)) for c in connections]
    fixed = {ref(k): v for k, v in fixed.items()}
    signals = [([ref(r) for r in refs], fn) for refs, fn in signals]
    descriptions = {}
    for inst in instances:
        key = str(inst.fmu)
        if key not in descriptions:
            descriptions[key] = read_model_description(key)
    types = {inst.name: {v.name: v for v in descriptions[str(inst.fmu)].modelVariables} for inst in instances}
    starts = {inst.name: dict(inst.parameters) for inst in instances}
    for ref, value in fixed.items():
        name, var = ref.split(".")
        starts[name][var] = value
    signal_inputs = []
    for refs, fn in signals:
        values = fn(0.0)
        if scenario.fleet and scenario.sync.schedule:
            signal_inputs.extend(refs)
        for ref, value in zip(refs, values):
            name, var = ref.split(".")
            starts[name][var] = value
    return instances, connections, types, starts, signal_inputs


def _ssd(scenario, instances, connections, types, starts, signal_inputs, sources) -> ET.Element:
    ET.register_namespace("ssd", SSD_NS)
    ET.register_namespace("ssc", SSC_NS)
    ET.register_namespace("ssv", SSV_NS)
    d, c, v = f"{{{SSD_NS}}}", f"{{{SSC_NS}}}", f"{{{SSV_NS}}}"
    root = ET.Element(f"{d}SystemStructureDescription", version="1.0", name=scenario.name,
                      generationTool="auvsync")
    sys_el = ET.SubElement(root, f"{d}System", name=_xml_text(scenario.name), description=_xml_text(scenario.description or scenario.name))
    connected = {}
    for conn in connections:
        for ref, kind in ((conn.source, "output"), (conn.target, "input")):
            inst, var = ref.split(".")
            connected.setdefault(inst, {})[var] = kind
    for ref in signal_inputs:
        inst, var = ref.split(".")
        connected.setdefault(inst, {})[var] = "input"
    if signal_inputs:
        sys_conns = ET.SubElement(sys_el, f"{d}Connectors")
        for ref in signal_inputs:
            var = ref.split(".")[1]
            conn_el = ET.SubElement(sys_conns, f"{d}Connector", name=var, kind="input")
            ET.SubElement(conn_el, f"{c}Real")
    elements = ET.SubElement(sys_el, f"{d}Elements")
    for inst in instances:
        comp = ET.SubElement(elements, f"{d}Component", name=inst.name, type="application/x-fmu-sharedlibrary",
                             source=sources[inst.name])
        conns = ET.SubElement(comp, f"{d}Connectors")
        for var, kind in connected.get(inst.name, {}).items():
            conn_el = ET.SubElement(conns, f"{d}Connector", name=var, kind=kind)
            ET.SubElement(conn_el, f"{c}Real", unit=types[inst.name][var].unit) if types[inst.name][var].unit else ET.SubElement(conn_el, f"{c}Real")
        values = {k: val for k, val in starts[inst.name].items() if connected.get(inst.name, {}).get(k) != "input"}
        if values:
            bindings = ET.SubElement(comp, f"{d}ParameterBindings")
            binding = ET.SubElement(bindings, f"{d}ParameterBinding")
            pvalues = ET.SubElement(binding, f"{d}ParameterValues")
            pset = ET.SubElement(pvalues, f"{v}ParameterSet", version="1.0", name=PARAMETER_SET)
            params = ET.SubElement(pset, f"{v}Parameters")
            for name, value in values.items():
                _typed_value(ET.SubElement(params, f"{v}Parameter", name=name), v, types[inst.name][name].type, value)
    links = ET.SubElement(sys_el, f"{d}Connections")
    for ref in signal_inputs:
        inst, var = ref.split(".")
        ET.SubElement(links, f"{d}Connection", startConnector=var, endElement=inst, endConnector=var)
    for conn in connections:
        si, sv = conn.source.split(".")
        ti, tv = conn.target.split(".")
        ET.SubElement(links, f"{d}Connection", startElement=si, startConnector=sv, endElement=ti, endConnector=tv)
    exp = scenario.experiment
    ET.SubElement(root, f"{d}DefaultExperiment", startTime="0.0", stopTime=_fmt(exp.stop_time))
    ET.indent(root)
    return root


_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


def _xml_text(text: str) -> str:
    """Free text (a scenario's description or file name) with the characters XML 1.0 cannot hold replaced by U+FFFD."""
    return _NOT_XML.sub("\ufffd", text)


def validate_ssd(xml_bytes: bytes) -> list:
    """Problems of a SystemStructure.ssd against the SSP 1.0 schema (empty when valid)."""
    import os

    import fmpy.ssp
    from lxml import etree

    schema_dir = Path(os.path.dirname(fmpy.ssp.__file__)) / "schema"
    schema = etree.XMLSchema(file=str(schema_dir / "SystemStructureDescription.xsd"))
    doc = etree.fromstring(xml_bytes)
    if schema.validate(doc):
        return []
    return [f"line {e.line}: {e.message}" for e in schema.error_log]


def export_ssp(scenario, out_path: Path, fmu_dir: Path, fmi: int = 2, impl="python") -> Path:
    """Write an SSP 1.0 archive of the scenario's wired system; returns its path (``fmi`` 3: the FMI 3 FMUs, no fleet).

    ``impl``: the FMUs' implementation, python or c per role (:func:`.impl.parse_impl`; the C FMUs of ``fmu_dir/c``).
    """
    out_path = Path(out_path)
    if out_path.suffix != ".ssp":
        raise ExportError(f"{out_path}: an SSP archive must end in .ssp")
    instances, connections, types, starts, signal_inputs = _wired(scenario, fmu_dir, fmi, impl)
    sources = {inst.name: f"resources/{Path(inst.fmu).name}" for inst in instances}
    root = _ssd(scenario, instances, connections, types, starts, signal_inputs, sources)
    xml = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")
    problems = validate_ssd(xml)
    if problems:
        raise ExportError("the generated SystemStructure.ssd does not validate: " + "; ".join(problems[:5]))
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out_path) as partial, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:  # whole or not at all
        z.writestr("SystemStructure.ssd", xml)
        for fmu in sorted({Path(inst.fmu) for inst in instances}):
            z.write(fmu, f"resources/{fmu.name}")
    return out_path


def export_osp(scenario, out_dir: Path, fmu_dir: Path, fmi: int = 2, impl="python") -> Path:
    """Write the FMUs and an OspSystemStructure.xml into ``out_dir``; returns the XML's path (``fmi``, ``impl``: as
    export_ssp's)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    instances, connections, types, starts, signal_inputs = _wired(scenario, fmu_dir, fmi, impl)
    ET.register_namespace("", OSP_NS)
    o = f"{{{OSP_NS}}}"
    exp = scenario.experiment
    root = ET.Element(f"{o}OspSystemStructure", version="0.1")
    ET.SubElement(root, f"{o}StartTime").text = "0.0"
    ET.SubElement(root, f"{o}BaseStepSize").text = _fmt(exp.step_size)
    ET.SubElement(root, f"{o}Algorithm").text = "fixedStep"
    sims = ET.SubElement(root, f"{o}Simulators")
    for inst in instances:
        sim = ET.SubElement(sims, f"{o}Simulator", name=inst.name, source=Path(inst.fmu).name, stepSize=_fmt(exp.step_size))
        init = ET.SubElement(sim, f"{o}InitialValues")
        for name, value in starts[inst.name].items():
            _typed_value(ET.SubElement(init, f"{o}InitialValue", variable=name), o, types[inst.name][name].type, value)
    links = ET.SubElement(root, f"{o}Connections")
    for conn in connections:
        si, sv = conn.source.split(".")
        ti, tv = conn.target.split(".")
        vc = ET.SubElement(links, f"{o}VariableConnection")
        ET.SubElement(vc, f"{o}Variable", simulator=si, name=sv)
        ET.SubElement(vc, f"{o}Variable", simulator=ti, name=tv)
    ET.indent(root)
    for fmu in sorted({Path(inst.fmu) for inst in instances}):
        shutil.copy2(fmu, out_dir / fmu.name)
    if signal_inputs:
        _write_schedule(scenario, out_dir / "formation_schedule.csv", signal_inputs)
    path = out_dir / "OspSystemStructure.xml"
    path.write_bytes(b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8"))
    return path


def _write_schedule(scenario, path: Path, refs) -> None:
    from ..scenario import formation_offsets

    f = formation_offsets(scenario)
    exp = scenario.experiment
    n = int(round(exp.stop_time / exp.step_size))
    every = max(1, int(round(0.1 / exp.step_size)))
    lines = ["time," + ",".join(refs)]
    for k in range(0, n + 1, every):
        t = k * exp.step_size
        lines.append(f"{t!r}," + ",".join(repr(float(x)) for x in f(t)))
    path.write_text("\n".join(lines) + "\n")
