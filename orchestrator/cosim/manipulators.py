"""Manipulators: inputs changed over time from outside the FMUs.

Today these are the time signals: inputs driven by known functions of time
(``signals`` of the system, e.g. a formation schedule's offsets), set at
every communication point t_k before the connections, in every algorithm,
where their values change.  Fault injection is not a manipulator here: the
tests add a fault-injecting FMU to the system instead (``tests/faulty``).
"""

from __future__ import annotations

import ctypes

from ..common.errors import CoSimulationError
from ..fmus.wiring import split
from .calls import Loaded


class SignalWriter:
    """Inputs of one instance driven by a function of time, set at each communication point where their values change."""

    def __init__(self, x: Loaded, vrs, positions, fn):
        self.x, self.positions, self.fn = x, positions, fn
        self.n = len(vrs)
        self.vrs = (ctypes.c_uint * self.n)(*vrs)
        self.buf = (ctypes.c_double * self.n)()
        self.last = None  # the values set last: an input holds its value until set again

    def picked(self, t: float) -> list:
        values = self.fn(t)
        return [values[pos] for pos in self.positions]

    def __call__(self, t: float) -> None:
        picked = self.picked(t)
        if picked == self.last:
            return
        self.buf[:] = picked
        status = self.x.c_set(self.x.fmu.component, self.vrs, self.n, self.buf)
        if status > 1:
            raise self.error(status)
        self.last = picked

    def error(self, status) -> CoSimulationError:
        return self.x.error(f"fmi2SetReal of the signal inputs {self.x.names_of(self.vrs)}", status)


def signal_writers(loaded, signals) -> list:
    """One :class:`SignalWriter` per signal and instance; ``signals``: (input refs, f) with f(t) -> one value per ref."""
    by_name = {x.name: x for x in loaded}
    writers = []
    for refs, fn in signals:
        groups = {}
        for pos, ref in enumerate(refs):
            inst, var = split(ref, "signal input")
            groups.setdefault(inst, []).append((pos, by_name[inst].vars[var].valueReference))
        for inst, items in groups.items():
            writers.append(SignalWriter(by_name[inst], [vr for _, vr in items], [pos for pos, _ in items], fn))
    return writers
