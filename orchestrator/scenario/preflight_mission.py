"""Pre-flight: the mission as planned, sampled (see :mod:`auvsync_orchestrator.scenario.preflight`'s docstring).

Every vehicle's virtual target in the synchronised formation, its path's
curvature and ratio ds/dxi there, and the speeds the law commands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvsync_core.ops import array_ops
from auvsync_core.paths import Circle, Line, Offset

from .spec import formation_offsets

#: path spacing of the samples at the synchronised speed [m]
SAMPLE_SPACING = 0.25
#: most samples in time; fewer for large fleets (pairs x samples stays below PAIR_SAMPLES)
MAX_SAMPLES = 20001
PAIR_SAMPLES = 4_000_000


#: the most steps of one walk along a path (:func:`_walk`)
WALK_STEPS = 1 << 18


def _base(path):
    while isinstance(path, Offset):
        path = path.base
    return path


def _arc_parameterised(curve) -> bool:
    return isinstance(curve, (Line, Circle)) or getattr(curve, "kind", "") == "waypoints"


def _walk(curve, origin: float, length: float, direction: int, ops, step: float = 0.1):
    """(lambdas, arc lengths from ``origin``) walking ``direction`` until ``length`` metres are covered.

    Steps of ``step`` metres, longer on a long walk (at most :data:`WALK_STEPS` of them: a mission of
    thousands of kilometres is sampled every few metres, and check stays within a second).
    """
    step = max(step, length / WALK_STEPS)
    lam_end, arc_end = origin, 0.0
    sig_end = sigma = float(curve.at(origin).sigma)
    lams, arcs = [np.array([origin])], [np.array([0.0])]
    for chunk in range(64):  # chunks of steps of about ``step`` metres, 256 at first, growing to 65536
        if arc_end >= length:
            break
        dlam = step / max(sigma, 1e-9)
        lam = lam_end + direction * dlam * np.arange(1, 1 + (256 << min(chunk, 8)))
        sig = np.broadcast_to(np.asarray(curve.at(lam, ops).sigma, dtype=float), lam.shape)
        arc = arc_end + np.cumsum(0.5 * (np.concatenate([[sig_end], sig[:-1]]) + sig) * dlam)
        lams.append(lam)
        arcs.append(arc)
        lam_end, arc_end, sig_end = float(lam[-1]), float(arc[-1]), float(sig[-1])
        sigma = float(sig.max())
    return np.concatenate(lams), np.concatenate(arcs)


def _parameter_at_arc(curve, origin: float, targets, ops):
    """lambda at the arc lengths ``targets`` [m] along ``curve`` measured from lambda = ``origin``."""
    targets = np.asarray(targets, dtype=float)
    if _arc_parameterised(curve):
        return origin + targets
    lam_r, arc_r = _walk(curve, origin, max(float(targets.max()), 0.0) + 1.0, 1, ops)
    lam_l, arc_l = _walk(curve, origin, max(-float(targets.min()), 0.0) + 1.0, -1, ops)
    lams = np.concatenate([lam_l[::-1], lam_r[1:]])
    arcs = np.concatenate([-arc_l[::-1], arc_r[1:]])
    return np.interp(targets, arcs, lams)


def _arc_to(curve, lam: float, ops) -> float:
    """Arc length of ``curve`` from lambda = 0 to ``lam`` [m] (what the sync FMU calls xi0)."""
    if _arc_parameterised(curve) or lam == 0.0:
        return float(lam)
    grid = np.linspace(0.0, lam, 4001)
    sig = np.asarray(curve.at(grid, ops).sigma, dtype=float) * np.ones_like(grid)
    return float(np.sum(0.5 * (sig[1:] + sig[:-1]) * np.diff(grid)))


@dataclass
class Mission:
    """The scenario's paths sampled as planned (see the module docstring); arrays of shape (S, N) unless noted."""

    names: list
    t: np.ndarray  # (S,)
    lam: np.ndarray
    x: np.ndarray
    y: np.ndarray
    c_c: np.ndarray  # signed curvature of each vehicle's own path [1/m]
    ratio: np.ndarray  # ds/dxi
    U: np.ndarray  # commanded speed along the own path, synchronised [m/s]
    U_top: np.ndarray  # the fastest speed the law can command there [m/s]
    #: per vehicle: normalised speed terms (u_hat_0, half-range (u_max - u_min)/4) [1/s]; None without sync
    bands: list | None = None


def plan(scenario, stop_time: float | None = None) -> Mission:
    """Sample the mission of ``scenario`` over [0, stop_time] (the experiment's stop time by default)."""
    ops = array_ops()
    T = float(stop_time if stop_time is not None else scenario.experiment.stop_time)
    vs = scenario.vehicles
    n = len(vs)
    if scenario.fleet:
        bands = scenario.sync.bands
        u0 = bands[0].mid
        fast = max(v.rho * (u0 + (b.u_max - b.u_min) / 4.0) for v, b in zip(vs, bands))
    else:
        fast = max(v.u_d for v in vs)
    pairs = max(n * (n - 1) // 2, 1)
    S = int(min(MAX_SAMPLES, max(201, math.ceil(T * fast / SAMPLE_SPACING) + 1), max(201, PAIR_SAMPLES // pairs)))
    t = np.linspace(0.0, T, S)
    cols = {k: [] for k in ("lam", "x", "y", "c_c", "ratio", "U", "U_top")}
    if scenario.fleet:
        offsets = formation_offsets(scenario)
        o = np.array([offsets(float(tk)) for tk in t])  # (S, 2N): offsets, then their rates
        o, o_dot = o[:, :n], o[:, n:]
        e0 = [_arc_to(_base(v.path), v.lambda0, ops) / v.rho - o[0, i] for i, v in enumerate(vs)]
        c = float(np.mean(e0)) + u0 * t
    for i, v in enumerate(vs):
        if scenario.fleet:
            xi = v.rho * (c + o[:, i])
            lam = _parameter_at_arc(_base(v.path), 0.0, xi, ops)
        else:
            lam = _parameter_at_arc(v.path, v.lambda0, v.u_d * t, ops)
        pt = v.path.at(lam, ops)
        ones = np.ones_like(t)
        ratio = np.asarray(pt.ratio, dtype=float) * ones
        if scenario.fleet:
            b = scenario.sync.bands[i]
            U = v.rho * ratio * (u0 + o_dot[:, i])
            U_top = v.rho * ratio * (u0 + (b.u_max - b.u_min) / 4.0 + o_dot[:, i])
        else:
            U = U_top = v.u_d * ones
        for key, value in (("lam", lam), ("x", pt.x), ("y", pt.y), ("c_c", pt.c_c), ("ratio", ratio), ("U", U), ("U_top", U_top)):
            cols[key].append(np.asarray(value, dtype=float) * ones)
    stacked = {k: np.column_stack(v) for k, v in cols.items()}
    band_terms = [(b.mid, (b.u_max - b.u_min) / 4.0) for b in scenario.sync.bands] if scenario.fleet else None
    return Mission([v.name for v in vs], t, bands=band_terms, **stacked)
