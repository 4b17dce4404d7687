"""One declaration per FMU variable, turned into pythonfmu registrations.

Each slave module lists its interface once, as a tuple of :class:`Var`.
:func:`register` creates the pythonfmu variables from it; the build step
(``orchestrator.build``) reads the same tuple to write what pythonfmu cannot:
units, min/max, output dependencies and initial unknowns in the model
description.  No value reference is typed by hand anywhere.

This module is bundled into every FMU under a name unique to that FMU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Variability, Integer, Real, String


@dataclass(frozen=True)
class Var:
    """One FMU variable: name, causality, unit, description and start written once."""

    name: str
    #: "parameter", "input" or "output"
    causality: str
    #: unit symbol, one of :data:`UNITS` ("1" for dimensionless)
    unit: str
    description: str
    start: float = 0.0
    #: "Real", "Integer" or "String" (parameters only)
    kind: str = "Real"
    min: Optional[float] = None
    max: Optional[float] = None
    #: outputs only: names of the inputs the output depends on directly
    #: (direct feedthrough); () for an output computed from internal state only;
    #: None for "every input" (the model description then omits the attribute)
    depends_on: tuple | None = ()


#: SI base-unit exponents of every unit the FMUs use (FMI 2 BaseUnit attributes).
UNITS: dict = {
    "1": {},
    "m": {"m": 1},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/m": {"m": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/s": {"kg": 1, "m": 1, "s": -3},
    "N.m/s": {"kg": 1, "m": 2, "s": -3},
    "kg/m": {"kg": 1, "m": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/rad": {"kg": 1, "rad": -1},
    "kg.m/rad": {"kg": 1, "m": 1, "rad": -1},
    "kg.m2/rad2": {"kg": 1, "m": 2, "rad": -2},
}

#: kind -> (pythonfmu class, Python type of the value)
_KINDS = {"Real": (Real, float), "Integer": (Integer, int), "String": (String, str)}

_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
}


def register(slave, variables) -> None:
    """Register every declared variable on ``slave``.

    Each variable is an attribute of the slave with the variable's name,
    created with its start value when the slave does not already hold one.
    A slave with ``lazy_outputs = True`` computes its outputs on demand:
    setting an input or a parameter sets ``slave._dirty`` (a parameter also
    ``slave._stale``), and reading an output while ``_dirty`` calls
    ``slave._refresh()`` first.  Hosts may set parameters during
    initialisation mode (FMI 2.0 allows it for fixed parameters), so a slave
    rebuilds what it derives from them when it finds ``_stale``.
    """
    lazy = getattr(slave, "lazy_outputs", False)
    for var in variables:
        if var.unit not in UNITS:
            raise ValueError(f"variable {var.name}: unknown unit {var.unit!r}")
        if var.kind == "String" and var.causality != "parameter":
            raise ValueError(f"variable {var.name}: String variables can only be parameters")
        if not hasattr(slave, var.name):
            setattr(slave, var.name, _KINDS[var.kind][1](var.start))
        cls = _KINDS[var.kind][0]
        causality = _CAUSALITY[var.causality]
        if var.causality == "parameter":
            variability = Fmi2Variability.fixed
            initial = Fmi2Initial.exact
        else:
            variability = Fmi2Variability.discrete if var.kind == "Integer" else Fmi2Variability.continuous
            initial = Fmi2Initial.calculated if var.causality == "output" else None
        getter = None
        setter = None
        if var.causality == "output" and lazy:
            getter = _lazy_getter(slave, var.name)
        if lazy and var.causality in ("input", "parameter"):
            setter = _dirty_setter(slave, var.name, var.kind, stale=var.causality == "parameter")
        elif var.kind == "Integer":
            setter = _int_setter(slave, var.name)
        extra = {"start": str(var.start)} if var.kind == "String" else {}
        slave.register_variable(
            cls(
                var.name,
                **extra,
                causality=causality,
                description=var.description,
                variability=variability,
                initial=initial,
                getter=getter,
                setter=setter,
            )
        )


def _lazy_getter(slave, name):
    def get():
        if slave._dirty:
            slave._refresh()
        return getattr(slave, name)

    return get


def _dirty_setter(slave, name, kind, stale=False):
    def set_(value):
        setattr(slave, name, int(value) if kind == "Integer" else value)
        slave._dirty = True
        if stale:  # a parameter: what is derived from the parameters is rebuilt on demand
            slave._stale = True

    return set_


def _int_setter(slave, name):
    def set_(value):
        setattr(slave, name, int(value))

    return set_
