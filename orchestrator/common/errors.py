"""What can go wrong in a run, as typed exceptions, and the divergence check.

Every failure of a co-simulation is a :class:`CoSimulationError` that carries

* ``partial``: the :class:`~orchestrator.master.Results` recorded up to the
  failure (``None`` when nothing was recorded yet),
* ``instance``, ``variable`` and ``time`` where they are known, and
* ``kind``: ``"fmu"`` (an FMU call returned fmi2Error/fmi2Fatal or its code
  raised), ``"divergence"`` (a recorded output became non-finite or absurd),
  ``"timeout"`` (an FMU call outlived ``--fmu-timeout``).

An interrupted run (SIGINT, SIGTERM) is not an error: it is a
:class:`RunInterrupted`, with the partial results and the signal.

The divergence check looks at each recorded row right after it is written:
one dot product of the row with itself (finite and below ``limit**2`` when
every value is finite and below ``limit`` in magnitude; a NaN or an infinity
makes it non-finite), and only when that fails, a scan for the culprit.
"""

from __future__ import annotations

import math
import signal

import numpy as np

#: Magnitude beyond which a recorded output is taken as diverged.  Every
#: output of our FMUs is an SI quantity of a vehicle of ~1.6 m and ~30 kg
#: (positions, speeds, forces, errors): 1e9 of any of them (a million km,
#: a giganewton) is not a result but a blown-up integration.
ABSURD = 1e9

FMI2_STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}


def one_line(text: str) -> str:
    """The message on a single line (FMU logs often hold newlines)."""
    return " ".join(str(text).split())


class CoSimulationError(RuntimeError):
    """An FMU failed or the run diverged; ``partial`` holds what was computed."""

    kind = "fmu"

    def __init__(self, message, partial=None, *, instance=None, variable=None, time=None):
        super().__init__(one_line(message))
        self.partial = partial
        self.instance = instance
        self.variable = variable
        self.time = time

    def details(self) -> dict:
        """The failure as data, for ``summary.json``."""
        return {"kind": self.kind, "message": str(self), "instance": self.instance, "variable": self.variable, "time": self.time}


class DivergenceError(CoSimulationError):
    """A recorded output became non-finite or absurdly large."""

    kind = "divergence"


class FmuTimeoutError(CoSimulationError):
    """An FMU call did not return within the watchdog's timeout."""

    kind = "timeout"


class RunInterrupted(Exception):
    """The run was stopped by a signal at the end of a communication step; ``partial`` holds what was computed."""

    def __init__(self, signum: int, partial=None, time=None):
        self.signum = int(signum)
        self.partial = partial
        self.time = time
        where = f" at t = {time:g} s" if time is not None else " before the first step"
        super().__init__(f"interrupted by {signal_name(signum)}{where}")

    @property
    def exit_code(self) -> int:
        """128 + signal number, as a shell reports a process ended by that signal (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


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

