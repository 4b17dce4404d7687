"""Formation schedules: piecewise-constant offsets with smooth transitions.

A schedule is a list of phases.  Phase k starts at t_k with target offsets
o_k (one per vehicle, in units of the normalised coordinate) and reaches
them from the previous phase's offsets over ``transition_k`` seconds with
the quintic smoothstep sigma(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5
(tau = (t - t_k) / transition_k), which has zero first and second
derivatives at both ends, so the speed commands stay smooth.  The first
phase starts at t = 0 and holds its offsets from the start.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Phase:
    t_start: float  #: s
    offsets: tuple  #: target offsets, one per vehicle
    transition: float = 0.0  #: s, blend duration from the previous offsets


def check_schedule(phases, n: int) -> None:
    if not phases:
        raise ValueError("a formation schedule needs at least one phase")
    if phases[0].t_start != 0.0:
        raise ValueError(f"the first formation phase must start at t = 0, got {phases[0].t_start}")
    for k, ph in enumerate(phases):
        if len(ph.offsets) != n:
            raise ValueError(f"formation phase {k + 1}: {len(ph.offsets)} offsets for {n} vehicles")
        if ph.transition < 0.0:
            raise ValueError(f"formation phase {k + 1}: transition must be >= 0, got {ph.transition}")
        if k > 0:
            if not ph.t_start > phases[k - 1].t_start:
                raise ValueError(f"formation phase {k + 1}: t_start {ph.t_start} must be after phase {k}'s {phases[k - 1].t_start}")
        if k + 1 < len(phases) and ph.t_start + ph.transition > phases[k + 1].t_start:
            raise ValueError(f"formation phase {k + 1}: its transition of {ph.transition} s overlaps the next phase")


def offsets_at(t: float, phases) -> tuple:
    """(offsets, offset rates) at time t, as lists over vehicles."""
    k = 0
    while k + 1 < len(phases) and t >= phases[k + 1].t_start:
        k += 1
    ph = phases[k]
    n = len(ph.offsets)
    if k == 0 or ph.transition <= 0.0 or t >= ph.t_start + ph.transition:
        return list(ph.offsets), [0.0] * n
    prev = phases[k - 1].offsets
    tau = (t - ph.t_start) / ph.transition
    blend = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    rate = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / ph.transition
    return (
        [a + (b - a) * blend for a, b in zip(prev, ph.offsets)],
        [(b - a) * rate for a, b in zip(prev, ph.offsets)],
    )
