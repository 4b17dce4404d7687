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
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller_fmu.path_parameters import parameters_from_path
from sync_fmu.slave import link_capacity

from . import build, network_summary, network_table, sea
from .faults import RunInterrupted, signal_name
from .interrupts import stop_on_signals
from .master import Connection, CoSimulation, CoSimulationError, Instance, Results
from .scenario import formation_offsets
from .separation import closest_approach, safety_warnings

ENGINES = ("cosim", "reference")
STATE = ("x", "y", "psi", "u", "v", "r")
COMMANDS = ("F", "Gamma", "F_dot", "Gamma_dot")


@dataclass(frozen=True)
class RunSettings:
    engine: str = "cosim"
    master: str | None = None
    stop_time: float | None = None
    step_size: float | None = None
    #: end an FMU call that takes longer than this [s] (None: no watchdog)
    fmu_timeout: float | None = None


def fmu_paths(fmu_dir: Path, n_vehicles: int | None = None) -> dict:
    """Paths of the built FMUs in ``fmu_dir`` (and the sync FMU for a fleet).

    An FMU that is missing, or was built from other sources than the current
    ones, is built first.
    """
    fmu_dir = Path(fmu_dir)
    specs = dict(build.SPECS)
    if n_vehicles is not None:
        specs["sync"] = build.sync_spec(n_vehicles)
    paths = {}
    for key, spec in specs.items():
        path = fmu_dir / f"{spec.model_identifier}.fmu"
        if not build.is_current(spec, path):
            build.build_fmu(spec, fmu_dir)
        paths[key] = path
    return paths


def controller_parameters(scenario, spec) -> dict:
    values = sea.controller_parameters(scenario, spec)
    values.update({k: getattr(scenario.gains, k) for k in ("k0", "k1", "k2", "k3", "k4")})
    values.update(parameters_from_path(spec.path))
    values["lambda0"] = spec.lambda0
    values["s0"] = 0.0
    values["xi0"] = spec.xi0
    values["speed_mode"] = 1 if scenario.speed_reference == "total" else 0
    return values


def sync_parameters(scenario) -> dict:
    """The sync FMU's parameters: bands, normalisation lengths, the edge list and the network."""
    n = len(scenario.vehicles)
    values = {}
    for i, (spec, band) in enumerate(zip(scenario.vehicles, scenario.sync.bands), start=1):
        values.update({f"rho_{i}": spec.rho, f"u_min_{i}": band.u_min, f"u_max_{i}": band.u_max})
    values.update(network_table.fmu_parameters(scenario.network, n, link_capacity(n)))
    return values


def vehicle_parameters(scenario, spec) -> dict:
    values = sea.vehicle_parameters(scenario, spec)
    values.update(x0=spec.x0, y0=spec.y0, psi0=spec.psi0, u0=spec.u0, v0=spec.v0, r0=spec.r0)
    return values


SYNC = "sync"


def system(scenario, fmus: dict):
    """Instances, connections, fixed inputs and time signals of the wired system.

    Per vehicle: a controller ``<name>_ctrl`` and a vehicle ``<name>``.  A
    fleet adds one sync instance ``sync``: controller i's xi, xi_dot,
    path_ratio, path_ratio_dot feed its inputs xi_i, ...; its u_d_i and
    u_d_dot_i feed controller i; the formation offsets are signals of time.
    Without a sync block each controller gets its constant u_d.
    """
    instances, connections, fixed, signals = [], [], {}, []
    for i, spec in enumerate(scenario.vehicles, start=1):
        veh, ctrl = spec.name, f"{spec.name}_ctrl"
        instances.append(Instance(ctrl, fmus["controller"], controller_parameters(scenario, spec)))
        instances.append(Instance(veh, fmus["vehicle"], vehicle_parameters(scenario, spec)))
        connections += [Connection(f"{veh}.{name}", f"{ctrl}.{name}") for name in STATE]
        connections += [Connection(f"{ctrl}.{name}", f"{veh}.{name}") for name in COMMANDS]
        connections += [Connection(f"{veh}.{a}", f"{ctrl}.{b}") for a, b in sea.CONNECTIONS]
        fixed.update({f"{veh}.{name}": value for name, value in sea.FIXED_VEHICLE_INPUTS.items()})
        if scenario.fleet:
            connections += [
                Connection(f"{ctrl}.xi", f"{SYNC}.xi_{i}"),
                Connection(f"{ctrl}.xi_dot", f"{SYNC}.xi_dot_{i}"),
                Connection(f"{ctrl}.path_ratio", f"{SYNC}.ratio_{i}"),
                Connection(f"{ctrl}.path_ratio_dot", f"{SYNC}.ratio_dot_{i}"),
                Connection(f"{veh}.x", f"{SYNC}.x_{i}"),
                Connection(f"{veh}.y", f"{SYNC}.y_{i}"),
                Connection(f"{SYNC}.u_d_{i}", f"{ctrl}.u_d"),
                Connection(f"{SYNC}.u_d_dot_{i}", f"{ctrl}.u_d_dot"),
            ]
        else:
            fixed[f"{ctrl}.u_d"] = spec.u_d
            fixed[f"{ctrl}.u_d_dot"] = 0.0
    if scenario.fleet:
        n = len(scenario.vehicles)
        instances.append(Instance(SYNC, fmus["sync"], sync_parameters(scenario)))
        refs = [f"{SYNC}.offset_{i}" for i in range(1, n + 1)] + [f"{SYNC}.offset_dot_{i}" for i in range(1, n + 1)]
        signals.append((refs, formation_offsets(scenario)))
    return instances, connections, fixed, signals


def is_networked(scenario) -> bool:
    """A fleet whose vehicles exchange packets (not the paper's ideal network)."""
    return scenario.fleet and scenario.network is not None and scenario.network.mac != "ideal"


def run_cosim(scenario, fmu_dir, master, stop_time, step_size, progress=None, fmu_timeout=None, on_abandon=None,
              event_log=None) -> Results:
    """Co-simulate; ``event_log``: a file for the sync FMU's packet events (read back into ``network_events``)."""
    fmus = fmu_paths(fmu_dir, len(scenario.vehicles) if scenario.fleet else None)
    instances, connections, fixed, signals = system(scenario, fmus)
    if event_log is not None and is_networked(scenario):
        instances = [Instance(i.name, i.fmu, {**i.parameters, "event_log": str(event_log)}) if i.name == SYNC else i for i in instances]
    sim = CoSimulation(instances, connections, fixed, signals=signals)
    results = sim.run(stop_time, step_size, master, progress=progress, fmu_timeout=fmu_timeout, on_abandon=on_abandon)
    if event_log is not None and is_networked(scenario):
        results.network_events = network_summary.read_event_log(event_log)
    return results


def desired_speeds(results: Results, scenario) -> np.ndarray:
    """u_d of every vehicle at every recorded time, shape (T, N)."""
    cols = []
    for i, spec in enumerate(scenario.vehicles, start=1):
        if scenario.fleet:
            cols.append(results.column(f"{SYNC}.u_d_{i}"))
        else:
            cols.append(np.full(results.time.shape, spec.u_d))
    return np.column_stack(cols)


def _offsets_over_time(results: Results, scenario) -> np.ndarray:
    n = len(scenario.vehicles)
    f = formation_offsets(scenario)
    return np.array([f(float(t))[:n] for t in results.time])


def sync_errors(results: Results, scenario) -> np.ndarray:
    """max_ij |(s_hat_i - o_i) - (s_hat_j - o_j)| at every recorded time (virtual targets)."""
    n = len(scenario.vehicles)
    s_hat = np.column_stack([results.column(f"{SYNC}.s_hat_{i}") for i in range(1, n + 1)])
    e = s_hat - _offsets_over_time(results, scenario)
    return e.max(axis=1) - e.min(axis=1)


def along_path_positions(results: Results, scenario) -> np.ndarray:
    """Base-curve arc length of each vehicle's projection, xi + s_e / ratio [m], shape (T, N)."""
    cols = []
    for v in scenario.vehicles:
        c = f"{v.name}_ctrl."
        cols.append(results.column(c + "xi") + results.column(c + "s_e") / results.column(c + "path_ratio"))
    return np.column_stack(cols)


def formation_errors(results: Results, scenario) -> np.ndarray:
    """Largest deviation of the along-path inter-vehicle offsets from the commanded ones [m], per time."""
    rho = np.array([v.rho for v in scenario.vehicles])
    e = along_path_positions(results, scenario) - rho * _offsets_over_time(results, scenario)
    return e.max(axis=1) - e.min(axis=1)


def formation_phases(results: Results, scenario) -> list:
    phases = scenario.sync.schedule
    errors = formation_errors(results, scenario)
    t_stop = float(results.time[-1])
    out = []
    for k, ph in enumerate(phases):
        t_end = phases[k + 1].t_start if k + 1 < len(phases) else t_stop
        t_end = min(t_end, t_stop)
        if ph.t_start > t_stop:
            break
        row = int(np.argmin(np.abs(results.time - t_end)))
        if results.time[row] > t_end + 1e-9 and row > 0:
            row -= 1
        out.append({
            "t_start": ph.t_start,
            "t_end": t_end,
            "offsets": list(ph.offsets),
            "formation_error_abs_max": float(errors[row]),
        })
    return out


def summarise(results: Results, scenario, settings: RunSettings, stop_time, step_size, master) -> dict:
    last = -1
    names = [v.name for v in scenario.vehicles]
    u = [float(results.column(f"{n}.u")[last]) for n in names]
    u_d = [float(x) for x in desired_speeds(results, scenario)[last]]

    def absmax(var):
        return max(abs(float(results.column(f"{n}_ctrl.{var}")[last])) for n in names)

    summary = {
        "status": "completed",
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
    if scenario.fleet:
        errors = sync_errors(results, scenario)
        summary["final"]["sync_error_abs_max"] = float(errors[last])
        summary["final"].update(network_summary.sync_metrics(results.time, errors))
        summary["units"]["sync_error_abs_max"] = "normalised coordinate xi/rho (rad for rho = R on circles, m for rho = 1 m)"
        summary["units"]["sync_error_rms_tail"] = summary["units"]["sync_error_abs_max"]
        summary["units"]["sync_settling_time_s"] = "s"
        summary["consensus"] = network_summary.consensus_diagnostics(scenario)
        if is_networked(scenario):
            summary["network"] = network_summary.network_block(results, scenario, getattr(results, "network_events", None))
        if scenario.sync.schedule:
            summary["phases"] = formation_phases(results, scenario)
    _add_separation(summary, results, scenario)
    sea_figures = sea.summary(results, scenario)
    if sea_figures:
        summary["sea"] = sea_figures
        summary["units"].update(sea.UNITS)
    if settings.engine == "cosim":
        summary["fmu_step_time_s"] = results.fmu_time_s
    else:
        summary["rhs_evaluations"] = results.rhs_evaluations
    return summary


def _add_separation(summary: dict, results: Results, scenario) -> None:
    """final.min_separation_m (time, pair) for two or more vehicles; warnings below [sync] safety_distance."""
    closest = closest_approach(results, scenario)
    if closest is None:
        return
    summary["final"].update(closest)
    summary["units"].update(min_separation_m="m", min_separation_time_s="s")
    if scenario.sync is not None and scenario.sync.safety_distance is not None:
        summary["safety_distance_m"] = scenario.sync.safety_distance
    summary["warnings"] = safety_warnings(results, scenario)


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


def run_scenario(scenario, settings: RunSettings, out_dir: Path, fmu_dir: Path, progress=None, results_csv: bool = True):
    """Run, write both files, return (results, summary).

    If the co-simulation fails part-way, what was computed is written first
    and the error is raised again.  ``results_csv=False`` writes only
    ``summary.json`` (campaigns: a 450 s case1 makes a ~100 MB results.csv).
    """
    exp = scenario.experiment
    stop_time = settings.stop_time if settings.stop_time is not None else exp.stop_time
    step_size = settings.step_size if settings.step_size is not None else exp.step_size
    master = settings.master or exp.master
    out_dir = Path(out_dir)
    if settings.engine == "cosim":
        def keep(err, status):
            write_stopped(err, status, scenario, settings, stop_time, step_size, master, out_dir)

        def abandon(err):  # the watchdog's last resort: the process ends right after this
            keep(err, "failed")
            sys.stderr.write(f"auvsync: run failed: {err}\nauvsync: results so far and summary.json written to {out_dir}\n")
            sys.stderr.flush()

        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            results = run_cosim(scenario, fmu_dir, master, stop_time, step_size, progress, settings.fmu_timeout, abandon,
                                event_log=out_dir / "network_events.csv")
        except CoSimulationError as err:
            keep(err, "failed")
            raise
        except RunInterrupted as err:
            keep(err, "interrupted")
            raise
    elif settings.engine == "reference":
        from .reference import simulate  # scipy: imported only when asked for (it costs a second or two)

        try:
            with stop_on_signals() as stop:
                results = simulate(scenario, stop_time, step_size, progress=progress, stop=stop)
        except RunInterrupted as err:
            write_stopped(err, "interrupted", scenario, settings, stop_time, step_size, master, out_dir)
            raise
        if is_networked(scenario):
            network_summary.write_event_log(results.network_events, out_dir / "network_events.csv")
    else:
        raise ValueError(f"engine must be one of {ENGINES}, got {settings.engine!r}")
    if results_csv:
        write_results(results, out_dir)
    summary = summarise(results, scenario, settings, stop_time, step_size, master)
    write_summary(summary, out_dir)
    return results, summary


def write_stopped(err, status, scenario, settings, stop_time, step_size, master, out_dir: Path) -> None:
    """Write what a failed or interrupted run computed: ``results.csv`` (when a row was recorded) and ``summary.json``.

    The summary has ``status`` ("failed" or "interrupted"), the time reached, and
    for a failure ``error`` (kind, message, instance, variable, time); for an
    interrupt ``signal``.  The figures of a completed run's summary follow when
    they can be computed from the partial results.
    """
    partial = err.partial
    summary = {}
    if partial is not None and len(partial.time):
        write_results(partial, out_dir)
        try:
            summary = summarise(partial, scenario, settings, stop_time, step_size, master)
        except (ValueError, IndexError, ZeroDivisionError, FloatingPointError) as why:
            summary = {"summary_error": f"the figures of the partial results could not be computed: {why}"}
    summary.update({
        "status": status,
        "scenario": scenario.name,
        "source": scenario.source,
        "engine": settings.engine,
        "master": master if settings.engine == "cosim" else None,
        "requested_stop_time": stop_time,
        "step_size": step_size,
        "time_reached": float(partial.time[-1]) if partial is not None and len(partial.time) else None,
        "rows": int(len(partial.time)) if partial is not None else 0,
    })
    if status == "interrupted":
        summary["signal"] = signal_name(err.signum)
    else:
        summary["error"] = err.details()
    write_summary(summary, out_dir)
