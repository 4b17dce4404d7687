"""What an extracted FMU holds: its nested FMUs (any container format) and what each of its binaries is.

* :func:`nested_fmus`: the FMUs inside a container FMU, whoever wrote it:
  fmpy's format (ours, ``auvsync export-fmu``, is fmpy's: ``resources/container.json``
  naming each component's folder ``resources/<path>/``), fmu-manipulation-toolbox's
  (``resources/container.txt`` and one folder per FMU under ``resources/``), and
  any other that keeps extracted FMUs (a folder with a ``modelDescription.xml``)
  or FMU archives (``*.fmu``) under ``resources/``;
* :func:`binary_kind`: what a platform binary is, read from the file itself
  (auvsync's loader shim, pythonfmu's own binary, fmpy's or
  fmu-manipulation-toolbox's container binary), not from the folder it sits in.

Nothing here runs an FMU.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

from .archive import safe_extract

#: (what the binary is, byte strings all found in it), first match wins; read from the binaries themselves:
#: fmpy 0.3.32's container_fmu binaries read resources/container.json, fmu-manipulation-toolbox 2.0's
#: container binaries resources/container.txt, pythonfmu's binaries (0.7.0, and pythonfmu3 0.3.4's) import the
#: module named in resources/slavemodule.txt
_SIGNATURES = (
    ("fmpy's container binary (fmpy.container_fmu)", (b"container.json",)),
    ("fmu-manipulation-toolbox's container binary", (b"container.txt",)),
    ("pythonfmu's own binary, without auvsync's loader shim (it needs libpython loaded already, or on Windows "
     "python3.dll on PATH)", (b"slavemodule.txt",)),
)


def binary_kind(path: Path) -> str:
    """What the binary file ``path`` is, in a few words."""
    name = path.name
    stem = name.split(".", 1)[0]
    if stem.endswith("_pythonfmu"):
        return "pythonfmu's binary behind auvsync's loader shim"
    if (path.parent / f"{stem}_pythonfmu{path.suffix}").is_file():
        return "auvsync's loader shim (finds libpython by itself)"
    if path.suffix == ".cfg":
        return "auvsync's loader shim's configuration"
    try:
        data = path.read_bytes()
    except OSError as err:
        return f"unreadable ({err.strerror})"
    for kind, needles in _SIGNATURES:
        if all(n in data for n in needles):
            return kind
    return "a binary auvsync does not know (the FMU's own)"


def _fmpy_components(resources: Path) -> tuple[list, list]:
    """(nested FMU folders, problems) of fmpy's container format, from resources/container.json."""
    try:
        config = json.loads((resources / "container.json").read_text(encoding="utf-8"))
        paths = [str(c["path"]) for c in config["components"]]
    except (OSError, ValueError, KeyError, TypeError) as err:
        return [], [f"resources/container.json cannot be read: {err}"]
    found, problems = [], []
    for p in dict.fromkeys(paths):  # a folder shared by several instances once
        folder = resources / p
        if (folder / "modelDescription.xml").is_file():
            found.append((p, folder))
        else:
            problems.append(f"resources/container.json names component folder {p!r}, which holds no modelDescription.xml")
    return found, problems


def nested_fmus(folder: Path, scratch: Path) -> tuple[list, list]:
    """(``[(label, extracted folder)]``, problems) of the FMUs inside the extracted FMU ``folder``; ``scratch``: where
    FMU archives found under ``resources/`` are extracted.  Empty for an FMU that is not a container."""
    resources = folder / "resources"
    if not resources.is_dir():
        return [], []
    if (resources / "container.json").is_file():
        return _fmpy_components(resources)
    found, problems = [], []
    for md in sorted(resources.rglob("modelDescription.xml"), key=lambda m: (len(m.parts), m)):
        if not any(f in md.parents for _, f in found):  # an FMU's own resources are its business, not the container's
            found.append((md.parent.relative_to(resources).as_posix(), md.parent))
    archives = [a for a in sorted(resources.rglob("*.fmu")) if not any(f in a.parents for _, f in found)]
    for k, archive in enumerate(archives):
        label = archive.relative_to(resources).as_posix()
        if not zipfile.is_zipfile(archive):
            problems.append(f"resources/{label} is not a zip archive")
            continue
        target = scratch / f"nested{k}"
        try:
            safe_extract(archive, target)
        except (zipfile.BadZipFile, ValueError, OSError) as err:
            problems.append(f"resources/{label} cannot be extracted: {err}")
            continue
        found.append((label, target))
    return found, problems


__all__ = ["binary_kind", "nested_fmus"]
