"""The sea in a run's figures: the current's arrows on the trajectory figure (:func:`draw_current`).

The sea in ``summary.json`` is :mod:`auvsync_orchestrator.results.sea`'s.
"""

from __future__ import annotations

import numpy as np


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
