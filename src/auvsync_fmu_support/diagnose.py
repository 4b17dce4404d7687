"""Messages that name the quantity a failed computation of an FMU was about.

A bare ``math domain error`` from deep inside a model says nothing about
where the run went wrong.  The slaves call the math inside ``try`` (free in
CPython 3.11 while nothing is raised) and, when it fails or returns a
non-finite state, raise :class:`ModelError` with :func:`explain`'s message:
the instance, what was being computed, the time, and the quantities that
are non-finite or the largest in magnitude.  The master shows the message
as the FMU's error (pythonfmu reports it as "Fatal py exception
encountered: ... '<message>'", and the call returns fmi2Fatal).

Standard library only: bundled into every FMU.
"""

from __future__ import annotations

import math


class ModelError(ValueError):
    """A model computation failed; the message names the quantity."""


def _fmt(value: float) -> str:
    return f"{value:.3g}"


def explain(instance: str, what: str, time: float, quantities, cause=None) -> str:
    """'auv1: non-finite u = inf while integrating ... at t = 0.03 s (largest: ...); <cause>'.

    ``quantities``: (name, value) pairs of what went into or came out of the computation.
    """
    pairs = [(n, float(v)) for n, v in quantities]
    bad = [f"{n} = {v}" for n, v in pairs if not math.isfinite(v)]
    finite = [(n, v) for n, v in pairs if math.isfinite(v)]
    largest = sorted(finite, key=lambda nv: -abs(nv[1]))[:3]
    parts = [f"{instance}: {what} at t = {time:g} s failed"]
    if bad:
        parts.append(f"non-finite: {', '.join(bad)}")
    if largest:
        parts.append("largest: " + ", ".join(f"{n} = {_fmt(v)}" for n, v in largest))
    text = "; ".join(parts)
    if cause is not None:
        text += f" ({type(cause).__name__}: {cause})"
    if bad or (largest and abs(largest[0][1]) > 1e6):
        text += "; the run has probably diverged: the step size may be too large for these gains"
    return text


def first_non_finite(names, values):
    """The name of the first non-finite value, or None (call only after a cheap sum said something is off)."""
    for n, v in zip(names, values):
        if not math.isfinite(v):
            return n
    return None
