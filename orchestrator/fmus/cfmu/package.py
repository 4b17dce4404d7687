"""A C FMU archive: its flat ``sources/``, the generated headers, the description and each platform's binary.

``sources/`` holds every file the FMU compiles from, side by side (the
shared FMI layer, the C core, the model's folder, the generated
``variables.h`` and ``network_size.h``, the FMI headers of the standard): ``cc -shared -fPIC
-I. *.c -lm`` in that folder builds the binary, and the binaries shipped
are compiled from exactly that folder.  FMI 2 lists the files in the
description's ``<SourceFiles>``, FMI 3 in ``sources/buildDescription.xml``.

The FMU's token is a UUID of those sources (the header without its token)
and of its description, so the same sources build the same FMU.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from ... import PROJECT_VERSION
from ...common.atomic import atomic_path
from .. import build, fmi3
from . import compile as cc
from . import description, header

#: the C sources (src/auvsync_c; package auvsync_c once installed)
C_ROOT = build.source_folder("auvsync_c")
#: the FMI headers of each version that the sources need (from fmpy's c-code/)
_FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
                3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
#: where a C FMU goes in an FMU folder: <dir>/c/ (FMI 2) and <dir>/c/fmi3/ (FMI 3), the Python FMUs' identifiers
C_SUBDIR = "c"
#: the resource that holds :func:`build_key` (what :func:`is_current` compares)
BUILD_KEY = "resources/build_key.txt"


def model_folder(spec, root: Path | None = None) -> Path:
    """The model's own C folder: src/auvsync_c/vehicle for the vehicle_fmu package (under ``root`` if given)."""
    return (root or C_ROOT) / spec.package.removesuffix("_fmu")


def file_name(spec) -> str:
    """The C FMU's place relative to the FMU folder (beside the Python FMUs, in c/)."""
    return f"{C_SUBDIR}/{spec.file_name}"


def source_files(spec, models: Path | None = None) -> dict:
    """name -> path of every source the FMU is built from (flat: names must not collide), the header excepted.

    ``models``: a folder that holds the model folders instead of src/auvsync_c (a test's model).
    """
    folder = model_folder(spec, models)
    if not (folder / "model.c").is_file():
        raise build.BuildError(f"{spec.model_identifier}: {folder}/model.c does not exist "
                               "(the C model is not written yet)")
    fmi = C_ROOT / "fmi"
    paths = [fmi / "model.h", fmi / "instance.h", fmi / "instance.c", fmi / f"fmi{spec.fmi}Functions.c"]
    paths += sorted((C_ROOT / "core").glob("*.[ch]")) + sorted(folder.glob("*.[ch]"))
    headers = cc.fmi_headers()
    paths += [headers / name for name in _FMI_HEADERS[spec.fmi]]
    out = {}
    for path in paths:
        if path.name in out:
            raise build.BuildError(f"{spec.model_identifier}: two sources named {path.name} ({out[path.name]}, {path})")
        out[path.name] = path
    return out


def build_description(spec, names) -> bytes:
    """FMI 3's ``sources/buildDescription.xml``: the C files, the flags, libm."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    config = ET.SubElement(root, "BuildConfiguration", modelIdentifier=spec.model_identifier)
    files = ET.SubElement(config, "SourceFileSet", language="C99", compilerOptions=" ".join(cc.FLAGS))
    for name in names:
        if name.endswith(".c"):
            ET.SubElement(files, "SourceFile", name=name)
    ET.SubElement(files, "IncludeDirectory", name=".")
    ET.SubElement(config, "Library", name="m", description="the C mathematical library")
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def _normalised(python_xml: bytes) -> bytes:
    """The Python FMU's description without what changes from build to build (date, GUID/token)."""
    text = re.sub(rb'\s(generationDateAndTime|guid|instantiationToken)="[^"]*"', b"", python_xml)
    return text


def build_c_fmu(spec, out_dir: Path, platforms=None, python_xml: bytes | None = None,
                models: Path | None = None) -> tuple[Path, list]:
    """Build the C FMU of ``spec`` into ``out_dir/c/``; returns its path and the platforms it has no binary for.

    ``platforms``: names of :data:`compile.PLATFORMS` that must be built (a missing compiler is an error);
    None: every platform whose compiler is installed (the others returned).  ``models``: see :func:`source_files`.
    """
    names = [p.name for p in cc.PLATFORMS if spec.fmi == 3 or p.fmi2_folder]
    wanted = names if platforms is None else [n for n in names if n in platforms]
    missing = [n for n in wanted if not cc.BY_NAME[n].available()]
    if platforms is not None and missing:
        p = cc.BY_NAME[missing[0]]
        raise build.BuildError(f"{spec.model_identifier}: no compiler for {p.name} ({p.command()}; apt-get install {p.package})")
    variables, _ = build._declarations(spec)
    python_xml = description.python_description(spec) if python_xml is None else python_xml
    sources = source_files(spec, models)
    draft = header.generate(spec, variables, python_xml, "")
    size_text = header.network_size(spec)
    token = description.token(draft.encode(), size_text.encode(), _normalised(python_xml),
                              *(name.encode() + b"\0" + path.read_bytes() for name, path in sorted(sources.items())))
    text = header.generate(spec, variables, python_xml, token)
    names_all = sorted([*sources, "variables.h", "network_size.h"])
    xml = description.c_description(_normalised(python_xml), spec.fmi, token,
                                    names_all if spec.fmi == 2 else (), PROJECT_VERSION)
    target = Path(out_dir) / file_name(spec)
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="auvsync_cfmu_") as tmp:
        folder = Path(tmp) / "sources"
        folder.mkdir()
        for name, path in sources.items():
            shutil.copyfile(path, folder / name)
        (folder / "variables.h").write_text(text)
        (folder / "network_size.h").write_text(size_text)
        binaries = {}
        for name in wanted:
            if name in missing:
                continue
            platform = cc.BY_NAME[name]
            out = Path(tmp) / f"{name}{platform.suffix}"
            cc.compile_library(platform, sorted(folder.glob("*.c")), folder, out)
            folder_name = name if spec.fmi == 3 else platform.fmi2_folder
            binaries[f"binaries/{folder_name}/{spec.model_identifier}{platform.suffix}"] = out
        with atomic_path(target) as partial, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(build._entry("modelDescription.xml", 0o644), xml)
            for entry, path in binaries.items():
                z.writestr(build._entry(entry, 0o755), path.read_bytes())
            z.writestr(build._entry(BUILD_KEY, 0o644), build_key(spec, models) + "\n")
            for name in names_all:
                z.writestr(build._entry(f"sources/{name}", 0o644), (folder / name).read_bytes())
            if spec.fmi == 3:
                from auvsync_fmu_support.declare import layout

                z.writestr(build._entry("sources/buildDescription.xml", 0o644), build_description(spec, names_all))
                z.writestr(build._entry(fmi3.ARRAYS_RESOURCE, 0o644), fmi3.arrays_json(layout(variables)))
    return target, missing


#: (spec, models, the bundle tag, the signature of the C sources) -> build key (read again when a source changed)
_KEYS: dict = {}


def build_key(spec, models: Path | None = None) -> str:
    """What a C FMU is built from, as one hash: the Python FMU's sources and declarations, and the C sources."""
    sources = sorted(source_files(spec, models).items())
    tag = build._bundle_tag(spec)
    key = (spec, models, tag, build.stat_signature(path for _, path in sources))
    if key not in _KEYS:
        digest = hashlib.sha256(tag.encode())
        for name, path in sources:
            digest.update(name.encode() + b"\0" + path.read_bytes())
        _KEYS[key] = digest.hexdigest()
    return _KEYS[key]


def is_current(spec, fmu: Path) -> bool:
    """True when the C FMU ``fmu`` exists and was built from the current sources (its ``resources/build_key.txt``)."""
    try:
        with zipfile.ZipFile(fmu) as z:
            key = z.read(BUILD_KEY).decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return False
    try:
        return key == build_key(spec)
    except build.BuildError:
        return False


def build_all(out_dir: Path, fleet_sizes=(), fmi_versions=(2, 3), platforms=None) -> tuple[list, list]:
    """The C vehicle, controller and sync FMUs (one per fleet size) of each FMI version into ``out_dir/c/``.

    Returns the paths written and the platforms without a binary (no compiler installed), each once;
    ``platforms`` as :func:`build_c_fmu`'s.
    """
    paths, missing = [], []
    for fmi in fmi_versions:
        for spec in [*build.specs(fmi).values(), *(build.sync_spec(n, fmi) for n in fleet_sizes)]:
            path, lacking = build_c_fmu(spec, out_dir, platforms)
            paths.append(path)
            missing += [name for name in lacking if name not in missing]
    return paths, missing
