"""Separation between vehicles: pairwise distances, the closest approach, safety warnings.

The distance between vehicles i and j is the horizontal distance between their
recorded positions, d_ij(t) = |(x_i, y_i) - (x_j, y_j)| [m], on the recorded
time grid (so an approach shorter than a communication step can be missed by
at most v_rel h / 2).  ``[sync] safety_distance`` sets the distance below which
a run is reported: one warning per pair, with the first time it came closer,
the time spent closer and the closest distance.

The cost stays linear in the fleet (times N log N for the sort) for fleets
that are spread out: a sweep (:func:`_near_in_sweep`) sorts the vehicles at
every recorded time along the axis, x or y, where they spread wider; a pair
can be closer than a bound only if it is that close along the axis, so
the sweep compares each vehicle with its 1st, 2nd, ... successor in that order,
all recorded times at once, until no gap is within the bound.  The bound
is the safety distance, or for the closest approach the smallest distance
between successors (a distance some pair has, so the closest pair is within
it).  Only those pairs' distances are computed, with :func:`numpy.hypot` as
for every pair, so the figures are those of comparing every pair to the
last bit, and so is the pair chosen on a tie.  Positions that are not all
finite (a diverged run) are compared pair by pair (:func:`_pair_blocks`).
"""

from __future__ import annotations

import itertools

import numpy as np

from .store import columns_of


def _positions(results, scenario):
    names = [v.name for v in scenario.vehicles]
    xy = columns_of(results, [f"{n}.{axis}" for axis in "xy" for n in names])
    return names, xy[:, :len(names)], xy[:, len(names):]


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


#: the sweep's gaps (one subtraction) and np.hypot's distances may differ in the last ulp: its candidates are
#: taken this much (relative) beyond the bound, and the bound is then applied to np.hypot's distances
_SLACK = 1e-9


def _finite(xs, ys) -> bool:
    """Positions a sweep can sort (a diverged run's are compared pair by pair)."""
    return bool(np.isfinite(xs).all() and np.isfinite(ys).all())


def _distance(xs, ys, rows, i, j):
    """np.hypot's distance of the pairs (i < j) at ``rows``, computed as _pair_blocks computes it."""
    return np.hypot(xs[rows, j] - xs[rows, i], ys[rows, j] - ys[rows, i])


def _sweep(xs, ys):
    """Per recorded time, the vehicles sorted along the axis of wider spread: (sorted coordinates, vehicle order)."""
    along_x = np.ptp(xs, axis=1) >= np.ptp(ys, axis=1)
    u = np.where(along_x[:, None], xs, ys)
    order = np.argsort(u, axis=1, kind="stable")
    return np.take_along_axis(u, order, axis=1), order


def _near_in_sweep(sorted_u, order, bound: float):
    """(rows, i, j), i < j: every pair whose gap along the sweep's axis is at most ``bound``, at every time.

    In sorted order the gap to the k-th successor grows with k, so once no gap to a k-th successor is
    within the bound, none further is.
    """
    found = []
    for k in range(1, sorted_u.shape[1]):
        rows, at = np.nonzero(sorted_u[:, k:] - sorted_u[:, :-k] <= bound)
        if rows.size == 0:
            break
        a, b = order[rows, at], order[rows, at + k]
        found.append((rows, np.minimum(a, b), np.maximum(a, b)))
    if not found:
        return (np.empty(0, dtype=np.intp),) * 3
    return tuple(np.concatenate(part) for part in zip(*found))


def _closest_direct(xs, ys):
    best = None
    for i, js, D in _pair_blocks(xs, ys):
        row, k = np.unravel_index(int(np.argmin(D)), D.shape)
        if best is None or D[row, k] < best[0]:
            best = (float(D[row, k]), int(row), i, int(js[k]))
    return best


def _closest_by_sweep(xs, ys):
    """As _closest_direct: the smallest distance, and of the pairs at it the first (i, then time, then j)."""
    sorted_u, order = _sweep(xs, ys)
    rows = np.arange(xs.shape[0])[:, None]
    a, b = order[:, :-1], order[:, 1:]
    successors = _distance(xs, ys, np.broadcast_to(rows, a.shape), np.minimum(a, b), np.maximum(a, b))
    bound = float(successors.min())
    row, i, j = _near_in_sweep(sorted_u, order, bound * (1.0 + _SLACK))
    d = _distance(xs, ys, row, i, j)
    at = np.flatnonzero(d == d.min())
    first = at[np.lexsort((j[at], row[at], i[at]))[0]]
    return float(d[first]), int(row[first]), int(i[first]), int(j[first])


def closest_approach(results, scenario) -> dict | None:
    """The smallest distance between any two vehicles over the run, when and between whom (None for one vehicle)."""
    names, xs, ys = _positions(results, scenario)
    if xs.shape[1] < 2:
        return None
    d, row, i, j = _closest_by_sweep(xs, ys) if _finite(xs, ys) else _closest_direct(xs, ys)
    return {"min_separation_m": d, "min_separation_time_s": float(results.time[row]), "min_separation_pair": [names[i], names[j]]}


def _close_pairs(xs, ys, limit: float):
    """(i, js, D) as _pair_blocks yields them, for the pairs that came closer than ``limit`` only (i < j, in order)."""
    if not _finite(xs, ys):
        for i, js, D in _pair_blocks(xs, ys):
            keep = (D < limit).any(axis=0)
            if keep.any():
                yield i, js[keep], D[:, keep]
        return
    row, i, j = _near_in_sweep(*_sweep(xs, ys), limit * (1.0 + _SLACK))
    close = _distance(xs, ys, row, i, j) < limit
    pairs = np.unique(np.column_stack([i[close], j[close]]), axis=0)  # sorted by i, then j
    everywhere = np.arange(xs.shape[0])[:, None]
    for first in np.unique(pairs[:, 0]):
        js = pairs[pairs[:, 0] == first, 1]
        yield int(first), js, _distance(xs, ys, everywhere, first, js[None, :])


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
