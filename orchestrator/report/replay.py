"""What the report's replay of the fleet draws, from a run's folder, as one JSON-ready dict (:func:`replay_data`).

* ``t``: the times of the frames [s], recorded rows (all of them up to
  :data:`MAX_FRAMES`, else that many spread evenly over the run: the frames
  show the recorded values, never an interpolation);
* ``vehicles``: per vehicle its name, colour, ``x``, ``y`` [m] and ``psi``
  [rad] at those times, and its path (``path_x``, ``path_y`` [m], empty when
  the scenario could not be loaded);
* ``links``: the pairs the formation lines join, ``[i, j, t_on, t_off]`` (0-based,
  times in s, None: unbounded);
* ``packets``: every reception of the packet log, ``[t_sent, t_end, sender,
  receiver, outcome]``: drawn as a line from sender to receiver while
  ``t_sent <= t < t_end``;
* ``error``: the strip under the map, its ``label`` and ``values`` at the frames;
* ``bounds``: ``[x_min, x_max, y_min, y_max]`` of everything drawn [m].
"""

from __future__ import annotations

import math

import numpy as np

from ..results.figures.animate import error_strip, flights, formation_links, path_points

#: at most this many frames are embedded (a 450 s run at 0.01 s has 45,001 rows)
MAX_FRAMES = 1500
#: decimals kept of positions [m] and headings [rad] (0.1 mm, 0.1 mrad)
DECIMALS = 4
#: points of each path drawn
PATH_POINTS = 400
#: the colours of the vehicles, matplotlib's default cycle (as in the figures)
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


def frame_rows(n_rows: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """The recorded rows shown as frames: every one up to ``max_frames``, else that many evenly spread, first and last included."""
    if n_rows <= max_frames:
        return np.arange(n_rows)
    return np.unique(np.round(np.linspace(0, n_rows - 1, max_frames)).astype(np.int64))


def _rounded(values) -> list:
    return [round(float(v), DECIMALS) for v in values]


def _finite_or_none(value: float):
    return float(value) if math.isfinite(value) and abs(value) < 1e29 else None


def replay_data(results, names, scenario=None, events=None) -> dict:
    """The replay of the run ``results`` (``time``, ``column(name)``) of the vehicles ``names``, as a JSON-ready dict.

    ``scenario``: the run's scenario (None: no paths, no formation lines, and the
    strip shows the worst cross-track error); ``events``: its packet log (None: no packets).
    """
    rows = frame_rows(len(results.time))
    t = results.time[rows]
    vehicles = []
    specs = {v.name: v for v in scenario.vehicles} if scenario is not None else {}
    for k, name in enumerate(names):
        x, y = results.column(f"{name}.x")[rows], results.column(f"{name}.y")[rows]
        psi = np.unwrap(results.column(f"{name}.psi"))[rows]
        px, py = (_rounded(c) for c in path_points(specs[name], results, PATH_POINTS)) if name in specs else ([], [])
        vehicles.append({"name": name, "colour": COLOURS[k % len(COLOURS)], "x": _rounded(x), "y": _rounded(y), "psi": _rounded(psi),
                         "path_x": px, "path_y": py})
    xs = np.concatenate([np.asarray(v["x"] + v["path_x"]) for v in vehicles])
    ys = np.concatenate([np.asarray(v["y"] + v["path_y"]) for v in vehicles])
    if scenario is not None:
        label, err = error_strip(results, scenario)
    else:
        label = "cross-track error |y_e| [m]"
        err = np.max(np.column_stack([np.abs(results.column(f"{n}_ctrl.y_e")) for n in names]), axis=1)
    return {
        "t": [float(v) for v in t],
        "vehicles": vehicles,
        "links": [[int(i), int(j), _finite_or_none(on), _finite_or_none(off)] for i, j, on, off in
                  (formation_links(scenario) if scenario is not None else [])],
        "packets": [[f.t_sent, f.t_end, f.sender, f.receiver, f.outcome] for f in flights(events)],
        "error": {"label": label, "values": [float(f"{v:.4g}") for v in err[rows]]},
        "bounds": [float(xs.min()), float(xs.max()), float(ys.min()), float(ys.max())],
    }
