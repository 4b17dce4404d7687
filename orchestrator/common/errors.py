"""What can go wrong in a run, as typed exceptions.

Every failure of a co-simulation is a :class:`CoSimulationError` that carries

* ``partial``: the :class:`~auvsync_orchestrator.results.store.Results` recorded up to the
  failure (``None`` when nothing was recorded yet),
* ``instance``, ``variable`` and ``time`` where they are known, and
* ``kind``: ``"fmu"`` (an FMU call returned fmi2Error/fmi2Fatal or its code
  raised), ``"divergence"`` (a recorded output became non-finite or absurd),
  ``"timeout"`` (an FMU call outlived ``--fmu-timeout``).

An interrupted run (SIGINT, SIGTERM) is not an error: it is a
:class:`RunInterrupted`, with the partial results and the signal.

The divergence check, which raises :class:`DivergenceError`, is an observer
of the co-simulation (:mod:`auvsync_orchestrator.cosim.observers.divergence`).
"""

from __future__ import annotations

import signal

#: Magnitude beyond which a recorded output is taken as diverged.  Every
#: output of our FMUs is an SI quantity of a vehicle of ~1.6 m and ~30 kg
#: (positions, speeds, forces, errors): 1e9 of any of them (a million km,
#: a giganewton) is not a result but a blown-up integration.
ABSURD = 1e9
#: Most communication steps of one run (the results are held in memory: 1e8 rows of a few columns is already gigabytes).
MAX_STEPS = 100_000_000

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
