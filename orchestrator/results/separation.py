"""Separation between vehicles: pairwise distances, the closest approach, safety warnings.

The distance between vehicles i and j is the horizontal distance between their
recorded positions, d_ij(t) = |(x_i, y_i) - (x_j, y_j)| [m], on the recorded
time grid (so an approach shorter than a communication step can be missed by
at most v_rel h / 2).  ``[sync] safety_distance`` sets the distance below which
a run is reported: one warning per pair, with the first time it came closer,
the time spent closer and the closest distance.

The cost stays linear in the fleet: with more than :data:`DIRECT_UP_TO`
vehicles a k-d tree per recorded time (scipy's ``cKDTree``) finds the pairs
that can matter, the closest ones or those within the safety distance, and
only their distances are computed; with :func:`numpy.hypot`, as for a small
fleet, so both ways give the same numbers to the last bit and the same pair
on a tie.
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


#: fleets up to this size compare every pair at every time (faster below it: measured, 301 times, 0.15 s against
#: 0.56 s at 64 vehicles, even at 128, 4.8 s against 1.3 s at 256); larger ones ask a k-d tree which pairs to compare
DIRECT_UP_TO = 128
#: the tree's distances (a square root of a sum of squares) and np.hypot's differ by a few ulps: its candidates
#: are taken this much (relative) beyond the bound, and the bound is then applied to np.hypot's distances
_SLACK = 1e-9


def _direct(xs, ys) -> bool:
    """Compare every pair: a small fleet, or positions that are not all finite (a diverged run; no tree takes them)."""
    return xs.shape[1] <= DIRECT_UP_TO or not (np.isfinite(xs).all() and np.isfinite(ys).all())


def _distance(xs, ys, rows, i, j):
    """np.hypot's distance of the pairs (i < j) at ``rows``, computed as _pair_blocks computes it."""
    return np.hypot(xs[rows, j] - xs[rows, i], ys[rows, j] - ys[rows, i])


def _closest_direct(xs, ys):
    best = None
    for i, js, D in _pair_blocks(xs, ys):
        row, k = np.unravel_index(int(np.argmin(D)), D.shape)
        if best is None or D[row, k] < best[0]:
            best = (float(D[row, k]), int(row), i, int(js[k]))
    return best


def _closest_by_tree(xs, ys):
    """As _closest_direct: the smallest distance, and of the pairs at it the first (i, then time, then j)."""
    from scipy.spatial import cKDTree

    rows, firsts, seconds = [], [], []
    for row in range(xs.shape[0]):
        points = np.column_stack([xs[row], ys[row]])
        tree = cKDTree(points)
        nearest, _ = tree.query(points, k=2)
        bound = float(nearest[:, 1].min())
        pairs = tree.query_pairs(bound * (1.0 + _SLACK) + 1e-300, output_type="ndarray")
        if len(pairs) == 0:  # (coincident points: the tree's bound is 0 and query_pairs returns them)
            continue
        rows.append(np.full(len(pairs), row))
        firsts.append(pairs.min(axis=1))
        seconds.append(pairs.max(axis=1))
    row, i, j = (np.concatenate(a) for a in (rows, firsts, seconds))
    d = _distance(xs, ys, row, i, j)
    at = np.flatnonzero(d == d.min())
    first = at[np.lexsort((j[at], row[at], i[at]))[0]]
    return float(d[first]), int(row[first]), int(i[first]), int(j[first])


def closest_approach(results, scenario) -> dict | None:
    """The smallest distance between any two vehicles over the run, when and between whom (None for one vehicle)."""
    names, xs, ys = _positions(results, scenario)
    if xs.shape[1] < 2:
        return None
    best = _closest_direct(xs, ys) if _direct(xs, ys) else _closest_by_tree(xs, ys)
    d, row, i, j = best
    return {"min_separation_m": d, "min_separation_time_s": float(results.time[row]), "min_separation_pair": [names[i], names[j]]}


def _close_pairs(xs, ys, limit: float):
    """(i, js, D) as _pair_blocks yields them, for the pairs that came closer than ``limit`` only (i < j, in order)."""
    if _direct(xs, ys):
        for i, js, D in _pair_blocks(xs, ys):
            keep = (D < limit).any(axis=0)
            if keep.any():
                yield i, js[keep], D[:, keep]
        return
    from scipy.spatial import cKDTree

    found = set()
    for row in range(xs.shape[0]):
        tree = cKDTree(np.column_stack([xs[row], ys[row]]))
        found.update(map(tuple, tree.query_pairs(limit * (1.0 + _SLACK), output_type="ndarray").tolist()))
    everywhere = np.arange(xs.shape[0])
    by_first = {}
    for a, b in found:
        by_first.setdefault(min(a, b), []).append(max(a, b))
    for i in sorted(by_first):
        js = np.array(sorted(by_first[i]))
        D = np.column_stack([_distance(xs, ys, everywhere, i, j) for j in js])
        keep = (D < limit).any(axis=0)
        if keep.any():
            yield i, js[keep], D[:, keep]


def safety_warnings(results, scenario) -> list:
    """One message per pair of vehicles that came closer than ``[sync] safety_distance`` (empty without one)."""
    limit = scenario.sync.safety_distance if scenario.sync is not None else None
    if limit is None:
        return []
    names, xs, ys = _positions(results, scenario)
    t = results.time
    dt = np.diff(t, append=t[-1]) if len(t) > 1 else np.zeros(1)
    out = []
    for i, js, D in _close_pairs(xs, ys, limit):
        for k, j in enumerate(js):
            close = D[:, k] < limit
            first = int(np.argmax(close))
            worst = int(np.argmin(D[:, k]))
            out.append(
                f"{names[i]} and {names[j]} came closer than the safety distance {limit:g} m: first at t = {t[first]:.2f} s, "
                f"for {float(dt[close].sum()):.2f} s in all, closest {D[worst, k]:.3f} m at t = {t[worst]:.2f} s"
            )
    return out
