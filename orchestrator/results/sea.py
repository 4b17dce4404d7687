"""The sea and the actuators in a run's summary: ``summary.json``'s ``sea`` block.

The current's speed range and the largest applied force and torque against
the limits (:func:`summary`).  The current's arrows on the trajectory figure
are :func:`auvsync_orchestrator.results.figures.sea.draw_current`.
"""

from __future__ import annotations

import numpy as np

from ..scenario import vehicle_limits

#: units of the figures in ``summary.json``'s ``sea`` block
UNITS = {
    "current_speed_min": "m/s",
    "current_speed_max": "m/s",
    "F_applied_min": "N",
    "F_applied_max": "N",
    "Gamma_applied_abs_max": "N m",
    "command_beyond_limits_fraction": "1",
}


def summary(results, scenario) -> dict:
    """Current speed range, and the applied forces against the limits, over the whole run.

    ``command_beyond_limits_fraction``: share of the samples at which the
    controller asked for more than the actuators give (F or Gamma outside
    the limits), i.e. the law ran in saturation.
    """
    out = {}
    names = [v.name for v in scenario.vehicles]
    if scenario.current is not None and f"{names[0]}.Vc_x" in results.names:
        speeds = np.concatenate([np.hypot(results.column(f"{n}.Vc_x"), results.column(f"{n}.Vc_y")) for n in names])
        out["current_speed_min"] = float(speeds.min())
        out["current_speed_max"] = float(speeds.max())
    limited = [vehicle_limits(scenario, spec) for spec in scenario.vehicles]
    if any(lim.name != "none" for lim in limited) and f"{names[0]}.F_applied" in results.names:
        rows = []
        for spec, lim in zip(scenario.vehicles, limited):
            F = results.column(f"{spec.name}.F_applied")
            G = results.column(f"{spec.name}.Gamma_applied")
            F_cmd = results.column(f"{spec.name}_ctrl.F")
            G_cmd = results.column(f"{spec.name}_ctrl.Gamma")
            beyond = (F_cmd > lim.F_max) | (F_cmd < lim.F_min) | (np.abs(G_cmd) > lim.Gamma_max)
            rows.append({
                "vehicle": spec.name,
                "limits": lim.name,
                "F_applied_min": float(F.min()),
                "F_applied_max": float(F.max()),
                "Gamma_applied_abs_max": float(np.abs(G).max()),
                "command_beyond_limits_fraction": float(np.mean(beyond)),
            })
        out["actuators"] = rows
    return out
