"""Handlers of the commands for other FMI tools: ``auvsync export-fmu`` (the fleet as one FMU) and ``auvsync doctor``.

The work is library code (:mod:`auvsync_orchestrator.fmus.container`,
:mod:`auvsync_orchestrator.fmus.doctor`); these handlers load the input, call it,
print what it returns and choose the exit code (:data:`auvsync_orchestrator.cli.EXIT_CODES`).
"""

from __future__ import annotations

from pathlib import Path

from .commands import error, export_with


def export_fmu(args) -> int:
    """``auvsync export-fmu SCENARIO OUT.fmu``: the scenario's wired system as one container FMU (the FMI 2 FMUs inside)."""
    from .fmus.container import ContainerError, export_container, refusal

    return export_with(args, refusal, 2, lambda scenario: export_container(scenario, args.out, args.fmus, fmi_version=args.fmi,
                                                                           impl=args.impl),
                       ContainerError)


def _doctor_files(args) -> tuple[list, list | None]:
    """(FMU files, their names) the doctor checks: those named, else every .fmu file of --dir and of its fmi3/ folder."""
    from .fmus.doctor import DoctorError, check_paths

    if args.fmus:
        check_paths(args.fmus)
        return [Path(f) for f in args.fmus], None
    c = getattr(args, "impl", "python") == "c"
    folder = Path(args.dir) / ("c" if c else "")
    build = "auvsync build --impl c" if c else "auvsync build"
    if not folder.exists():
        raise DoctorError(f"{folder}: does not exist ({build} writes the FMUs there; or name FMU files)")
    if not folder.is_dir():
        raise DoctorError(f"{folder}: is not a folder (name it as an FMU without --dir)")
    fmus = sorted(folder.glob("*.fmu")) + sorted(folder.glob("fmi3/*.fmu"))
    if not fmus:
        raise DoctorError(f"{folder}: no .fmu files ({build} writes them; or name FMU files)")
    return fmus, [f.relative_to(folder).as_posix() for f in fmus]


def doctor(args) -> int:
    """``auvsync doctor [FMU ...]``: what this machine needs to run the FMUs in another tool; 0 only if they would load."""
    from .fmus.doctor import DoctorError, examine, would_load

    try:
        fmus, names = _doctor_files(args)
        findings = examine(fmus, names=names)
    except DoctorError as err:
        return error(str(err))
    for f in findings:
        print(f.line())
    ok = would_load(findings)
    failing = sum(f.ok is False for f in findings)
    print(f"auvsync doctor: {len(fmus)} FMU(s), {sum(f.ok is True for f in findings)} item(s) ok, {failing} failing: "
          + ("they would load in another tool on this machine" if ok else "fix the failing items first"))
    return 0 if ok else 1
