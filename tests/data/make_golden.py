import numpy as np, sys
from pathlib import Path
from orchestrator.scenario import load_scenario, builtin_names
from orchestrator.run import run_cosim
from orchestrator.reference import simulate
out = Path("tests/data")
for name in builtin_names():
    sc = load_scenario(name)
    for engine in ("cosim", "reference"):
        if engine == "cosim":
            res = run_cosim(sc, Path("fmus"), "gauss-seidel", 2.0, 0.01)
        else:
            res = simulate(sc, 2.0, 0.01)
        data = np.column_stack([res.time, res.values])[::10]
        np.savetxt(out / f"golden_{name}_{engine}.csv", data, delimiter=",", header=",".join(["time"] + res.names), comments="", fmt="%.17g")
        print(name, engine, data.shape)
