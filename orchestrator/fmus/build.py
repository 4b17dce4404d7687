"""Build the FMUs with pythonfmu and finish their model descriptions.

Each FMU bundles its own copy of the pure math (``auvsync_core``), the
declaration helper (``auvsync_fmu_support``) and its own package, all inside one
package whose name carries the FMU's name and a hash of the bundled sources
(``auvsync_vehicle_<hash>``).  The slave script is named after that package
too.  Two FMUs therefore never share a module name in one Python host, and a
changed FMU never picks up another's code.

pythonfmu writes neither units nor min/max nor output dependencies; the
declarations of each slave (:class:`auvsync_fmu_support.declare.Var`) are turned into
``UnitDefinitions``, ``unit``/``min``/``max`` attributes, ``Outputs``
dependencies and ``InitialUnknowns`` here, after pythonfmu has written the
archive.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path
from xml.etree import ElementTree as ET

from .. import PROJECT_VERSION
from ..common import filecache
from ..common.atomic import atomic_path
from . import fmi3
from .interpreter import InterpreterError, python_library, record_builder_python, shim_config, shim_python  # noqa: F401 (shim_python re-exported)

_BUNDLED = {"auvsync_core": "core", "auvsync_fmu_support": "support"}  # folder under src/ (its import name too) -> its name in the bundle


@dataclass(frozen=True)
class FmuSpec:
    """What one FMU is built from."""

    #: file name stem of the FMU and modelIdentifier (the slave class name)
    model_identifier: str
    #: the folder under src/ that holds the slave module (its import name is :attr:`module`)
    package: str
    #: short name used in the bundled package's name
    short: str
    #: default experiment written into the model description
    stop_time: float = 60.0
    step_size: float = 0.01
    #: fleet size for FMUs whose interface depends on it (the sync FMU)
    n_vehicles: int | None = None
    #: modules of auvsync_core whose docstrings (equations, sources) go into the documentation page
    doc_modules: tuple = ()
    #: FMI version: 2 (pythonfmu) or 3 (pythonfmu3; see auvsync_orchestrator.fmus.fmi3)
    fmi: int = 2

    @property
    def module(self) -> str:
        """The import name of the slave's package: ``auvsync_`` and its folder (pyproject.toml's package-dir)."""
        return f"auvsync_{self.package}"

    @property
    def file_name(self) -> str:
        """Where the FMU is written, relative to the FMU folder: FMI 3 FMUs in its ``fmi3/`` subfolder."""
        return f"{self.model_identifier}.fmu" if self.fmi == 2 else f"{FMI3_SUBDIR}/{self.model_identifier}.fmu"


VEHICLE = FmuSpec("AuvsyncVehicle", "vehicle_fmu", "vehicle", doc_modules=("vehicle_model",))
CONTROLLER = FmuSpec("AuvsyncController", "controller_fmu", "controller", doc_modules=("control", "paths", "survey_paths", "vehicle_model"))
SPECS = {"vehicle": VEHICLE, "controller": CONTROLLER}
#: the FMI versions the FMUs are built for (``auvsync build --fmi``)
FMI_VERSIONS = (2, 3)
#: the subfolder of an FMU folder that holds its FMI 3 FMUs (same model identifiers as the FMI 2 ones beside)
FMI3_SUBDIR = "fmi3"


def check_fmi(fmi) -> int:
    if fmi not in FMI_VERSIONS:
        raise ValueError(f"FMI version {fmi!r}: must be one of {', '.join(map(str, FMI_VERSIONS))}")
    return fmi


def specs(fmi: int = 2) -> dict:
    """The vehicle and controller specs for an FMI version."""
    check_fmi(fmi)
    return {key: replace(spec, fmi=fmi) for key, spec in SPECS.items()}


def sync_spec(n: int, fmi: int = 2) -> FmuSpec:
    """The synchronisation FMU for a fleet of n vehicles."""
    if not isinstance(n, int) or n < 2:
        raise ValueError(f"the synchronisation FMU needs at least 2 vehicles, got {n!r}")
    return FmuSpec(f"AuvsyncSync{n}", "sync_fmu", f"sync{n}", n_vehicles=n, doc_modules=("consensus",), fmi=check_fmi(fmi))


class BuildError(RuntimeError):
    """An FMU could not be built."""


@functools.cache
def source_folder(name: str) -> Path:
    """The folder of a package the FMUs are built from, by its import name.

    In a source checkout it is under ``src/`` (``auvsync_vehicle_fmu`` is ``src/vehicle_fmu``,
    ``auvsync_shim`` ``src/fmu_shim``, ``auvsync_c`` ``src/auvsync_c``); in an installed wheel, in
    site-packages.  Found through the import system, so both are the same to the build.
    """
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        raise BuildError(f"the sources of package {name} are not installed (reinstall auvsync)")
    return Path(next(iter(spec.submodule_search_locations)))


def _sources(spec: "FmuSpec") -> list[tuple[str, str]]:
    """(import name, name in the bundle) of every package a Python FMU bundles: the math, the support, its own."""
    return [*_BUNDLED.items(), (spec.module, "fmu")]


def shim_source() -> Path:
    """The loader shim's C source (``src/fmu_shim/auvsync_shim.c``; package ``auvsync_shim`` once installed)."""
    return source_folder("auvsync_shim") / "auvsync_shim.c"


def _source_files(package_dir: Path):
    return sorted(p for p in package_dir.rglob("*.py") if "__pycache__" not in p.parts)


def stat_signature(paths) -> tuple:
    """(path, size, modification time) of each file: what a memo of their contents is keyed by."""
    return tuple((str(p), st.st_size, st.st_mtime_ns) for p in paths for st in (Path(p).stat(),))


_TAGS: dict = {}  # (spec, the signature of its sources) -> bundle tag: a campaign's worker checks its FMUs at every run


def _bundle_tag(spec: FmuSpec) -> str:
    """The tag of a Python FMU's bundle: a hash of every source it is built from (read again when one of them changed)."""
    files = [p for name, _ in _sources(spec) for p in _source_files(source_folder(name))] + [shim_source()]
    key = (spec, stat_signature(files))
    if key not in _TAGS:
        _TAGS[key] = _hash_bundle(spec)
    return _TAGS[key]


def _hash_bundle(spec: FmuSpec) -> str:
    digest = hashlib.sha256(f"{PROJECT_VERSION} {spec.model_identifier}{' fmi3' if spec.fmi == 3 else ''}".encode())
    for name, _ in _sources(spec):
        folder = source_folder(name)
        for path in _source_files(folder):
            digest.update(f"{name}/{path.relative_to(folder).as_posix()}".encode())
            digest.update(path.read_bytes())
    digest.update(shim_source().read_bytes())
    if spec.fmi == 3:
        digest.update(fmi3.PYTHONFMU3_VERSION.encode())
    return f"auvsync_{spec.short}{'_fmi3' if spec.fmi == 3 else ''}_{digest.hexdigest()[:10]}"


def _rewrite_imports(text: str, tag: str, package: str) -> str:
    names = {**{k: f"{tag}.{v}" for k, v in _BUNDLED.items()}, package: f"{tag}.fmu"}
    pattern = re.compile(r"^(\s*)(from|import)\s+(" + "|".join(map(re.escape, names)) + r")\b", re.MULTILINE)
    return pattern.sub(lambda m: f"{m.group(1)}{m.group(2)} {names[m.group(3)]}", text)


def _stage(spec: FmuSpec, stage: Path) -> tuple[Path, Path, str]:
    tag = _bundle_tag(spec)
    bundle = stage / tag
    bundle.mkdir()
    (bundle / "__init__.py").write_text(f'"""Bundled code of the {spec.model_identifier} FMU (auvsync {PROJECT_VERSION})."""\n')
    for name, sub in _sources(spec):
        folder = source_folder(name)
        for path in _source_files(folder):
            if sub == "fmu" and path.name == "slave.py":
                continue  # becomes the slave script itself, below
            target = bundle / sub / path.relative_to(folder)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(_rewrite_imports(path.read_text(), tag, spec.module))
    text = _rewrite_imports((source_folder(spec.module) / "slave.py").read_text(), tag, spec.module)
    if spec.n_vehicles is not None:
        text, n_sub = re.subn(r"^N_VEHICLES = \d+", f"N_VEHICLES = {spec.n_vehicles}", text, count=1, flags=re.MULTILINE)
        text, c_sub = re.subn(r"^class AuvsyncSync\(", f"class {spec.model_identifier}(", text, count=1, flags=re.MULTILINE)
        if n_sub != 1 or c_sub != 1:
            raise BuildError(f"{spec.package}/slave.py lacks the N_VEHICLES line or the AuvsyncSync class")
    if spec.fmi == 3:
        text = fmi3.stage_source(text, tag, spec.package)
    script = stage / f"{tag}_slave.py"
    script.write_text(text)
    return script, bundle, tag


def _declarations(spec: FmuSpec):
    module = importlib.import_module(f"{spec.module}.slave")
    if spec.n_vehicles is not None:
        return module.variables(spec.n_vehicles), module
    return module.VARIABLES, module


def _fmt(value: float) -> str:
    return f"{value:.16g}"


def finish_model_description(xml_text: bytes, variables, spec: FmuSpec, guid: str | None = None) -> bytes:
    """Add units, quantities, min/max, dependencies, initial unknowns and a default experiment;
    ``guid`` replaces pythonfmu's (a ``uuid1``: new at every build, with the build machine's MAC address in it)."""
    from auvsync_fmu_support.declare import UNITS

    root = ET.fromstring(xml_text)
    if guid is not None:
        root.set("guid", guid)
    by_name = {v.name: v for v in variables}
    scalars = root.find("ModelVariables").findall("ScalarVariable")
    index = {sv.get("name"): i + 1 for i, sv in enumerate(scalars)}
    used_units = []
    for sv in scalars:
        fmi3.declared_attributes(sv[0], by_name[sv.get("name")], used_units, fmi=2)
    # (no TypeDefinitions: the codes stay Integers in FMI 2, see fmi3.declared_attributes)
    fmi3.insert_definitions(root, fmi3.unit_definitions(used_units, UNITS), None)

    if root.find("DefaultExperiment") is None:
        experiment = ET.Element(
            "DefaultExperiment", startTime="0", stopTime=_fmt(spec.stop_time), stepSize=_fmt(spec.step_size)
        )
        variables_at = next(i for i, c in enumerate(list(root)) if c.tag == "ModelVariables")
        root.insert(variables_at, experiment)

    structure = root.find("ModelStructure")
    outputs = structure.find("Outputs")
    initial = ET.Element("InitialUnknowns")
    if outputs is not None:
        for unknown in outputs.findall("Unknown"):
            i = int(unknown.get("index"))
            var = by_name[scalars[i - 1].get("name")]
            if var.depends_on is not None:  # None: every input (FMI 2.0: no attribute)
                deps = [index[name] for name in var.depends_on]
                unknown.set("dependencies", " ".join(str(d) for d in sorted(deps)))
            ET.SubElement(initial, "Unknown", index=str(i))
    if len(initial):
        structure.append(initial)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def _documentation(spec: FmuSpec, module, variables) -> str:
    from html import escape

    rows = "\n".join(
        f"<tr><td><code>{escape(v.name)}</code></td><td>{v.causality}</td><td>{escape(v.unit)}</td>"
        f"<td>{escape(str(v.start)) if v.causality != 'output' else ''}</td>"
        f"<td>{'' if v.min is None else v.min}</td><td>{'' if v.max is None else v.max}</td><td>{escape(v.description)}</td></tr>"
        for v in variables
    )
    sections = [f"<h2>This FMU</h2>\n<pre>{escape(module.__doc__ or '')}</pre>"]
    for name in spec.doc_modules:
        doc = importlib.import_module(f"auvsync_core.{name}").__doc__ or ""
        sections.append(f"<h2>Equations: <code>{name}</code></h2>\n<pre>{escape(doc)}</pre>")
    return (
        "<!DOCTYPE html>\n<html><head><meta charset='utf-8'>"
        f"<title>{spec.model_identifier}</title></head><body>\n"
        f"<h1>{spec.model_identifier} (auvsync {PROJECT_VERSION})</h1>\n"
        f"<p>FMI {spec.fmi}.0 co-simulation FMU of the auvsync project, built with "
        f"{'pythonfmu 0.7.0' if spec.fmi == 2 else 'pythonfmu3 ' + fmi3.PYTHONFMU3_VERSION}.  Equation numbers "
        "refer to X. Xiang, C. Liu, L. Lapierre, B. Jouvencel, <i>Synchronized path following control of "
        "multiple homogenous underactuated AUVs</i>, J. Syst. Sci. Complex. 25 (2012).  The default vehicle "
        "coefficients are REMUS 100's from T. Prestero, MSc thesis, MIT/WHOI 2001.</p>\n"
        "<p>Runtime: the model is Python code that imports only the standard library and the code bundled "
        "in <code>resources/</code>; it runs in the host's interpreter (Python hosts) or in a CPython "
        "runtime loaded by the FMU's binary (other hosts: the python3 named by <code>AUVSYNC_FMU_PYTHON</code>, "
        "else the one <code>auvsync build</code> recorded for the user of the machine it runs on, else the "
        "system's libpython, of the same minor version as at build time).  No other tool is needed "
        "(<code>needsExecutionTool=false</code>).</p>\n"
        + "\n".join(sections)
        + "\n<h2>Variables</h2>\n<table border='1'><tr><th>variable</th><th>causality</th><th>unit</th><th>start</th>"
        "<th>min</th><th>max</th><th>description</th></tr>\n"
        f"{rows}\n</table></body></html>\n"
    )


def build_fmu(spec: FmuSpec, out_dir: Path, recorded: tuple | None = None) -> Path:
    """Build one FMU into ``out_dir`` (an FMI 3 one into its ``fmi3/``); returns the path of the .fmu file.

    ``recorded``: the (executable, libpython) its .shim.cfg names (``auvsync build --python PATH``), or ()
    for none; None (the default): none in the FMU, and the builder's interpreter written into the user file
    (:mod:`.user_python`) that the loader shim reads on this machine (see :func:`.interpreter.shim_python`).
    """
    if recorded is None:
        try:
            record_builder_python()
        except InterpreterError as err:
            raise BuildError(str(err)) from None
        recorded = ()
    out_dir = Path(out_dir)
    target = out_dir / spec.file_name
    target.parent.mkdir(parents=True, exist_ok=True)
    variables, module = _declarations(spec)
    with tempfile.TemporaryDirectory(prefix="auvsync_build_") as tmp:
        tmp = Path(tmp)
        stage = tmp / "stage"
        stage.mkdir()
        try:
            script, bundle, tag = _stage(spec, stage)
        except fmi3.StageError as err:
            raise BuildError(str(err)) from None
        doc = tmp / "documentation"
        doc.mkdir()
        (doc / "index.html").write_text(_documentation(spec, module, variables))
        raw = tmp / "raw"
        tool, options = ("pythonfmu", ["--no-external-tool", "--handle-state", "--serialize-state"]) if spec.fmi == 2 else \
            ("pythonfmu3", fmi3.build_options())
        cmd = [sys.executable, "-m", tool, "build", "-f", str(script), "-d", str(raw), "--doc", str(doc), *options, str(bundle)]
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        done = subprocess.run(cmd, cwd=stage, capture_output=True, text=True, env=env)
        if done.returncode != 0:
            raise BuildError(f"{tool} failed to build {spec.model_identifier}:\n{done.stderr.strip()}")
        built = raw / f"{spec.model_identifier}.fmu"
        if not built.exists():
            raise BuildError(f"{tool} did not write {built.name} (found {sorted(p.name for p in raw.iterdir())})")
        if spec.fmi == 2:
            _write_fmi2(spec, built, target, variables, tag, tmp, recorded)
        else:
            _write_fmi3(spec, built, target, variables, tag, _compile_shim(tmp, fmi=3), recorded)
    return target


def _write_fmi2(spec: FmuSpec, built: Path, target: Path, variables, tag: str, tmp: Path, recorded: tuple) -> None:
    """pythonfmu's FMU rewritten into ``target``: its model description finished (its GUID that of the sources and
    declarations), the loader shim in front of its binary."""
    linux_binary = f"binaries/linux64/{spec.model_identifier}.so"
    shim = _compile_shim(tmp)
    guid = fmi3.instantiation_token(tag, variables)
    # a temporary name of its own beside the target, renamed when whole: two builds into one fmus/ (a job array)
    # do not write into each other's file, and a loader never sees half an FMU
    with atomic_path(target) as partial, zipfile.ZipFile(built) as src, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = finish_model_description(data, variables, spec, guid)
            if item.filename == linux_binary:
                # pythonfmu's binary moves aside; the shim takes its name (see src/fmu_shim)
                dst.writestr(_entry(f"binaries/linux64/{spec.model_identifier}_pythonfmu.so", 0o755), data)
                dst.writestr(_entry(linux_binary, 0o755), shim.read_bytes())
                dst.writestr(_entry(f"binaries/linux64/{spec.model_identifier}.shim.cfg", 0o644), shim_config(recorded, guid))
                continue
            item.compress_type = zipfile.ZIP_DEFLATED  # pythonfmu stores; the model description of a large fleet compresses 10x
            dst.writestr(item, data)


def _write_fmi3(spec: FmuSpec, built: Path, target: Path, variables, tag: str, shim: Path, recorded: tuple) -> None:
    """pythonfmu3's FMU rewritten into ``target``: its model description corrected (:mod:`.fmi3`), the arrays' names added,
    the loader shim (built for FMI 3) in front of its Linux binary, and pythonfmu3's C++ ``sources/`` left out.

    Those sources build pythonfmu3's binary alone, without the shim (which loads the interpreter and checks the
    instantiation token), and come without a ``buildDescription.xml``: a tool that compiled them would get an
    FMU that behaves otherwise.  The FMU carries binaries only, as the FMI 2 one does."""
    from auvsync_fmu_support.declare import UNITS, layout

    shape = layout(variables)
    token = fmi3.instantiation_token(tag, variables)
    linux_binary = fmi3.LINUX_BINARY.format(model_identifier=spec.model_identifier)
    stem = linux_binary[: -len(".so")]
    with atomic_path(target) as partial, zipfile.ZipFile(built) as src, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            if item.filename.startswith("sources/"):
                continue
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = fmi3.finish_model_description(data, shape, UNITS, token, spec.stop_time, spec.step_size)
            if item.filename == linux_binary:
                dst.writestr(_entry(f"{stem}_pythonfmu.so", 0o755), data)
                dst.writestr(_entry(linux_binary, 0o755), shim.read_bytes())
                dst.writestr(_entry(f"{stem}.shim.cfg", 0o644), shim_config(recorded, token))
                continue
            item.compress_type = zipfile.ZIP_DEFLATED
            dst.writestr(item, data)
        dst.writestr(_entry(fmi3.ARRAYS_RESOURCE, 0o644), fmi3.arrays_json(shape))


def _shim_flags(fmi: int, *extra: str) -> list:
    soname, _ = python_library()
    return ["-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-Wall", "-Wextra", *extra,
            f'-DAUVSYNC_SHIM_SONAME="{soname}"', *(["-DAUVSYNC_SHIM_FMI3"] if fmi == 3 else [])]


#: what the shim links besides libc
SHIM_LIBRARIES = ("-ldl", "-lpthread")


def shim_command(out: Path, fmi: int = 2, *extra: str) -> list:
    """The compiler's command that writes the loader shim to ``out``: for an FMI 2 FMU, or (``fmi`` 3,
    ``-DAUVSYNC_SHIM_FMI3``) for an FMI 3 one; ``extra`` flags before the source (the tests add ``-Werror``)."""
    return [os.environ.get("CC", "cc"), *_shim_flags(fmi, *extra), "-o", str(out), str(shim_source()), *SHIM_LIBRARIES]


def _compile_shim(tmp: Path, fmi: int = 2) -> Path:
    """The loader shim for an FMI 2 or FMI 3 FMU (:func:`shim_command`), compiled into ``tmp`` (or copied from
    :mod:`auvsync_orchestrator.common.filecache`, where a compile of the same source, flags and compiler is kept)."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise BuildError(f"a C compiler ({cc}) is needed to build the FMUs' loader shim (apt-get install gcc)")
    out = tmp / f"shim{fmi}.so"
    try:
        return filecache.compile_file([cc], _shim_flags(fmi), shim_source(), out, tail=SHIM_LIBRARIES)
    except filecache.CompileFailed as err:
        raise BuildError(f"compiling {shim_source().name} failed:\n{err.stderr}") from None


def _entry(name: str, mode: int) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, date_time=(2026, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o100000 | mode) << 16  # a regular file with these permissions
    return info


def is_current(spec: FmuSpec, fmu: Path) -> bool:
    """True when ``fmu`` exists and was built from the current sources of ``spec``."""
    try:
        with zipfile.ZipFile(fmu) as z:
            slave = z.read("resources/slavemodule.txt").decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return False
    return slave == f"{_bundle_tag(spec)}_slave"


def build_all(out_dir: Path, fleet_sizes=(), recorded: tuple | None = None, fmi: int = 2) -> list[Path]:
    """Build the vehicle and controller FMUs and the sync FMU for each fleet size; ``recorded``: see :func:`build_fmu`.

    ``fmi``: 2, or 3 (into ``out_dir/fmi3``).
    """
    todo = list(specs(fmi).values()) + [sync_spec(n, fmi) for n in fleet_sizes]
    return [build_fmu(spec, out_dir, recorded) for spec in todo]

