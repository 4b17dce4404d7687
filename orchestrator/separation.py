"""Separation between vehicles: pairwise distances, the closest approach, safety warnings.

The distance between vehicles i and j is the horizontal distance between their
recorded positions, d_ij(t) = |(x_i, y_i) - (x_j, y_j)| [m], on the recorded
time grid (so an approach shorter than a communication step can be missed by
at most v_rel h / 2).  ``[sync] safety_distance`` sets the distance below which
a run is reported: one warning per pair, with the first time it came closer,
the time spent closer and the closest distance.
"""

from __future__ import annotations

import itertools

import numpy as np


def pairwise_distances(results, scenario):
    """(pairs, D): the index pairs (i, j), i < j, and D[t, k] = distance of pair k at recorded time t [m]."""
    names = [v.name for v in scenario.vehicles]
    xs = np.column_stack([results.column(f"{n}.x") for n in names])
    ys = np.column_stack([results.column(f"{n}.y") for n in names])
    pairs = list(itertools.combinations(range(len(names)), 2))
    if not pairs:
        return pairs, np.zeros((len(results.time), 0))
    i, j = np.array(pairs).T
    return pairs, np.hypot(xs[:, i] - xs[:, j], ys[:, i] - ys[:, j])


def closest_approach(results, scenario) -> dict | None:
    """The smallest distance between any two vehicles over the run, when and between whom (None for one vehicle)."""
    pairs, D = pairwise_distances(results, scenario)
    if not pairs:
        return None
    row, k = np.unravel_index(int(np.argmin(D)), D.shape)
    names = [v.name for v in scenario.vehicles]
    i, j = pairs[k]
    return {"min_separation_m": float(D[row, k]), "min_separation_time_s": float(results.time[row]),
            "min_separation_pair": [names[i], names[j]]}


def safety_warnings(results, scenario) -> list:
    """One message per pair of vehicles that came closer than ``[sync] safety_distance`` (empty without one)."""
    limit = scenario.sync.safety_distance if scenario.sync is not None else None
    if limit is None:
        return []
    pairs, D = pairwise_distances(results, scenario)
    names = [v.name for v in scenario.vehicles]
    t = results.time
    dt = np.diff(t, append=t[-1]) if len(t) > 1 else np.zeros(1)
    out = []
    for k, (i, j) in enumerate(pairs):
        close = D[:, k] < limit
        if not close.any():
            continue
        first = int(np.argmax(close))
        worst = int(np.argmin(D[:, k]))
        out.append(
            f"{names[i]} and {names[j]} came closer than the safety distance {limit:g} m: first at t = {t[first]:.2f} s, "
            f"for {float(dt[close].sum()):.2f} s in all, closest {D[worst, k]:.3f} m at t = {t[worst]:.2f} s"
        )
    return out
