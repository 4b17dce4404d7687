"""Write the golden 2 s runs of every built-in scenario (both engines) used by tests/test_sea.py.

They were written once, from the still-water, unlimited code before the
current and the actuator limits existed (commit 0e9ae3e), so that the test
can show the new code reproduces the old to 1e-12.  The scenarios added by
the network and survey work (case1_acoustic, case1_triggered, survey_*)
were written the same way from the merged tree just before the current and
the limits came in (commit bdbbf01).  Run from the worktree
root with the FMUs built in ``fmus/``; rewriting them later only makes sense
after a deliberate change of the still-water behaviour.
"""

from pathlib import Path

import numpy as np

from auvsync_orchestrator.reference.engine import simulate
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import builtin_names, load_scenario

OUT = Path(__file__).parent

if __name__ == "__main__":
    for name in builtin_names():
        sc = load_scenario(name)
        for engine in ("cosim", "reference"):
            res = run_cosim(sc, Path("fmus"), "gauss-seidel", 2.0, 0.01) if engine == "cosim" else simulate(sc, 2.0, 0.01)
            data = np.column_stack([res.time, res.values])[::10]
            header = ",".join(["time"] + res.names)
            np.savetxt(OUT / f"golden_{name}_{engine}.csv", data, delimiter=",", header=header, comments="", fmt="%.17g")
