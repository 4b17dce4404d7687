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
    #: FMI 3: (array name, description of an element i) when this variable is element i of an array
    #: variable (the elements of one array declared in index order, with one causality, unit and kind);
    #: () for a scalar.  The FMI 2 FMU declares each element as a scalar of its own.
    array: tuple = ()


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

#: kind -> Python type of the value
_TYPES = {"Real": float, "Integer": int, "String": str}
#: the variable classes of pythonfmu (FMI 2) and pythonfmu3 (FMI 3) -> the declarations' kind
_KIND_OF_CLASS = {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer"}


def check(variables) -> None:
    """Units and kinds of the declarations (a ValueError names the variable)."""
    for var in variables:
        if var.unit not in UNITS:
            raise ValueError(f"variable {var.name}: unknown unit {var.unit!r}")
        if var.kind == "String" and var.causality != "parameter":
            raise ValueError(f"variable {var.name}: String variables can only be parameters")


def layout(variables) -> list:
    """The FMI 3 variables of the declarations, in order: (name, elements, description) each.

    A scalar is (its name, (its Var,), its description); an array is (its
    name, its element Vars in index order, the description of its elements),
    placed where its first element is declared.  The elements of one array
    must agree in causality, unit and kind (a ValueError names the array).
    """
    out, arrays = [], {}
    for var in variables:
        if not var.array:
            out.append((var.name, (var,), var.description))
            continue
        name, text = var.array
        if name not in arrays:
            arrays[name] = [var]
            out.append((name, arrays[name], text))
            continue
        first = arrays[name][0]
        if (first.causality, first.unit, first.kind) != (var.causality, var.unit, var.kind):
            raise ValueError(f"array {name}: element {var.name} differs from {first.name} in causality, unit or kind")
        arrays[name].append(var)
    return [(name, tuple(elements), text) for name, elements, text in out]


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
    check(variables)
    for var in variables:
        if not hasattr(slave, var.name):
            setattr(slave, var.name, _TYPES[var.kind](var.start))
    if getattr(slave, "fmi_version", 2) == 3:  # pythonfmu3: the adapter of fmu_support.fmi3 registers (arrays)
        slave.register_declared(variables)
        return
    from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Variability, Integer, Real, String

    classes = {"Real": Real, "Integer": Integer, "String": String}
    lazy = getattr(slave, "lazy_outputs", False)
    for var in variables:
        cls = classes[var.kind]
        causality = getattr(Fmi2Causality, var.causality)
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

    def __init__(self, slave, variables, elements=None):
        self.slave = slave
        self.lazy = getattr(slave, "lazy_outputs", False)
        light = frozenset(getattr(slave, "light_outputs", ()))
        cls = type(slave)
        #: FMI 3: the registered name of each array -> the attribute names of its elements
        elements = elements or {}
        self.kind = {}
        self.name = {}
        self.names = {}  # value reference -> the attributes it moves (one, or an array's elements)
        self.role = {}
        for vr, var in slave.vars.items():
            self.name[vr] = var.local_name
            self.names[vr] = tuple(elements.get(var.local_name, (var.local_name,)))
            self.kind[vr] = _KIND_OF_CLASS.get(type(var).__name__, "other")
        declared = {v.name: v for v in variables}
        for vr, names in self.names.items():
            for name in names:
                if isinstance(getattr(cls, name, None), property):
                    raise TypeError(f"variable {name}: a property cannot be moved through FastAccess's tables")
            var = declared.get(names[0])
            if var is None:
                self.role[vr] = "other"  # registered outside the declarations: plain attribute
            elif var.causality == "output":
                self.role[vr] = "light" if names[0] in light else "output"
            else:
                self.role[vr] = var.causality
        self.plans = {"Real": ({}, {}), "Integer": ({}, {})}

    def install(self) -> None:
        """Bind the fast calls on the instance (the C wrapper looks them up there): FMI 2's or FMI 3's names."""
        s = self.slave
        fmi3 = getattr(s, "fmi_version", 2) == 3
        s.__dict__["get_float64" if fmi3 else "get_real"] = self.getter("Real")
        s.__dict__["set_float64" if fmi3 else "set_real"] = self.setter("Real")
        s.__dict__["get_int32" if fmi3 else "get_integer"] = self.getter("Integer")
        s.__dict__["set_int32" if fmi3 else "set_integer"] = self.setter("Integer")

    # --- plans ----------------------------------------------------------------
    def _check(self, vrs, kind):
        for vr in vrs:
            if self.kind[vr] != kind:  # KeyError for an unknown value reference, as pythonfmu
                raise TypeError(f"Variable with valueReference={vr} is not of type {kind}!")

    def _get_plan(self, vrs, kind):
        self._check(vrs, kind)
        names = [name for vr in vrs for name in self.names[vr]]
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
        names = tuple(name for vr in vrs for name in self.names[vr])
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
