"""One declaration per FMU variable, turned into pythonfmu registrations.

Each slave module lists its interface once, as a tuple of :class:`Var`.
:func:`register` creates the pythonfmu variables from it; the build step
(``orchestrator.fmus.build``) reads the same tuple to write what pythonfmu cannot:
units, min/max, output dependencies and initial unknowns in the model
description.  No value reference is typed by hand anywhere.

This module is bundled into every FMU under a name unique to that FMU.
"""

from __future__ import annotations

from dataclasses import dataclass
from operator import attrgetter
from typing import Optional

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Variability, Integer, Real, String

from fmu_support.shared import enabled_by_environment, offer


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
    A lazy slave may also name, in ``light_outputs``, outputs that a cheaper
    ``_refresh_light()`` computes: a read of only those outputs (and of
    inputs or parameters) calls it instead of ``_refresh()``; it must leave
    ``_dirty`` set while the other outputs are stale.

    The vectorised FMI calls (``get_real``, ``set_real``, ``get_integer``,
    ``set_integer``) of the slave are replaced by :class:`FastAccess`, which
    moves values through tables built here from the same declarations; the
    per-variable getters and setters stay registered for the FMU state.
    A lazy slave constructed inside an FMU (pythonfmu passes ``resources``)
    is offered to the loader shim (:func:`fmu_support.shared.offer`), which
    then moves its Real inputs and outputs without pythonfmu's wrapper.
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
    access = FastAccess(slave, variables)
    access.install()
    if lazy and getattr(slave, "resources", None) and enabled_by_environment():
        offer(slave, access)  # inside an FMU: the loader shim may serve Real values without pythonfmu's wrapper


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


#: Largest number of distinct value-reference lists whose plans are kept per
#: slave and call kind (a master asks for the same few lists at every step).
_PLAN_CACHE = 256


class FastAccess:
    """The slave's vectorised FMI calls, moved through precomputed tables.

    pythonfmu's ``Fmi2Slave.get_real`` looks every value reference up in its
    variable table, checks its type and calls one Python getter per value
    (and ``set_real`` one setter per value).  Here each distinct list of
    value references a host passes is turned once into a *plan* - an
    ``operator.attrgetter`` of the attribute names for a get; the names and
    the lazy-output flags for a set - and later calls with the same list
    run the plan: one refresh of stale outputs at most, then the values move
    in C (``attrgetter``, ``dict.update``), with no Python call per value.

    Semantics are those of :func:`register`'s getters and setters: a get
    refreshes a lazy slave's outputs only when it reads an output while
    ``_dirty``; setting an input sets ``_dirty``, a parameter also
    ``_stale``; Integer variables hold ints.  A value reference of another
    type, or an unknown one, raises the ``TypeError``/``KeyError`` pythonfmu
    raises.  Attributes are written into the instance ``__dict__``, so a
    variable must be a plain attribute (not a property): checked here.
    """

    def __init__(self, slave, variables):
        self.slave = slave
        self.lazy = getattr(slave, "lazy_outputs", False)
        light = frozenset(getattr(slave, "light_outputs", ()))
        cls = type(slave)
        self.kind = {}
        self.name = {}
        self.role = {}
        for vr, var in slave.vars.items():
            self.name[vr] = var.local_name
            self.kind[vr] = "Integer" if isinstance(var, Integer) else "Real" if isinstance(var, Real) else "other"
        declared = {v.name: v for v in variables}
        for vr, name in self.name.items():
            if isinstance(getattr(cls, name, None), property):
                raise TypeError(f"variable {name}: a property cannot be moved through FastAccess's tables")
            var = declared.get(name)
            if var is None:
                self.role[vr] = "other"  # registered outside the declarations: plain attribute
            elif var.causality == "output":
                self.role[vr] = "light" if name in light else "output"
            else:
                self.role[vr] = var.causality
        self.plans = {"Real": ({}, {}), "Integer": ({}, {})}

    def install(self) -> None:
        """Bind the fast calls on the instance (the C wrapper looks them up there)."""
        s = self.slave
        s.get_real = self.getter("Real")
        s.set_real = self.setter("Real")
        s.get_integer = self.getter("Integer")
        s.set_integer = self.setter("Integer")

    # --- plans ----------------------------------------------------------------
    def _check(self, vrs, kind):
        for vr in vrs:
            if self.kind[vr] != kind:  # KeyError for an unknown value reference, as pythonfmu
                raise TypeError(f"Variable with valueReference={vr} is not of type {kind}!")

    def _get_plan(self, vrs, kind):
        self._check(vrs, kind)
        names = [self.name[vr] for vr in vrs]
        roles = {self.role[vr] for vr in vrs}
        refresh = None
        if self.lazy and "output" in roles:
            refresh = self.slave._refresh
        elif self.lazy and "light" in roles:
            refresh = self.slave._refresh_light
        # Integer variables hold ints (their setters convert), so neither kind
        # needs a conversion on the way out.
        if not names:
            return refresh, None, 0
        return refresh, attrgetter(*names), len(names)

    def _set_plan(self, vrs, kind):
        self._check(vrs, kind)
        names = tuple(self.name[vr] for vr in vrs)
        roles = {self.role[vr] for vr in vrs}
        dirty = self.lazy and bool(roles & {"input", "parameter"})
        stale = self.lazy and "parameter" in roles
        return names, dirty, stale

    # --- the calls -------------------------------------------------------------
    def getter(self, kind):
        plan_of = _plan_lookup(self.plans[kind][0], self._get_plan, kind)
        slave = self.slave

        def get(vrs):
            refresh, fetch, n = plan_of(vrs)
            if refresh is not None and slave._dirty:
                refresh()
            if n > 1:
                return list(fetch(slave))
            return [fetch(slave)] if n else []

        return get

    def setter(self, kind):
        plan_of = _plan_lookup(self.plans[kind][1], self._set_plan, kind)
        slave = self.slave
        store = slave.__dict__
        convert = float if kind == "Real" else int

        def set_(vrs, values):
            names, dirty, stale = plan_of(vrs)
            store.update(zip(names, map(convert, values)))
            if dirty:
                slave._dirty = True
                if stale:
                    slave._stale = True

        return set_


def _plan_lookup(plans: dict, make, kind):
    """``plan_of(vrs)``: the plan of a list of value references, made once and kept (up to _PLAN_CACHE lists)."""

    def plan_of(vrs):
        key = tuple(vrs)
        plan = plans.get(key)
        if plan is None:
            plan = make(key, kind)
            if len(plans) < _PLAN_CACHE:
                plans[key] = plan
        return plan

    return plan_of
