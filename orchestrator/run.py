"""Run a scenario with either engine and write ``results.csv`` and ``summary.json``.

* ``cosim``: the built FMUs wired by :mod:`orchestrator.master` - one vehicle
  FMU and one controller FMU per vehicle.
* ``reference``: the same closed loop as one ODE (:mod:`orchestrator.reference`).

Both write the same columns (``<vehicle>.<output>`` for the plant,
``<vehicle>_ctrl.<output>`` for the controller), so results compare directly.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller_fmu.path_parameters import parameters_from_path

from . import build
from .master import CoSimulation, CoSimulationError, Connection, Instance, Results
from .reference import simulate

ENGINES = ("cosim", "reference")
STATE = ("x", "y", "psi", "u", "v", "r")


@dataclass(frozen=True)
class RunSettings:
    engine: str = "cosim"
    master: str | None = None
    stop_time: float | None = None
    step_size: float | None = None


def fmu_paths(fmu_dir: Path, build_missing: bool = True) -> dict:
    """Paths of the built FMUs in ``fmu_dir``, building any that are missing."""
    fmu_dir = Path(fmu_dir)
    paths = {}
    for key, spec in build.SPECS.items():
        path = fmu_dir / f"{spec.model_identifier}.fmu"
        if not path.exists():
            if not build_missing:
                raise FileNotFoundError(f"{path} is missing; run `auvsync build --out {fmu_dir}`")
            build.build_fmu(spec, fmu_dir)
        paths[key] = path
    return paths


def controller_parameters(scenario, spec) -> dict:
    values = dict(scenario.vehicle.coefficients())
    values.update({k: getattr(scenario.gains, k) for k in ("k0", "k1", "k2", "k3", "k4")})
    values.update(parameters_from_path(spec.path))
    values["lambda0"] = spec.lambda0
    values["s0"] = 0.0
    return values


def vehicle_parameters(scenario, spec) -> dict:
    values = dict(scenario.vehicle.coefficients())
    values.update(x0=spec.x0, y0=spec.y0, psi0=spec.psi0, u0=spec.u0, v0=spec.v0, r0=spec.r0)
    return values


def system(scenario, fmus: dict):
    """Instances, connections and fixed inputs of the wired single-vehicle loops."""
    instances, connections, fixed = [], [], {}
    for spec in scenario.vehicles:
        veh, ctrl = spec.name, f"{spec.name}_ctrl"
        instances.append(Instance(ctrl, fmus["controller"], controller_parameters(scenario, spec)))
        instances.append(Instance(veh, fmus["vehicle"], vehicle_parameters(scenario, spec)))
        connections += [Connection(f"{veh}.{name}", f"{ctrl}.{name}") for name in STATE]
        connections += [Connection(f"{ctrl}.F", f"{veh}.F"), Connection(f"{ctrl}.Gamma", f"{veh}.Gamma")]
        fixed[f"{ctrl}.u_d"] = spec.u_d
        fixed[f"{ctrl}.u_d_dot"] = 0.0
    return instances, connections, fixed


def run_cosim(scenario, fmu_dir, master, stop_time, step_size, progress=None) -> Results:
    fmus = fmu_paths(fmu_dir)
    instances, connections, fixed = system(scenario, fmus)
    sim = CoSimulation(instances, connections, fixed)
    return sim.run(stop_time, step_size, master, progress=progress)


def desired_speeds(results: Results, scenario) -> np.ndarray:
    """u_d of every vehicle at every recorded time, shape (T, N)."""
    cols = []
    for spec in scenario.vehicles:
        name = f"{spec.name}_ctrl.u_d"
        cols.append(results.column(name) if name in results.names else np.full(results.time.shape, spec.u_d))
    return np.column_stack(cols)


def summarise(results: Results, scenario, settings: RunSettings, stop_time, step_size, master) -> dict:
    last = -1
    names = [v.name for v in scenario.vehicles]
    u = [float(results.column(f"{n}.u")[last]) for n in names]
    u_d = [float(x) for x in desired_speeds(results, scenario)[last]]

    def absmax(var):
        return max(abs(float(results.column(f"{n}_ctrl.{var}")[last])) for n in names)

    summary = {
        "scenario": scenario.name,
        "source": scenario.source,
        "engine": settings.engine,
        "master": master if settings.engine == "cosim" else None,
        "n_vehicles": len(names),
        "vehicles": names,
        "stop_time": float(results.time[last]),
        "requested_stop_time": stop_time,
        "step_size": step_size,
        "steps": int(results.steps),
        "wall_time_s": results.wall_time_s,
        "final": {
            "u": u,
            "u_d": u_d,
            "cross_track_abs_max": absmax("y_e"),
            "along_track_abs_max": absmax("s_e"),
            "heading_error_abs_max": absmax("psi_e"),
        },
        "units": {
            "u": "m/s",
            "u_d": "m/s",
            "cross_track_abs_max": "m",
            "along_track_abs_max": "m",
            "heading_error_abs_max": "rad",
            "wall_time_s": "s",
        },
    }
    if settings.engine == "cosim":
        summary["fmu_step_time_s"] = results.fmu_time_s
    else:
        summary["rhs_evaluations"] = int(getattr(results, "rhs_evaluations", 0))
    return summary


def write_results(results: Results, out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "results.csv"
    data = np.column_stack([results.time, results.values])
    np.savetxt(path, data, delimiter=",", header=",".join(["time"] + results.names), comments="", fmt="%.17g")
    return path


def write_summary(summary: dict, out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "summary.json"

    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    path.write_text(json.dumps(clean(summary), indent=2) + "\n")
    return path


def run_scenario(scenario, settings: RunSettings, out_dir: Path, fmu_dir: Path, progress=None):
    """Run, write both files, return (results, summary).

    If the co-simulation fails part-way, what was computed is written first
    and the error is raised again.
    """
    exp = scenario.experiment
    stop_time = settings.stop_time if settings.stop_time is not None else exp.stop_time
    step_size = settings.step_size if settings.step_size is not None else exp.step_size
    master = settings.master or exp.master
    out_dir = Path(out_dir)
    if settings.engine == "cosim":
        try:
            results = run_cosim(scenario, fmu_dir, master, stop_time, step_size, progress)
        except CoSimulationError as err:
            if err.partial is not None and err.partial.steps >= 0 and len(err.partial.time):
                write_results(err.partial, out_dir)
            raise
    elif settings.engine == "reference":
        results = simulate(scenario, stop_time, step_size)
    else:
        raise ValueError(f"engine must be one of {ENGINES}, got {settings.engine!r}")
    write_results(results, out_dir)
    summary = summarise(results, scenario, settings, stop_time, step_size, master)
    write_summary(summary, out_dir)
    return results, summary
