"""Handlers of the commands for other FMI tools: ``auvsync export-fmu`` (the fleet as one FMU) and ``auvsync doctor``.

The work is library code (:mod:`orchestrator.fmus.container`,
:mod:`orchestrator.fmus.doctor`); these handlers load the input, call it,
print what it returns and choose the exit code (:data:`orchestrator.cli.EXIT_CODES`).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .commands import _build_missing_fmus, _os_error, error


def export_fmu(args) -> int:
    """``auvsync export-fmu SCENARIO OUT.fmu``: the scenario's wired system as one container FMU."""
    from .fmus.build import BuildError
    from .fmus.container import ContainerError, export_container, refusal
    from .scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
        why = refusal(scenario)  # before any FMU is built
        if why is not None:
            return error(why)
        _build_missing_fmus(args.fmus, scenario)
        path = export_container(scenario, args.out, args.fmus, fmi_version=args.fmi)
    except (ScenarioError, ContainerError) as err:
        return error(str(err))
    except BuildError as err:
        print(f"auvsync: {err}", file=sys.stderr)
        return 1
    except OSError as err:
        return error(_os_error(err))
    print(path)
    return 0


def doctor(args) -> int:
    """``auvsync doctor [FMU ...]``: what this machine needs to run the FMUs in another tool; 0 only if they would load."""
    from .fmus.doctor import DoctorError, examine, would_load

    fmus = [Path(f) for f in args.fmus] if args.fmus else sorted(Path(args.dir).glob("*.fmu")) + sorted(Path(args.dir).glob("fmi3/*.fmu"))
    if not fmus:
        return error(f"{args.dir}: no .fmu files (auvsync build writes them; or name FMU files)")
    try:
        findings = examine(fmus)
    except DoctorError as err:
        return error(str(err))
    for f in findings:
        print(f.line())
    ok = would_load(findings)
    failing = sum(f.ok is False for f in findings)
    print(f"auvsync doctor: {len(fmus)} FMU(s), {sum(f.ok is True for f in findings)} item(s) ok, {failing} failing: "
          + ("they would load in another tool on this machine" if ok else "fix the failing items first"))
    return 0 if ok else 1
