"""Run ``auvsync`` with the fault-injection FMU added to the scenario's system (tests only).

    python tests/faulty/run_with_fault.py FAULTY.fmu FAULT FAULT_TIME -- run SCENARIO [options]

adds an instance ``saboteur`` of FAULTY.fmu (parameters ``fault`` = the index
of FAULT in the FMU's list of faults, ``fault_time``) to what
:func:`auvsync_orchestrator.run.system` wires, then calls :func:`auvsync_orchestrator.cli.main`
with the arguments after ``--``.  Its outputs are recorded like any other.
"""

from __future__ import annotations

import sys
from pathlib import Path

#: the values of the ``fault`` parameter of the Python test FMU (auvsync_test_faulty.py) and of the C one (c/)
FAULTS = ("none", "error", "fatal", "raise", "nan", "hang", "hang_native", "raise_get", "inf_growth", "hang_get")
C_FAULTS = ("none", "error", "fatal", "get_error", "nan", "hang_native")


def add_saboteur(fmu: Path, fault: str, fault_time: float):
    from auvsync_orchestrator import run
    from auvsync_orchestrator.fmus.system import Instance

    wired = run.system

    def system(scenario, fmus):
        instances, connections, fixed, signals = wired(scenario, fmus)
        faults = C_FAULTS if Path(fmu).stem.endswith("C") else FAULTS
        saboteur = Instance("saboteur", Path(fmu), {"fault": faults.index(fault), "fault_time": float(fault_time)})
        return instances + [saboteur], connections, fixed, signals

    run.system = system
    return wired


def main(argv) -> int:
    split = argv.index("--")
    fmu, fault, fault_time = argv[:split]
    add_saboteur(Path(fmu), fault, float(fault_time))
    from auvsync_orchestrator.cli import main as cli_main

    return cli_main(argv[split + 1:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
