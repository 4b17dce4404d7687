"""The sea and the actuators in a run's summary and figures.

* ``summary.json``'s ``sea`` block: the current's speed range and the largest
  applied force and torque against the limits (:func:`summary`);
* the current's arrows on the trajectory figure (:func:`draw_current`).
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


def draw_current(ax, results, scenario, arrows_per_vehicle: int = 12, length: float = 0.08) -> None:
    """Arrows of the current at the vehicles, at instants along their tracks (trajectory figure).

    The largest arrow is ``length`` x the fleet's larger extent (in x or y) long, in the
    data's units; the axes' data limits take in every arrow's tip, so none
    is cut at the edge.
    """
    if scenario.current is None or scenario.current.still:
        return
    names = [v.name for v in scenario.vehicles]
    if f"{names[0]}.Vc_x" not in results.names:
        return
    rows = np.linspace(0, len(results.time) - 1, arrows_per_vehicle).astype(int)
    xs = np.concatenate([results.column(f"{n}.x")[rows] for n in names])
    ys = np.concatenate([results.column(f"{n}.y")[rows] for n in names])
    us = np.concatenate([results.column(f"{n}.Vc_x")[rows] for n in names])
    vs = np.concatenate([results.column(f"{n}.Vc_y")[rows] for n in names])
    peak = float(np.max(np.hypot(us, vs)))
    if not peak > 0.0:
        return
    extent = max(float(np.ptp(np.concatenate([results.column(f"{n}.{c}") for n in names]))) for c in ("x", "y"))
    scale = peak / (length * max(extent, 1.0))  # (m/s) per m of arrow
    ax.quiver(xs, ys, us, vs, color="tab:cyan", alpha=0.8, width=0.004, zorder=3, angles="xy", scale_units="xy", scale=scale,
              label=f"current (largest {peak:.2f} m/s)")
    ax.update_datalim(np.column_stack([xs + us / scale, ys + vs / scale]))
    ax.autoscale_view()
