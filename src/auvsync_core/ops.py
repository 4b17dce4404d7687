"""Elementary operations the math is written in, for floats or for arrays.

The same guidance, control and path code runs inside the FMUs on plain
floats (standard library ``math`` only: no numpy inside an FMU, where it would
be slower on scalars and a dependency the host may lack) and in the fleet
reference simulator on numpy arrays, one element per vehicle.  Code that is
meant to run on both takes an ``ops`` argument: :data:`SCALAR` (the default)
or :func:`array_ops`.

Every function here evaluates all of its arguments; ``where`` is a select, not
a branch, so callers keep both alternatives finite.
"""

from __future__ import annotations

import bisect
import math
from types import SimpleNamespace


def _where(condition, if_true, if_false):
    return if_true if condition else if_false


def _clip(value, lower, upper):
    return lower if value < lower else (upper if value > upper else value)


def _segment(breaks, value):
    """Index i of the last break <= value, clamped to 0 .. len(breaks) - 1 (the piece of a piecewise path)."""
    i = bisect.bisect_right(breaks, value) - 1
    return 0 if i < 0 else i


def _take(table, index):
    return table[index]


def _sign(value):
    return 1.0 if value > 0.0 else (-1.0 if value < 0.0 else 0.0)


#: Operations on Python floats (standard library only).
SCALAR = SimpleNamespace(
    sin=math.sin,
    cos=math.cos,
    atan=math.atan,
    atan2=math.atan2,
    sqrt=math.sqrt,
    fabs=math.fabs,
    where=_where,
    clip=_clip,
    sign=_sign,
    segment=_segment,
    take=_take,
    pi=math.pi,
)


def array_ops():
    """Operations on numpy arrays (imported lazily: FMUs never call this)."""
    import numpy as np

    return SimpleNamespace(
        sin=np.sin,
        cos=np.cos,
        atan=np.arctan,
        atan2=np.arctan2,
        sqrt=np.sqrt,
        fabs=np.abs,
        where=np.where,
        clip=np.clip,
        sign=np.sign,
        segment=lambda breaks, value: np.clip(np.searchsorted(breaks, value, side="right") - 1, 0, len(breaks) - 1),
        take=lambda table, index: np.asarray(table, dtype=float)[index],
        pi=math.pi,
    )
