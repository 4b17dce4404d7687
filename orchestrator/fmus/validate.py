"""Validation of built FMUs: fmpy's validator plus the project's own checks."""

from __future__ import annotations

import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.validation import validate_fmu

from .archive import ArchiveError, check_archive


def is_container(fmu: Path) -> bool:
    """True for a container FMU (FMUs inside its ``resources/``: fmpy's, ours, fmu-manipulation-toolbox's format)."""
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    return any(n in ("resources/container.json", "resources/container.txt") or
               (n.startswith("resources/") and (n.endswith("/modelDescription.xml") or n.endswith(".fmu"))) for n in names)


def extra_problems(fmu: Path) -> list:
    """Checks fmpy does not make: every variable has a description, every Real a unit, FMU state (but for a container).

    Our FMUs are built to save and restore their state; a container FMU's
    state is its container binary's, and fmpy's has none (it declares
    ``canGetAndSetFMUstate`` false, which is so).
    """
    md = read_model_description(str(fmu))
    problems = []
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        if not v.description:
            problems.append(f"variable {v.name!r} has no description")
        if v.type in ("Real", "Float64"):  # (FMI 2, FMI 3)
            if not v.unit:
                problems.append(f"variable {v.name!r} has no unit")
            elif v.unit not in units:
                problems.append(f"variable {v.name!r} has unit {v.unit!r} that is not in UnitDefinitions")
    if not md.coSimulation:
        problems.append("no Co-Simulation interface")
    elif not md.coSimulation.canGetAndSetFMUstate and not is_container(fmu):
        problems.append("canGetAndSetFMUstate is not true")
    return problems


def validate_dir(folder: Path) -> dict:
    """{fmu path: [problems]} for every .fmu in ``folder``."""
    report = {}
    for fmu in sorted(Path(folder).glob("*.fmu")):
        try:
            check_archive(fmu)
        except ArchiveError as err:  # not a zip, corrupt, or unsafe: fmpy's validator would raise
            report[fmu] = [str(err)]
            continue
        problems = list(validate_fmu(str(fmu)))
        try:
            problems += extra_problems(fmu)
        except Exception as err:  # a broken archive is a problem to report, not a crash
            problems.append(f"cannot read the model description: {err}")
        report[fmu] = problems
    return report
