"""The whole fleet as one FMU: a container FMU of a scenario's wired system (fmpy.container_fmu).

:func:`export_container` writes an FMI 2.0 or 3.0 Co-Simulation FMU that
holds every FMU of :func:`~.system.system` (extracted under
``resources/<file stem>/``, one folder per FMU file shared by its
instances), the connections between them, and
``resources/container.json``, the configuration that fmpy's prebuilt
container binary (``fmpy/container_fmu/binaries``: x86_64 Linux and
Windows, macOS) reads at instantiation.

The container's variables, each named ``<instance>.<variable>``:

* parameters: every parameter value the scenario gives an FMU (what our
  master sets before initialisation), as the start value of a container
  parameter mapped to that FMU's parameter;
* inputs: what a host tool drives - each vehicle's ``current_x`` /
  ``current_y``, a lone vehicle's ``u_d`` / ``u_d_dot``, and the sync FMU's
  formation offsets ``offset_i`` / ``offset_dot_i`` (constant in the
  scenario), each starting at the value our master holds it at;
* outputs: every Real output of every instance, what our runs record.

Which master the container is: every fixed step the binary calls
``doStep`` on every component from the same time point, then moves every
connection (get the source output, set the target input, connection by
connection); so it is a **Jacobi** master, as ``auvsync run --master
jacobi`` (docs/guides/fleet-as-one-fmu.md: read in fmpy's
``native/container-fmu/container-fmu/src/lib.rs`` and measured).

What the container cannot carry is refused (:class:`ContainerError`), not
left out: a formation schedule (offsets the master sets as signals of time).

FMI 3 components: the configuration is made from each component FMU's own
model description (its FMI version and variable types), so FMI 3 FMUs can
go inside as they are; :func:`export_container` takes the FMU files to put
inside as ``fmus`` (role -> path, as :func:`~.system.fmu_paths` returns),
the seam where FMI 3 builds of our FMUs plug in.  Today's default is the
FMI 2 builds, inside an FMI 2 or an FMI 3 container.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from ..common.atomic import atomic_path
from .build import BuildError
from .export import ExportError
from .system import SYNC, fmu_paths, system
from .wiring import SystemError_, Wiring

FMI_VERSIONS = (2, 3)

#: FMI 2 and FMI 3 type names -> the container configuration's type names (fmpy's ``write_configuration``)
#: (an FMI 2 Enumeration is set as Integer, an FMI 3 one as Int64)
_CONFIG_TYPES = {"Real": "Float64", "Integer": "Int32", "Float64": "Float64", "Int32": "Int32", "Int64": "Int64",
                 "Boolean": "Boolean", "String": "String"}
_ENUMERATION_CONFIG = {2: "Int32", 3: "Int64"}
_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int64"}
_FMI2_TYPES = {"Float64": "Real", "Int32": "Integer", "Enumeration": "Integer", "Int64": "Integer"}

#: (platform of fmpy's binaries, FMI 2 platform folder) of the container binary; FMI 2 has one macOS folder
#: (darwin64) and no aarch64 one: there the x86_64 binary goes, as fmpy's own create_container_fmu leaves it
_PLATFORMS = (("aarch64-darwin", None, "container_fmu.dylib"), ("x86_64-darwin", "darwin64", "container_fmu.dylib"),
              ("x86_64-linux", "linux64", "container_fmu.so"), ("x86_64-windows", "win64", "container_fmu.dll"))


class ContainerError(ExportError):
    """The scenario cannot be exported as a container FMU as asked."""


@dataclass(frozen=True)
class Variable:
    """One variable of the container: ``name`` = ``<instance>.<variable>`` of the component variable it maps to."""

    name: str
    causality: str  # "parameter", "input" or "output"
    type: str  # the component variable's FMI type name
    start: object = None
    variability: str = "continuous"
    unit: str | None = None
    description: str | None = None


@dataclass(frozen=True)
class Plan:
    """What goes into the container: the instances, their connections, the container's variables, the fixed step [s].

    ``descriptions``: the model description of each FMU file inside (by path).
    """

    instances: list
    connections: list
    variables: list
    step_size: float
    stop_time: float
    descriptions: dict


def refusal(scenario) -> str | None:
    """Why the container cannot carry ``scenario`` as our master runs it (None when it can): one line naming the feature."""
    if scenario.fleet and scenario.sync.schedule:
        return (f"scenario {scenario.name!r}: its [[formation]] schedule changes the formation offsets over time, which our "
                "master sets as signals of time; a container FMU holds fixed connections and start values only (export the "
                "scenario without [[formation]] and drive the inputs sync.offset_i / sync.offset_dot_i from the host tool)")
    return None


def plan(scenario, fmus: dict) -> Plan:
    """The container of ``scenario`` with the FMU files ``fmus`` (role -> path, see :func:`~.system.fmu_paths`)."""
    why = refusal(scenario)
    if why is not None:
        raise ContainerError(why)
    from fmpy import read_model_description

    instances, connections, fixed, signals = system(scenario, fmus)
    mds = {}
    for inst in instances:
        mds.setdefault(str(inst.fmu), read_model_description(str(inst.fmu)))
    comp_vars = {inst.name: {v.name: v for v in mds[str(inst.fmu)].modelVariables} for inst in instances}
    inputs = dict(fixed)
    for refs, fn in signals:  # constant here (refusal): their value at t = 0 holds throughout
        inputs.update(zip(refs, fn(0.0)))
    variables = []

    def var(ref, causality, start=None):
        inst, name = ref.split(".", 1)
        try:
            v = comp_vars[inst][name]
        except KeyError:
            raise ContainerError(f"{ref}: no such variable in {Path(next(i.fmu for i in instances if i.name == inst)).name}") from None
        variability = v.variability if causality != "input" else "continuous"
        variables.append(Variable(ref, causality, v.type, start, variability or "continuous", v.unit, v.description))

    for inst in instances:
        for name, value in inst.parameters.items():
            var(f"{inst.name}.{name}", "parameter", value)
    for ref, value in inputs.items():
        var(ref, "input", value)
    for inst in instances:
        for v in mds[str(inst.fmu)].modelVariables:
            if v.causality == "output" and v.type in ("Real", "Float64", "Integer", "Int32", "Int64") and not v.shape:
                var(f"{inst.name}.{v.name}", "output")
    exp = scenario.experiment
    ordered = dependency_order(instances, connections, list(inputs), lambda i: mds[str(i.fmu)])
    return Plan(instances, ordered, variables, float(exp.step_size), float(exp.stop_time), mds)


def dependency_order(instances, connections, inputs, md_of) -> list:
    """``connections`` in the order our Gauss-Seidel master applies them (:class:`~.wiring.Wiring`).

    Each comes after those feeding the inputs its source output depends on
    (the ``dependencies`` of each model description's ``Outputs``; no list,
    or an output not listed: every input of its instance).  The container
    moves its connections one by one in this order after every step, so it
    resolves the inputs as that master does.  ``inputs``: the container's
    inputs (every input not connected); ``md_of(instance)``: its model
    description.  An inconsistent system or an algebraic loop is a
    :class:`ContainerError`.
    """
    try:
        return Wiring(instances, connections, inputs, [], None, md_of).order
    except SystemError_ as err:
        raise ContainerError(str(err)) from None


def _literal(value, fmi_type: str) -> str:
    if fmi_type in ("Integer", "Int32", "Int64", "Enumeration"):
        return str(int(value))
    if fmi_type == "Boolean":
        return "true" if value else "false"
    if fmi_type == "String":
        return str(value)
    return repr(float(value))


def identity(p: Plan, scenario, fmi_version: int) -> tuple:
    """(modelIdentifier, GUID / instantiation token) of the container of plan ``p``, derived from the scenario's
    system: its name, the FMI version, the experiment, each instance's FMU identity, every variable (with its start)
    and every connection.  Two scenarios give two identifiers (two containers in one tool do not clash); the same
    system exported again gives the same ones."""
    parts = [scenario.name, str(fmi_version), repr(p.step_size), repr(p.stop_time)]
    parts += [f"{inst.name}={p.descriptions[str(inst.fmu)].guid}" for inst in p.instances]
    parts += [f"{v.name}:{v.causality}:{v.start!r}" for v in p.variables]
    parts += [f"{c.source}->{c.target}" for c in p.connections]
    digest = hashlib.sha256("\n".join(parts).encode()).hexdigest()
    ident = "auvsync_" + re.sub(r"\W", "_", scenario.name) + "_" + digest[:8]
    return ident, "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"https://auvsync/container/{digest}")) + "}"


def _model_description(p: Plan, scenario, fmi_version: int, token: str, ident: str = "container_fmu"):
    """fmpy's ModelDescription of the container: its variables numbered from 1 (0 is FMI 3's ``time``)."""
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown

    types = _FMI3_TYPES if fmi_version == 3 else _FMI2_TYPES
    model_vars = []
    if fmi_version == 3:
        model_vars.append(ModelVariable(name="time", valueReference=0, type="Float64", causality="independent",
                                        variability="continuous", description="simulation time"))
    for vr, v in enumerate(p.variables, start=1):
        initial = {"parameter": "exact", "input": None, "output": "calculated"}[v.causality]
        model_vars.append(ModelVariable(
            name=v.name, valueReference=vr, type=types.get(v.type, v.type), causality=v.causality, variability=v.variability,
            initial=initial, start=None if v.start is None else _literal(v.start, v.type), unit=None,
            description=v.description))
    outputs = [m for m in model_vars if m.causality == "output"]
    md = ModelDescription(
        fmiVersion=f"{fmi_version}.0", modelName=f"auvsync_{scenario.name}", instantiationToken=token,
        description=f"auvsync scenario {scenario.name}: its wired system of {len(p.instances)} FMU instances as one "
                    "container FMU (fmpy.container_fmu, Jacobi fixed step)",
        generationTool="auvsync export-fmu (fmpy.container_fmu)",
        generationDateAndTime=datetime.now(timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z"),
        defaultExperiment=DefaultExperiment(startTime="0.0", stopTime=repr(p.stop_time), stepSize=repr(p.step_size)),
        coSimulation=CoSimulation(modelIdentifier=ident, fixedInternalStepSize=p.step_size),
        modelVariables=model_vars,
    )
    md.outputs = [Unknown(variable=m) for m in outputs]
    md.initialUnknowns = [Unknown(variable=m) for m in outputs]
    return md


def _configuration(p: Plan, md) -> dict:
    """The content of resources/container.json (the format of fmpy's ``write_configuration``)."""
    from fmpy.container_fmu import __version__ as container_version

    comp_mds = p.descriptions
    index = {inst.name: k for k, inst in enumerate(p.instances)}
    vr = {inst.name: {v.name: v.valueReference for v in comp_mds[str(inst.fmu)].modelVariables} for inst in p.instances}
    components = []
    for inst in p.instances:
        cmd = comp_mds[str(inst.fmu)]
        components.append({"fmiMajorVersion": str(cmd.fmiMajorVersion), "name": inst.name,
                           "instantiationToken": cmd.instantiationToken,
                           "modelIdentifier": cmd.coSimulation.modelIdentifier, "path": Path(inst.fmu).stem})
    variables = []
    for v in p.variables:
        inst, name = v.name.split(".", 1)
        nested = comp_mds[str(p.instances[index[inst]].fmu)]
        kind = _ENUMERATION_CONFIG[nested.fmiMajorVersion] if v.type == "Enumeration" else _CONFIG_TYPES[v.type]
        entry = {"variableType": kind, "mappings": [(index[inst], vr[inst][name])]}
        if v.start is not None:
            entry["start"] = [_literal(v.start, v.type)]
        variables.append(entry)
    connections = []
    for c in p.connections:
        (si, sv), (ti, tv) = c.source.split(".", 1), c.target.split(".", 1)
        src_type = next(x.type for x in comp_mds[str(p.instances[index[si]].fmu)].modelVariables if x.name == sv)
        connections.append({"variableType": _CONFIG_TYPES[src_type], "srcComponent": index[si], "dstComponent": index[ti],
                            "srcValueReferences": [vr[si][sv]], "dstValueReferences": [vr[ti][tv]], "size": 1})
    return {"containerVersion": container_version, "instantiationToken": md.instantiationToken,
            "fixedStepSize": p.step_size, "parallelDoStep": False,
            "components": components, "variables": variables, "connections": connections}


def write_container(p: Plan, scenario, out_path: Path, fmi_version: int = 2) -> Path:
    """The container FMU of plan ``p`` at ``out_path`` (written whole or not at all)."""
    import fmpy.container_fmu
    from fmpy.model_description import write_model_description

    ident, token = identity(p, scenario, fmi_version)
    md = _model_description(p, scenario, fmi_version, token, ident)
    config = _configuration(p, md)
    binaries = Path(fmpy.container_fmu.__file__).parent / "binaries"
    with tempfile.TemporaryDirectory(prefix="auvsync-container-") as tmp:
        root = Path(tmp)
        for fmu in sorted({Path(inst.fmu) for inst in p.instances}):
            with zipfile.ZipFile(fmu) as z:
                z.extractall(root / "resources" / fmu.stem)
        write_model_description(md, root / "modelDescription.xml")
        (root / "resources" / "container.json").write_text(json.dumps(config, indent=1), encoding="utf-8")
        for platform, fmi2_dir, library in _PLATFORMS:
            folder = platform if fmi_version == 3 else fmi2_dir
            if folder is None:
                continue
            (root / "binaries" / folder).mkdir(parents=True, exist_ok=True)
            # fmpy's binary under the container's own modelIdentifier (its name is all that changes)
            shutil.copyfile(binaries / platform / library, root / "binaries" / folder / library.replace("container_fmu", ident))
        out_path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(out_path) as partial, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    info = zipfile.ZipInfo.from_file(f, f.relative_to(root).as_posix())
                    info.compress_type = zipfile.ZIP_DEFLATED
                    z.writestr(info, f.read_bytes())
    return out_path


def export_container(scenario, out_path: Path, fmu_dir: Path, fmi_version: int = 2, fmus: dict | None = None,
                     impl="python") -> Path:
    """Write the container FMU of ``scenario`` (FMUs built into ``fmu_dir`` when missing); returns its path.

    ``fmus``: the FMU files to put inside (role -> path, default: the FMI 2
    builds of ``fmu_dir``, of the implementation ``impl``: python or c per role,
    :func:`.impl.parse_impl`); ``fmi_version``: the container's own FMI version.
    The written FMU passes fmpy's validator, or it is removed and a
    :class:`~.build.BuildError` says why; what the container cannot carry is
    a :class:`ContainerError`.
    """
    out_path = Path(out_path)
    if out_path.suffix != ".fmu":
        raise ContainerError(f"{out_path}: a container FMU must end in .fmu")
    if fmi_version not in FMI_VERSIONS:
        raise ContainerError(f"--fmi must be one of {FMI_VERSIONS}, got {fmi_version!r}")
    why = refusal(scenario)
    if why is not None:
        raise ContainerError(why)
    if fmus is None:
        fmus = fmu_paths(fmu_dir, len(scenario.vehicles) if scenario.fleet else None, impl=impl)
    p = plan(scenario, fmus)
    write_container(p, scenario, out_path, fmi_version)
    problems = validate_container(out_path)
    if problems:  # ours to fix, not the user's input: a failed build
        out_path.unlink(missing_ok=True)
        raise BuildError(f"{out_path}: the container FMU written does not validate: " + "; ".join(problems[:5]))
    return out_path


def validate_container(path: Path) -> list:
    """fmpy's validator's problems with a container FMU's model description (empty when there are none)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(path)))


__all__ = ["FMI_VERSIONS", "SYNC", "ContainerError", "Plan", "Variable", "export_container", "plan", "refusal",
           "validate_container", "write_container"]
