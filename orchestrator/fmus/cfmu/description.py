"""The C FMU's model description: the Python FMU's, written by the same code, with the C FMU's token and flags.

The Python FMU's description is what pythonfmu (FMI 2) or pythonfmu3
(FMI 3) writes for the slave, staged exactly as the Python build stages it
(:func:`auvsync_orchestrator.fmus.build._stage`), then finished by the Python
build's own writers (:func:`auvsync_orchestrator.fmus.build.finish_model_description`,
:func:`auvsync_orchestrator.fmus.fmi3.finish_model_description`): units, bounds,
dependencies, initial unknowns, full array starts, default experiment.
pythonfmu assigns the value references as it registers the variables, so
reading them from that description is reading them as pythonfmu assigns
them.  A change to the declarations reaches both FMUs through this one path.

What differs in the C FMU (:func:`c_description`): its GUID /
instantiationToken (a UUID derived from its C sources and the description,
:func:`token`), ``generationTool``, the capabilities (no execution tool,
FMU state get/set/serialise, many instances per process) and, in FMI 2,
the ``SourceFiles`` of its ``sources/``.
"""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path
from xml.etree import ElementTree as ET

from .. import build, fmi3

#: run in a clean interpreter in the staging folder: pythonfmu's own reading of the slave (its builder's function)
_PROBE = """
import sys
from xml.etree.ElementTree import tostring
fmi, script, cls = sys.argv[1], sys.argv[2], sys.argv[3]
from pathlib import Path
if fmi == "2":
    from pythonfmu.builder import get_model_description
    _, xml = get_model_description(Path(script), Path(script).stem, cls)
else:
    from pythonfmu3.builder import get_model_description
    _, xml = get_model_description(Path(script), Path(script).stem)
sys.stdout.buffer.write(tostring(xml, encoding="utf-8"))
"""


class DescriptionError(RuntimeError):
    """The slave's description could not be read."""


def python_description(spec) -> bytes:
    """The finished model description of the Python FMU of ``spec``, as the Python build writes it (not its GUID)."""
    variables, _ = build._declarations(spec)
    raw, tag = _read_by_pythonfmu(spec, build._bundle_tag(spec))
    if spec.fmi == 2:
        return build.finish_model_description(raw, variables, spec)
    from auvsync_fmu_support.declare import UNITS, layout

    return fmi3.finish_model_description(raw, layout(variables), UNITS, fmi3.instantiation_token(tag), spec.stop_time, spec.step_size)


@functools.lru_cache(maxsize=64)
def _read_by_pythonfmu(spec, tag: str) -> tuple:
    """(pythonfmu's description of the slave of ``spec`` staged as the Python build stages it, the tag it was staged
    under): read once per process for a bundle ``tag``, a hash of every source of the bundle (a changed source is
    another tag)."""
    with tempfile.TemporaryDirectory(prefix="auvsync_cdesc_") as tmp:
        stage = Path(tmp)
        try:
            script, _, staged = build._stage(spec, stage)
        except fmi3.StageError as err:
            raise DescriptionError(str(err)) from None
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        done = subprocess.run([sys.executable, "-c", _PROBE, str(spec.fmi), str(script), spec.model_identifier],
                              cwd=stage, capture_output=True, env=env)
        if done.returncode != 0:
            raise DescriptionError(f"reading the variables of {spec.model_identifier}: {done.stderr.decode().strip()[-2000:]}")
        return done.stdout, staged


def token(*parts: bytes) -> str:
    """A UUID in braces derived from ``parts`` (the C sources, the generated header, the description): the same for the same."""
    digest = hashlib.sha256()
    for part in parts:
        digest.update(len(part).to_bytes(8, "little"))
        digest.update(part)
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"https://auvsync/c-fmu/{digest.hexdigest()}")) + "}"


#: the C FMU's capabilities (the attributes of CoSimulation; FMI 2 and FMI 3 spell one of them apart)
_FLAGS = {
    2: {"needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"},
    3: {"needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true", "canSerializeFMUState": "true"},
}


def c_description(python_xml: bytes, fmi: int, fmu_token: str, source_files=(), version: str = "") -> bytes:
    """The C FMU's description from the Python FMU's: token, tool, capabilities, FMI 2 source files."""
    root = ET.fromstring(python_xml)
    root.set("guid" if fmi == 2 else "instantiationToken", fmu_token)
    root.set("generationTool", f"auvsync {version} (C99)".replace("  ", " "))
    cosim = root.find("CoSimulation")
    for key in list(cosim.attrib):
        if key not in ("modelIdentifier",):
            del cosim.attrib[key]
    for key, value in _FLAGS[fmi].items():
        cosim.set(key, value)
    for child in list(cosim):
        cosim.remove(child)
    if fmi == 2 and source_files:
        files = ET.SubElement(cosim, "SourceFiles")
        for name in source_files:
            ET.SubElement(files, "File", name=name)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def variables_of(xml: bytes) -> list:
    """(name, value reference, type tag, causality) of every variable of a description, in order."""
    root = ET.fromstring(xml)
    out = []
    for node in root.find("ModelVariables"):
        if node.tag == "ScalarVariable":  # FMI 2: the type is the child
            out.append((node.get("name"), int(node.get("valueReference")), node[0].tag, node.get("causality")))
        else:
            out.append((node.get("name"), int(node.get("valueReference")), node.tag, node.get("causality")))
    return out
