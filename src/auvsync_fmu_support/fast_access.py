"""The slaves' vectorised FMI calls, moved through tables built from the declarations (:class:`FastAccess`).

Standard library only: bundled into every FMU.
"""

from __future__ import annotations

from operator import attrgetter

#: the variable classes of pythonfmu (FMI 2) and pythonfmu3 (FMI 3) -> the declarations' kind
_KIND_OF_CLASS = {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer"}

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

    Semantics are those of :func:`auvsync_fmu_support.declare.register`'s getters and setters: a get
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
