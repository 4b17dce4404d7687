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


def _positions(results, scenario):
    names = [v.name for v in scenario.vehicles]
    xs = np.column_stack([results.column(f"{n}.x") for n in names])
    ys = np.column_stack([results.column(f"{n}.y") for n in names])
    return names, xs, ys


def _pair_blocks(xs, ys):
    """For each vehicle i, (i, js, D) with D[t, k] the distance to vehicle js[k] > i: O(T N) memory at a time, not O(T N^2)."""
    n = xs.shape[1]
    for i in range(n - 1):
        js = np.arange(i + 1, n)
        yield i, js, np.hypot(xs[:, js] - xs[:, i:i + 1], ys[:, js] - ys[:, i:i + 1])


def pairwise_distances(results, scenario):
    """(pairs, D): the index pairs (i, j), i < j, and D[t, k] = distance of pair k at recorded time t [m] (all in memory)."""
    _, xs, ys = _positions(results, scenario)
    pairs = list(itertools.combinations(range(xs.shape[1]), 2))
    if not pairs:
        return pairs, np.zeros((len(results.time), 0))
    i, j = np.array(pairs).T
    return pairs, np.hypot(xs[:, i] - xs[:, j], ys[:, i] - ys[:, j])


def closest_approach(results, scenario) -> dict | None:
    """The smallest distance between any two vehicles over the run, when and between whom (None for one vehicle)."""
    names, xs, ys = _positions(results, scenario)
    best = None
    for i, js, D in _pair_blocks(xs, ys):
        row, k = np.unravel_index(int(np.argmin(D)), D.shape)
        if best is None or D[row, k] < best[0]:
            best = (float(D[row, k]), int(row), i, int(js[k]))
    if best is None:
        return None
    d, row, i, j = best
    return {"min_separation_m": d, "min_separation_time_s": float(results.time[row]), "min_separation_pair": [names[i], names[j]]}


def safety_warnings(results, scenario) -> list:
    """One message per pair of vehicles that came closer than ``[sync] safety_distance`` (empty without one)."""
    limit = scenario.sync.safety_distance if scenario.sync is not None else None
    if limit is None:
        return []
    names, xs, ys = _positions(results, scenario)
    t = results.time
    dt = np.diff(t, append=t[-1]) if len(t) > 1 else np.zeros(1)
    out = []
    for i, js, D in _pair_blocks(xs, ys):
        for k, j in enumerate(js):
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
