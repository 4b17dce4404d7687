"""Steady states of the plant of :mod:`auvsync_core.vehicle_model`: top speed and steady turns.

What a vehicle can hold for as long as it likes, from eq. (3) with every
acceleration zero (u' = v' = r' = 0), the forces inside the actuator limits
(:class:`~auvsync_core.vehicle_model.ActuatorLimits`).  The pre-flight
analysis (:mod:`auvsync_orchestrator.scenario.preflight`) compares a scenario's commanded
speeds and path curvatures with these.  Still water; the coefficients'
signs as in :mod:`auvsync_core.vehicle_model` (they enter with a plus sign).

Top speed (straight run, v = r = 0)
    0 = F + X_u|u| u|u|  gives  u_top = sqrt(F_max / -X_u|u|)
    (REMUS 100: sqrt(8.6 / 1.62) = 2.30 m/s; infinite without drag or limit).

Steady turn at speed U on a circle of curvature kappa
    In a steady turn the velocity turns with the hull, so the course rate is
    r and the turn's curvature is kappa = r / v_t, v_t = sqrt(u^2 + v^2).
    U is the commanded speed: the total speed v_t when the controller tracks
    it (``speed_reference = "total"``: u = sqrt(U^2 - v^2)), else the surge
    speed u = U (then v_t = sqrt(U^2 + v^2)).  With r = kappa v_t:

        sway  (v' = 0):  m_ur u r = Y_uv u v + Y_v|v| v|v|             -> v
        yaw   (r' = 0):  Gamma = -(N_uv u v + N_v|v| v|v| + N_ur u r + N_r|r| r|r|)
        surge (u' = 0):  F     = -(X_u|u| u|u| + X_vv v^2)

    The sway equation gives the sideslip v (opposite in sign to r for a
    stern-dominant hull: Y_uv, Y_v|v| < 0 < m_ur), solved by bisection; the
    yaw equation then gives the torque the turn needs, the surge equation
    the thrust.  The turn can be held when |Gamma| <= Gamma_max and
    F_min <= F <= F_max.  For small sideslip the torque is about
    Gamma ~ -N_r|r| r^2 - N_ur U r + N_uv U v, so at speed U the tightest
    steady turn is near kappa_max ~ sqrt(Gamma_max / -N_r|r|) / U: the yaw
    rate, not the radius, is what the torque bounds
    (REMUS 100, Gamma_max = 3.6 N m: r of about 0.2 rad/s).

The functions take floats or numpy arrays (``ops``: :mod:`auvsync_core.ops`);
the searches for a limit (:func:`max_turn_curvature`, :func:`max_turn_speed`)
take floats.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

from .ops import SCALAR
from .vehicle_model import ActuatorLimits, VehicleParameters

#: bisection steps (the bracket shrinks by 2^-48: far below any printed digit)
_STEPS = 48


class SteadyTurn(NamedTuple):
    """The steady state of a turn and the force and torque that hold it."""

    u: float  #: surge speed [m/s]
    v: float  #: sway speed [m/s]
    r: float  #: yaw rate [rad/s]
    Gamma: float  #: yaw torque that holds the turn [N m]
    F: float  #: surge force that holds the speed [N]


def top_speed(p: VehicleParameters, limits: ActuatorLimits) -> float:
    """The largest steady straight-line speed under F_max [m/s] (inf without drag or thrust limit)."""
    if not math.isfinite(limits.F_max) or p.X_uabsu >= 0.0:
        return math.inf
    return math.sqrt(limits.F_max / -p.X_uabsu)


def steady_turn(p: VehicleParameters, kappa, U, total_speed: bool = True, ops=SCALAR) -> SteadyTurn:
    """The steady turn of curvature kappa [1/m] at commanded speed U [m/s] (see the module docstring).

    ``total_speed``: U is the total speed v_t (``speed_reference = "total"``),
    else the surge speed u.  kappa's sign gives the turn's direction (r and
    Gamma take it; v the opposite one).
    """
    sign = ops.sign(kappa)
    k = ops.fabs(kappa)

    def state(v):  # v <= 0: the sideslip of a turn to the left (r > 0)
        if total_speed:
            u = ops.sqrt(ops.clip(U * U - v * v, 0.0, math.inf))
            v_t = U + 0.0 * v
        else:
            u = U + 0.0 * v
            v_t = ops.sqrt(U * U + v * v)
        return u, k * v_t

    def residual(v):  # Y_uv u v + Y_v|v| v|v| - m_ur u r: > 0 below the root, < 0 above it (v in [lo, 0])
        u, r = state(v)
        return p.Y_uv * u * v + p.Y_vabsv * v * ops.fabs(v) - p.m_ur * u * r

    lo = -U + 0.0 * k
    if not total_speed:  # the sideslip is not bounded by U: widen the bracket until it holds the root
        for _ in range(_STEPS):
            lo = ops.where(residual(lo) > 0.0, lo, 2.0 * lo)
    hi = 0.0 * lo
    for _ in range(_STEPS):
        mid = 0.5 * (lo + hi)
        above = residual(mid) > 0.0
        lo = ops.where(above, mid, lo)
        hi = ops.where(above, hi, mid)
    v = 0.5 * (lo + hi)
    u, r = state(v)
    Gamma = -(p.N_uv * u * v + p.N_vabsv * v * ops.fabs(v) + p.N_ur * u * r + p.N_rabsr * r * ops.fabs(r))
    F = -(p.X_uabsu * u * ops.fabs(u) + p.X_vv * v * v)
    return SteadyTurn(u, sign * v, sign * r, sign * Gamma, F)


def turn_holds(turn: SteadyTurn, limits: ActuatorLimits, ops=SCALAR):
    """True where the actuators can give the turn's torque and thrust."""
    return (turn.F <= limits.F_max) & (turn.F >= limits.F_min) & (ops.fabs(turn.Gamma) <= limits.Gamma_max)


def _first_failure(holds, hi: float, grid: int = 48) -> float:
    """The smallest x in (0, hi] with holds(x) False (grid, then bisection of the first failing cell); inf if none."""
    prev = 0.0
    for i in range(1, grid + 1):
        x = hi * (i / grid) ** 2  # denser near 0, where the interesting limits lie
        if not holds(x):
            lo, up = prev, x
            for _ in range(_STEPS):
                mid = 0.5 * (lo + up)
                if holds(mid):
                    lo = mid
                else:
                    up = mid
            return lo
        prev = x
    return math.inf


@functools.lru_cache(maxsize=256)  # (pure; the pre-flight analysis asks again at every run of a campaign)
def max_turn_curvature(p: VehicleParameters, limits: ActuatorLimits, U: float, total_speed: bool = True) -> float:
    """The largest curvature [1/m] of a steady turn held at speed U (inf when every radius down to 1 cm holds)."""
    return _first_failure(lambda k: turn_holds(steady_turn(p, k, U, total_speed), limits), 100.0)


@functools.lru_cache(maxsize=256)
def max_turn_speed(p: VehicleParameters, limits: ActuatorLimits, kappa: float, total_speed: bool = True, hi: float = 20.0) -> float:
    """The largest speed [m/s] at which a steady turn of curvature kappa is held (inf if it holds up to ``hi``)."""
    return _first_failure(lambda U: turn_holds(steady_turn(p, kappa, U, total_speed), limits), hi)


def coast_down_time(p: VehicleParameters, U_from: float, U_to: float) -> float:
    """Time [s] to slow from U_from to U_to on drag alone (no reverse thrust): m_u u' = X_u|u| u^2.

    u(t) = U_from / (1 + U_from t / L), L = m_u / -X_u|u|, so t = L (1/U_to - 1/U_from).
    """
    if U_to >= U_from:
        return 0.0
    if p.X_uabsu >= 0.0 or U_to <= 0.0:
        return math.inf
    L = p.m_u / -p.X_uabsu
    return L * (1.0 / U_to - 1.0 / U_from)
