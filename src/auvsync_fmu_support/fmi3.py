"""The FMI 3.0 face of a slave: the same slave source and declarations, registered with pythonfmu3.

A slave source is written once, against pythonfmu's ``Fmi2Slave``.  The
FMI 3 build (``auvsync build --fmi 3``) stages the same source with its base
class replaced by :class:`Fmi3Slave` below (and ``Fmi2Status`` by this
module's alias of ``Fmi3Status``); nothing else of the model changes.  This
adapter

* keeps the model-description fields the slave's class states
  (pythonfmu3's constructor overwrites author, licence, version, copyright
  and description with None on every instance);
* registers the declarations (:class:`auvsync_fmu_support.declare.Var`) as FMI 3
  variables (:func:`auvsync_fmu_support.declare.layout`): an enumeration becomes an
  ``Enumeration`` of its declared type (moved as Int64), an Integer with
  ``fmi3_type="Int64"`` an ``Int64``; the elements of a declared
  array become one ``Float64``/``Int32``/``Int64`` array variable, whose elements stay
  the slave's own scalar attributes (``xi_1`` ... ``xi_N``), so the model
  code is the FMI 2 code, value for value;
* moves values through :class:`auvsync_fmu_support.fast_access.FastAccess` (its FMI 3
  names ``get_float64`` ...), arrays flattened in index order;
* needs no numpy (pythonfmu3 imports it for any array variable, and uses
  it to reshape arrays): the array variables here are lists of attributes;
* learns the start time from the first ``fmi3DoStep``: pythonfmu3's
  ``fmi3EnterInitializationMode`` drops its ``startTime`` argument and never
  calls ``setup_experiment``, so the slave would start at 0.  FMI 3.0
  (``fmi3DoStep``) makes the first communication point the start time: when it differs
  from the one the slave was initialised at, the slave's
  ``setup_experiment(start)`` and ``exit_initialization_mode()`` run again
  before that first step (nothing has evolved yet: the slaves' initialisation
  is a function of parameters and start time).  Until then ``time`` and what
  depends on the start time read as at 0.

Imports pythonfmu3 (bundled into every FMI 3 FMU by pythonfmu3's build).
"""

from __future__ import annotations

from operator import attrgetter

from pythonfmu3 import Fmi3Slave as _Fmi3Slave
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.variables import Dimension, Enumeration, Float64, Int32, Int64, String

from auvsync_fmu_support.declare import layout
from auvsync_fmu_support.fast_access import FastAccess
from auvsync_fmu_support.shared import enabled_by_environment, offer

#: what a slave source names ``Fmi2Status`` (``.warning``, ``.error`` ...) in its FMI 3 build
Fmi2Status = Fmi3Status

_CLASSES = {"Real": Float64, "Integer": Int32, "Int64": Int64, "String": String}
#: the model-description fields a slave class states (auvsync_fmu_support.metadata, the slave's description)
_FIELDS = ("author", "license", "version", "copyright", "description")


def _array_class(cls):
    """``cls`` (Float64 or Int32) with a fixed dimension and no numpy: pythonfmu3 checks for numpy in Arrayable."""

    class Array(cls):
        def __init__(self, name, n, **kwargs):
            super().__init__(name, **kwargs)  # no dimensions given: pythonfmu3 does not import numpy
            self._dimensions = [Dimension(start=str(n))]

    Array.__name__ = cls.__name__  # FastAccess and readers tell the type by the class name
    return Array


_ARRAYS = {"Real": _array_class(Float64), "Integer": _array_class(Int32), "Int64": _array_class(Int64)}


class _Enumeration(Enumeration):
    """pythonfmu3's Enumeration with the scalar shape its get_int64/set_int64 ask every Int64-like variable for."""

    dimensions: list = []

    def size(self, variables) -> int:
        return 1


_Enumeration.__name__ = "Enumeration"


class Fmi3Slave(_Fmi3Slave):
    """pythonfmu3's co-simulation slave, with the FMI 2 slave sources' interface (see the module)."""

    fmi_version = 3
    #: the status of the messages of the model's own errors (auvsync_fmu_support.declare.guard)
    error_status = Fmi3Status.error

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in _FIELDS:
            value = getattr(type(self), name, None)
            if value is not None:
                setattr(self, name, value)

    def register_declared(self, variables) -> None:
        """Register the declarations (called by :func:`auvsync_fmu_support.declare.register`); arrays as arrays."""
        lazy = getattr(self, "lazy_outputs", False)
        elements = {}
        for name, members, text in layout(variables):
            first = members[0]
            names = tuple(v.name for v in members)
            if first.causality == "parameter":
                variability, initial = Fmi3Variability.fixed, Fmi3Initial.exact
            else:
                variability = Fmi3Variability.discrete if first.kind == "Integer" else Fmi3Variability.continuous
                initial = Fmi3Initial.calculated if first.causality == "output" else None
            getter, setter = self._accessors(names, first, lazy, array=bool(first.array))
            kwargs = dict(causality=getattr(Fmi3Causality, first.causality), description=text,
                          variability=variability, initial=initial, getter=getter, setter=setter)
            kind = first.fmi3_type if first.fmi3_type == "Int64" else first.kind
            if first.kind == "String":
                var = String(name, start=str(first.start), **kwargs)
            elif first.items:  # moved with fmi3Get/SetInt64, as FMI 3 says of enumerations
                var = _Enumeration(name, declared_type=first.type_name, **kwargs)
            elif first.array:
                var = _ARRAYS[kind](name, len(members), **kwargs)
                elements[name] = names
            else:
                var = _CLASSES[kind](name, **kwargs)
            self.register_variable(var)
        self._register_time(elements)
        access = FastAccess(self, variables, elements)
        access.install()
        if lazy and self.resources and enabled_by_environment():
            offer(self, access)  # inside an FMU: the loader shim may serve Float64 values without pythonfmu3's wrapper

    def _register_time(self, elements) -> None:
        """FMI 3 needs one independent variable: ``time``, the end of the last step (the start time before the first)."""
        self._fmi3_time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous,
                                       description="simulation time", getter=lambda: self._fmi3_time))
        elements["time"] = ("_fmi3_time",)
        self._fmi3_first_step = False
        setup, step, leave = self.setup_experiment, self.do_step, self.exit_initialization_mode

        def setup_experiment(start_time, *args):
            self._fmi3_time = float(start_time)
            return setup(start_time, *args)

        def exit_initialization_mode():
            self._fmi3_first_step = True
            return leave()

        def do_step(current_time, step_size):
            if self._fmi3_first_step:  # the start time of fmi3EnterInitializationMode, which pythonfmu3 drops
                self._fmi3_first_step = False
                if current_time != self._fmi3_time:
                    setup_experiment(current_time)
                    leave()
            result = step(current_time, step_size)
            self._fmi3_time = current_time + step_size
            return result

        self.setup_experiment, self.do_step = setup_experiment, do_step
        self.exit_initialization_mode = exit_initialization_mode

    def _accessors(self, names, first, lazy, array):
        """The getter and setter pythonfmu3 keeps per variable (its FMU state and start values use them)."""
        convert = int if first.kind == "Integer" else float if first.kind == "Real" else str
        fetch = attrgetter(*names)
        store = self.__dict__
        role = first.causality

        def get():
            if lazy and role == "output" and self._dirty:
                self._refresh()
            return list(fetch(self)) if len(names) > 1 else [fetch(self)] if array else fetch(self)

        def set_(value):
            values = value if array else [value]
            if len(values) != len(names):
                raise ValueError(f"{first.array[0] if array else first.name}: {len(values)} values for {len(names)} elements")
            store.update(zip(names, map(convert, values)))
            if lazy and role in ("input", "parameter"):
                self._dirty = True
                if role == "parameter":
                    self._stale = True

        return get, set_
