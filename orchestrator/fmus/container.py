"""The whole fleet as one FMU: a container FMU of a scenario's wired system (fmpy.container_fmu).

:func:`export_container` writes an FMI 2.0 or 3.0 Co-Simulation FMU that
holds every FMU of :func:`~.system.system` (extracted under
``resources/<file stem>/``, one folder per FMU file shared by its
instances), the connections between them, and
``resources/container.json``, the configuration that fmpy's prebuilt
container binary (``fmpy/container_fmu/binaries``: x86_64 Linux and
Windows, macOS) reads at instantiation.

The container's variables, each named ``<instance>.<variable>``:

* parameters: every parameter of every FMU instance, starting at the value
  the scenario gives it (what our master sets before initialisation) or at
  the FMU's own default, so a host can reach all of them;
* inputs: what a host tool drives - each vehicle's ``current_x`` /
  ``current_y``, a lone vehicle's ``u_d`` / ``u_d_dot``, and the sync FMU's
  formation offsets ``offset_i`` / ``offset_dot_i`` (constant in the
  scenario), each starting at the value our master holds it at;
* outputs: every scalar output of every instance, what our runs record.

Each keeps its component variable's unit, declared type and bounds; the
model description (identity, unit and type definitions, the algorithm and
step rule it states) is :mod:`.container_md`'s.  The container carries the
container binary only for the platforms every FMU inside has a binary for
(:func:`container_platforms`), named after its own modelIdentifier.

Which master the container is: every fixed step the binary calls
``doStep`` on every component from the same time point, then moves every
connection (get the source output, set the target input, connection by
connection) in the order of ``container.json``, which is our dependency
order (:func:`dependency_order`); an output with direct feedthrough is
read after its inputs were set, so the container is our **Gauss-Seidel**
master, ``auvsync run --master gauss-seidel`` (docs/guides/fleet-as-one-fmu.md:
read in fmpy's ``native/container-fmu/container-fmu/src/lib.rs`` and measured).
A host must step it by whole multiples of the scenario's step (the binary
refuses any other communication step).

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

import json
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..common.atomic import atomic_path
from .build import BuildError
from .container_md import IdentityError, finish_fmi3, identity, model_description
from .export import ExportError
from .system import SYNC, fmu_paths, system
from .wiring import SystemError_, Wiring

FMI_VERSIONS = (2, 3)

#: FMI 2 and FMI 3 type names -> the container configuration's type names (fmpy's ``write_configuration``)
#: (an FMI 2 Enumeration is read as Integer, an FMI 3 one as Int64: _config_type)
_CONFIG_TYPES = {"Real": "Float64", "Integer": "Int32", "Float64": "Float64", "Int32": "Int32", "Int64": "Int64",
                 "UInt64": "UInt64", "Boolean": "Boolean", "String": "String", "Enumeration": "Int32"}

#: (platform of fmpy's binaries, FMI 2 platform folder, file) of the container binary; FMI 2 has one macOS folder
#: (darwin64) and no aarch64 one: there the x86_64 binary goes, as fmpy's own create_container_fmu leaves it
_PLATFORMS = (("aarch64-darwin", None, "container_fmu.dylib"), ("x86_64-darwin", "darwin64", "container_fmu.dylib"),
              ("x86_64-linux", "linux64", "container_fmu.so"), ("x86_64-windows", "win64", "container_fmu.dll"))


class ContainerError(ExportError):
    """The scenario cannot be exported as a container FMU as asked."""


@dataclass(frozen=True)
class Variable:
    """One variable of the container: ``name`` = ``<instance>.<variable>`` of the component variable ``source`` it maps to."""

    name: str
    causality: str  # "parameter", "input" or "output"
    type: str  # the component variable's FMI type name
    start: object = None
    variability: str = "continuous"
    unit: str | None = None
    description: str | None = None
    source: object = None  # the component's fmpy ModelVariable (unit, declared type, bounds)
    nested_fmi: int = 2  # the FMI major version of the component's FMU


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


def _scalar(v) -> bool:
    return not v.shape and not v.dimensions and v.type in _CONFIG_TYPES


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
        if not _scalar(v):
            raise ContainerError(f"{ref}: a {v.type} array; the container maps scalar variables only")
        variability = v.variability or "continuous"
        if causality == "input" and variability in ("fixed", "tunable"):
            variability = "continuous" if v.type in ("Real", "Float64") else "discrete"
        major = int(mds[str(next(i.fmu for i in instances if i.name == inst))].fmiMajorVersion)
        variables.append(Variable(ref, causality, v.type, start, variability, v.unit, v.description, v, major))

    for inst in instances:  # every parameter of every FMU: the scenario's value, else the FMU's own start value
        unset = [v for v in mds[str(inst.fmu)].modelVariables if v.causality == "parameter" and v.name not in inst.parameters]
        for v in unset:
            if not _scalar(v):
                raise ContainerError(f"{inst.name}.{v.name}: a {v.type} array parameter; the container maps scalar "
                                     "variables only (put the FMI 2 builds inside)")
        for name, value in inst.parameters.items():
            var(f"{inst.name}.{name}", "parameter", value)
        for v in unset:
            var(f"{inst.name}.{v.name}", "parameter", v.start)
    for ref, value in inputs.items():
        var(ref, "input", value)
    for inst in instances:
        for v in mds[str(inst.fmu)].modelVariables:
            if v.causality == "output" and _scalar(v):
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


_INTEGERS = ("Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")


def _literal(value, fmi_type: str) -> str:
    """``value`` (the scenario's, or a start value as the model description writes it) as an XML literal of ``fmi_type``."""
    if fmi_type in _INTEGERS:
        return str(int(value))
    if fmi_type == "Boolean":
        return "true" if value in (True, 1, "true", "1") else "false"
    if fmi_type == "String":
        return str(value)
    return repr(float(value))


def _config_type(v, fmi_major: int) -> str:
    """The configuration's type name of component variable ``v`` (an enumeration is read as FMI 2 Integer / FMI 3 Int64)."""
    if v.type == "Enumeration":
        return "Int64" if fmi_major == 3 else "Int32"
    return _CONFIG_TYPES[v.type]


def _configuration(p: Plan, md) -> dict:
    """The content of resources/container.json (the format of fmpy's ``write_configuration``)."""
    from fmpy.container_fmu import __version__ as container_version

    comp_mds = p.descriptions
    index = {inst.name: k for k, inst in enumerate(p.instances)}
    variables_of = {inst.name: {v.name: v for v in comp_mds[str(inst.fmu)].modelVariables} for inst in p.instances}
    major = {inst.name: int(comp_mds[str(inst.fmu)].fmiMajorVersion) for inst in p.instances}
    components = []
    for inst in p.instances:
        cmd = comp_mds[str(inst.fmu)]
        components.append({"fmiMajorVersion": str(cmd.fmiMajorVersion), "name": inst.name,
                           "instantiationToken": cmd.instantiationToken,
                           "modelIdentifier": cmd.coSimulation.modelIdentifier, "path": Path(inst.fmu).stem})
    variables = []
    for v in p.variables:
        inst = v.name.split(".", 1)[0]
        entry = {"variableType": _config_type(v.source, major[inst]), "mappings": [(index[inst], v.source.valueReference)]}
        if v.start is not None:
            entry["start"] = [_literal(v.start, v.type)]
        variables.append(entry)
    connections = []
    for c in p.connections:
        (si, sv), (ti, tv) = c.source.split(".", 1), c.target.split(".", 1)
        src = variables_of[si][sv]
        connections.append({"variableType": _config_type(src, major[si]), "srcComponent": index[si], "dstComponent": index[ti],
                            "srcValueReferences": [src.valueReference],
                            "dstValueReferences": [variables_of[ti][tv].valueReference], "size": 1})
    return {"containerVersion": container_version, "instantiationToken": md.instantiationToken,
            "fixedStepSize": p.step_size, "parallelDoStep": False,
            "components": components, "variables": variables, "connections": connections}


def _platforms_of(fmu: Path) -> set:
    """The platforms (fmpy's FMI 3 names) an FMU file carries a binary for."""
    fmi2 = {fmi2_dir: platform for platform, fmi2_dir, _ in _PLATFORMS if fmi2_dir}
    with zipfile.ZipFile(fmu) as z:
        folders = {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/") and n.count("/") >= 2 and not n.endswith("/")}
    return {fmi2.get(f, f) for f in folders}


def container_platforms(p: Plan) -> list:
    """The rows of :data:`_PLATFORMS` for which every FMU inside carries a binary (a container without one is refused)."""
    fmus = sorted({Path(inst.fmu) for inst in p.instances})
    common = set.intersection(*(_platforms_of(f) for f in fmus))
    rows = [row for row in _PLATFORMS if row[0] in common]
    if not rows:
        raise ContainerError("the FMUs inside have no platform in common with fmpy's container binaries "
                             f"({', '.join(r[0] for r in _PLATFORMS)}): " + "; ".join(
                                 f"{f.name}: {', '.join(sorted(_platforms_of(f))) or 'none'}" for f in fmus))
    return rows


def write_container(p: Plan, scenario, out_path: Path, fmi_version: int = 2) -> Path:
    """The container FMU of plan ``p`` at ``out_path`` (written whole or not at all)."""
    import fmpy.container_fmu
    from fmpy.model_description import write_model_description

    try:
        md = model_description(p, scenario, fmi_version, _literal)
    except IdentityError as err:
        raise ContainerError(str(err)) from None
    config = _configuration(p, md)
    binaries = Path(fmpy.container_fmu.__file__).parent / "binaries"
    ident = md.coSimulation.modelIdentifier
    with tempfile.TemporaryDirectory(prefix="auvsync-container-") as tmp:
        root = Path(tmp)
        for fmu in sorted({Path(inst.fmu) for inst in p.instances}):
            with zipfile.ZipFile(fmu) as z:
                z.extractall(root / "resources" / fmu.stem)
        write_model_description(md, root / "modelDescription.xml")
        if fmi_version == 3:
            finish_fmi3(md, root / "modelDescription.xml")
        (root / "resources" / "container.json").write_text(json.dumps(config, indent=1), encoding="utf-8")
        for platform, fmi2_dir, library in container_platforms(p):
            folder = platform if fmi_version == 3 else fmi2_dir
            if folder is None:
                continue
            (root / "binaries" / folder).mkdir(parents=True, exist_ok=True)
            shutil.copyfile(binaries / platform / library, root / "binaries" / folder / (ident + Path(library).suffix))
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


__all__ = ["FMI_VERSIONS", "SYNC", "ContainerError", "Plan", "Variable", "container_platforms", "export_container", "identity",
           "plan", "refusal",
           "validate_container", "write_container"]
