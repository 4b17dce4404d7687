"""The divergence check: a run stops at the first recorded row holding a non-finite or absurd value.

The check looks at each recorded row right after it is written: one dot
product of the row with itself (finite and below ``limit**2`` when every
value is finite and below ``limit`` in magnitude; a NaN or an infinity makes
it non-finite), and only when that fails, a scan for the culprit.  It raises
:class:`~auvsync_orchestrator.common.errors.DivergenceError`; the master adds the
partial results.
"""

from __future__ import annotations

import math

import numpy as np

from ...common.errors import ABSURD, DivergenceError


def _split(ref: str):
    inst, _, var = ref.partition(".")
    return inst, var


class DivergenceCheck:
    """Stops a run at the first recorded row holding a non-finite or absurd value.

    Rows arrive one at a time (the results may be streamed to disk, not kept):
    the check remembers the first and the latest row that passed, for the
    message and :meth:`growth_hint`.  A row that passes is finite in every
    column (a non-finite value fails it), so the latest one holds each
    column's last finite value.
    """

    def __init__(self, names, step_size: float, limit: float = ABSURD):
        if not limit > 0.0:
            raise ValueError(f"divergence limit must be > 0, got {limit!r}")
        self.names = list(names)
        self.step_size = step_size
        self.limit = float(limit)
        self._limit2 = self.limit * self.limit
        n = len(self.names)
        self.first = None
        self.t_first = None
        self.last = np.full(n, np.nan)
        self.t_last = None

    def __call__(self, t: float, row: np.ndarray) -> None:
        """Check a row recorded at time t; raise :class:`DivergenceError` (without partial results) when it fails."""
        if self.first is None:
            self.first, self.t_first = row.copy(), t
        if float(row @ row) < self._limit2:  # False for NaN and inf too
            self._remember(t, row)
            return
        self._diagnose(t, row)
        self._remember(t, row)

    def rows(self, ts, block):
        """Check a block of rows at times ``ts`` in order: None, or (index, error) of the first that fails."""
        if not len(block):
            return None
        if self.first is None:
            self.first, self.t_first = block[0].copy(), float(ts[0])
        squares = np.einsum("ij,ij->i", block, block)
        for j in np.flatnonzero(~(squares < self._limit2)):  # NaN and inf are not < either
            j = int(j)
            if j > 0:
                self._remember(float(ts[j - 1]), block[j - 1])
            try:
                self._diagnose(float(ts[j]), block[j])
            except DivergenceError as err:
                return j, err
        self._remember(float(ts[-1]), block[-1])
        return None

    def _remember(self, t, row):
        np.copyto(self.last, row)
        self.t_last = t

    def _diagnose(self, t: float, r: np.ndarray) -> None:
        bad = [j for j in range(len(self.names)) if not (abs(r[j]) <= self.limit)]
        if not bad:  # many large values whose squares add up past the bound: none is absurd on its own
            return
        # the first one that went bad (non-finite before merely large)
        j = next((j for j in bad if not math.isfinite(r[j])), bad[0])
        inst, var = _split(self.names[j])
        if math.isfinite(r[j]):
            what = f"reached {r[j]:.3g} at t = {t:g} s, beyond {self.limit:.0e} (an absurd value: the run has diverged)"
        else:
            what = f"became non-finite ({r[j]}) at t = {t:g} s"
        if self.t_last is not None:
            was = (f"{'previous' if math.isfinite(r[j]) else 'last finite'} value {self.last[j]:.3g} "
                   f"at t = {self.t_last:g} s")
        else:
            was = "it was never finite"
        message = (
            f"{inst}: {var} {what} ({was}); the step size (h = {self.step_size:g} s) may be too large for these gains, "
            "or an input is out of the model's range"
        )
        others = [self.names[k] for k in bad if k != j]
        if others:
            message += f"; also out of range at that time: {', '.join(others[:5])}" + (" ..." if len(others) > 5 else "")
        raise DivergenceError(message, instance=inst, variable=var, time=t)

    def growth_hint(self) -> str:
        """When an FMU fails after its outputs blew up, say which output grew (empty string otherwise)."""
        if self.first is None or self.t_last is None or self.t_last == self.t_first or not len(self.names):
            return ""
        first, last = self.first, self.last
        with np.errstate(all="ignore"):
            ratio = np.abs(last) / np.maximum(1.0, np.abs(first))
        ratio = np.where(np.isfinite(ratio), ratio, np.inf)
        j = int(np.argmax(ratio))
        if not ratio[j] > 1e6:
            return ""
        inst, var = _split(self.names[j])
        return (
            f" (before that, {inst}: {var} had grown to {last[j]:.3g} at t = {self.t_last:g} s from {first[j]:.3g} at t = {self.t_first:g} s: "
            f"the run was diverging; the step size (h = {self.step_size:g} s) may be too large for these gains)"
        )

