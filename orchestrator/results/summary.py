"""The summary of a run (``summary.json``): final values, synchronisation, network, sea, separation, preflight.

Figures of the fleet over time (the synchronisation error, the formation
error, the desired speeds) are computed here from a run's columns, for the
summary and for the figures.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..common.atomic import write_json_atomic
from ..fmus.system import SYNC
from ..scenario import formation_offsets, is_networked
from ..scenario import preflight as _preflight
from . import network as network_summary
from . import sea
from .separation import closest_approach, safety_warnings
from .store import Results, columns_of


def desired_speeds(results: Results, scenario) -> np.ndarray:
    """u_d of every vehicle at every recorded time, shape (T, N)."""
    if scenario.fleet:
        return columns_of(results, [f"{SYNC}.u_d_{i}" for i in range(1, len(scenario.vehicles) + 1)])
    return np.column_stack([np.full(results.time.shape, spec.u_d) for spec in scenario.vehicles])


def offsets_over_time(results: Results, scenario) -> np.ndarray:
    """The commanded along-path offsets o_i of the vehicles at every recorded time, shape (T, N)."""
    n = len(scenario.vehicles)
    f = formation_offsets(scenario)
    return np.array([f(float(t))[:n] for t in results.time])


def sync_errors(results: Results, scenario) -> np.ndarray:
    """max_ij |(s_hat_i - o_i) - (s_hat_j - o_j)| at every recorded time (virtual targets)."""
    n = len(scenario.vehicles)
    s_hat = columns_of(results, [f"{SYNC}.s_hat_{i}" for i in range(1, n + 1)])
    e = s_hat - offsets_over_time(results, scenario)
    return e.max(axis=1) - e.min(axis=1)


def along_path_positions(results: Results, scenario) -> np.ndarray:
    """Base-curve arc length of each vehicle's projection, xi + s_e / ratio [m], shape (T, N)."""
    xi, s_e, ratio = (columns_of(results, [f"{v.name}_ctrl.{var}" for v in scenario.vehicles]) for var in ("xi", "s_e", "path_ratio"))
    return xi + s_e / ratio


def formation_errors(results: Results, scenario) -> np.ndarray:
    """Largest deviation of the along-path inter-vehicle offsets from the commanded ones [m], per time."""
    rho = np.array([v.rho for v in scenario.vehicles])
    e = along_path_positions(results, scenario) - rho * offsets_over_time(results, scenario)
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
        row = _row_at(results.time, t_end)
        out.append({
            "t_start": ph.t_start,
            "t_end": t_end,
            "offsets": list(ph.offsets),
            "formation_error_abs_max": float(errors[row]),
        })
    return out


def _row_at(times, t) -> int:
    """The last row at or before t (to 1e-9 s; the first row if t is before it)."""
    return max(int(np.searchsorted(times, t + 1e-9, side="right")) - 1, 0)


def summary_steps(scenario, times) -> np.ndarray:
    """The communication points :func:`summarise` reads: the last one and the end of each formation phase.

    Recorded at full rate whatever the output interval, so the summary of a
    run does not depend on it.
    """
    steps = {len(times) - 1}
    if scenario.fleet and scenario.sync.schedule:
        for ph in scenario.sync.schedule[1:]:  # a phase ends where the next starts; the last one at the stop time
            steps.add(_row_at(times, min(ph.t_start, float(times[-1]))))
    return np.array(sorted(steps))


def summarise(results: Results, scenario, settings, stop_time, step_size, master, series=None, preflight=()) -> dict:
    """The summary of a run: final values and phases from ``results`` (its last row is the stop time);
    figures over time from ``series``, the recorded rows (``results`` itself when None); ``preflight``:
    the findings of :func:`auvsync_orchestrator.scenario.preflight.analyse`."""
    series = results if series is None else series
    last = -1
    names = [v.name for v in scenario.vehicles]
    u = [float(x) for x in columns_of(results, [f"{n}.u" for n in names])[last]]
    u_d = [float(x) for x in desired_speeds(results, scenario)[last]]

    def absmax(var):
        return max(abs(float(x)) for x in columns_of(results, [f"{n}_ctrl.{var}" for n in names])[last])

    summary = {
        "status": "completed",
        "scenario": scenario.name,
        "source": scenario.source,
        "engine": settings.engine,
        "master": master if settings.engine == "cosim" else None,
        "impl": getattr(settings, "impl", "python") if settings.engine == "cosim" else None,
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
        summary["final"]["sync_error_abs_max"] = float(sync_errors(results, scenario)[last])
        summary["final"].update(network_summary.sync_metrics(series.time, sync_errors(series, scenario)))
        summary["units"]["sync_error_abs_max"] = "normalised coordinate xi/rho (rad for rho = R on circles, m for rho = 1 m)"
        summary["units"]["sync_error_rms_tail"] = summary["units"]["sync_error_abs_max"]
        summary["units"]["sync_settling_time_s"] = "s"
        summary["consensus"] = network_summary.consensus_diagnostics(scenario)
        if is_networked(scenario):
            summary["network"] = network_summary.network_block(results, series, scenario, getattr(results, "network_events", None))
        if scenario.sync.schedule:
            summary["phases"] = formation_phases(results, scenario)
    _add_separation(summary, series, scenario)
    sea_figures = sea.summary(series, scenario)
    if sea_figures:
        summary["sea"] = sea_figures
        summary["units"].update(sea.UNITS)
    if settings.engine == "cosim":
        summary["fmu_step_time_s"] = getattr(results, "fmu_time_s", None)
    else:
        summary["rhs_evaluations"] = getattr(results, "rhs_evaluations", None)
    add_preflight(summary, preflight)
    return summary


def add_preflight(summary: dict, findings) -> None:
    """``preflight``: every finding; its warnings go first into ``warnings`` too."""
    summary["preflight"] = [f.as_dict() for f in findings]
    summary["warnings"] = _preflight.warnings(findings) + summary.get("warnings", [])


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

    return write_json_atomic(path, clean(summary), indent=2)  # a crash or a reader never sees half a summary
