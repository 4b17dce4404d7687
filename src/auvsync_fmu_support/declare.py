"""One declaration per FMU variable, turned into pythonfmu registrations.

Each slave module lists its interface once, as a tuple of :class:`Var`.
:func:`register` creates the pythonfmu variables from it; the build step
(``auvsync_orchestrator.fmus.build``) reads the same tuple to write what pythonfmu cannot:
units, quantities, min/max, enumeration types, output dependencies and
initial unknowns in the model description.  No value reference is typed by
hand anywhere.

What each field of :class:`Var` means for a generator (the model-description
writers of ``auvsync_orchestrator.fmus``, the C twin's header generator, the docs):

* ``name``, ``causality`` ("parameter", "input", "output"), ``description``
  and ``start``: as written; value references follow the order of the
  declarations (FMI 2: one per scalar; FMI 3: one per variable, an array's
  elements sharing one, see ``array``).
* ``kind``: how the value is held and moved.  "Real" (FMI 2 Real, FMI 3
  Float64), "Integer" (FMI 2 Integer, FMI 3 Int32, or ``fmi3_type``) or
  "String" (parameters only).  An Integer with ``items`` is an Enumeration.
* variability follows from causality and kind (:func:`variability`):
  parameters are ``fixed``; Integer inputs and outputs (counters,
  enumerations) ``discrete``; Real ones ``continuous``.
* ``unit``: a key of :data:`UNITS` (its SI base-unit exponents), written as
  the ``unit`` of a Real and defined in ``UnitDefinitions``; for an Integer
  it is documentation only (FMI Integers carry no unit).
* ``quantity``: the physical quantity, a key of :data:`QUANTITIES`, which
  gives the one unit that quantity is declared in; "" takes the default
  quantity of the unit (:data:`DEFAULT_QUANTITY`).  A dimensionless unit
  ("1") has no default: each such variable names what it is (a ratio, a
  probability, a count, ...).  Written as the ``quantity`` attribute.
* ``min``, ``max``: bounds the FMU accepts, inclusive as in FMI: setting a
  bound is accepted, a value past it refused with an Error that names the
  variable, the value and the bound (:func:`out_of_bounds`).  A quantity
  that must be strictly positive has ``min=POSITIVE``, the least positive
  double, since FMI has no exclusive bound.  An enumeration's bounds are
  its least and largest item values (set from ``items`` when not given).
* ``items``: an enumeration's ((value, name, description), ...); in FMI 3
  the variable is an ``Enumeration`` of the declared type ``type_name``
  (``TypeDefinitions/EnumerationType``) moved with ``fmi3Get/SetInt64``; in
  FMI 2 it stays an Integer bounded by its items (``fmi2Get/SetInteger``,
  its items named in its description), because OSP's libcosim ignores FMI 2
  Enumeration variables and Vico's ecos does not set them: a generator of
  FMI 2 ``SimpleType`` Enumerations would make the codes unreachable there.
  The values are the items' in both; a value that is no item is refused
  like one past a bound.
* ``fmi3_type``: the FMI 3 type of an Integer when not Int32 ("Int64" for
  the packet counters); FMI 2 has one Integer type (32 bits).
* ``depends_on``, ``array``: see the fields.

This module is bundled into every FMU under a name unique to that FMU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from auvsync_fmu_support.fast_access import FastAccess
from auvsync_fmu_support.shared import enabled_by_environment, offer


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
    #: the physical quantity, a key of QUANTITIES ("": the default quantity of the unit)
    quantity: str = ""
    #: an enumeration's items, ((value, name, description), ...) in value order; () for none
    items: tuple = ()
    #: the declared type of an enumeration (variables with the same items share it)
    type_name: str = ""
    #: FMI 3 type of an Integer when not "Int32" ("Int64")
    fmi3_type: str = ""

    def __post_init__(self):
        if self.items:  # an enumeration is bounded by its items
            values = [value for value, _, _ in self.items]
            if self.min is None:
                object.__setattr__(self, "min", min(values))
            if self.max is None:
                object.__setattr__(self, "max", max(values))

    @property
    def enumeration(self) -> bool:
        return bool(self.items)

    @property
    def the_quantity(self) -> str:
        """The declared quantity, else the unit's default ("" for a String, or an enumeration without one)."""
        return self.quantity or DEFAULT_QUANTITY.get(self.unit, "")


#: the least positive double: the ``min`` of a quantity that must be > 0 (FMI bounds are inclusive)
POSITIVE = math.nextafter(0.0, 1.0)


#: SI base-unit exponents of every unit the FMUs use (FMI 2 and 3 BaseUnit attributes).  None: the
#: unit has no BaseUnit, because its exponents are not integers (FMI's are xs:int): the noise
#: intensity of a Gauss-Markov speed, m/s^1.5 (dV = -mu V dt + sigma dW, dW in s^0.5).
UNITS: dict = {
    "1": {},
    "m": {"m": 1},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m/s1.5": None,
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/m": {"m": -1},
    "bit/s": {"s": -1},
    "bit": {},
    "byte": {},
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

#: quantity -> the unit every variable of that quantity is declared in (the table the unit test checks against)
QUANTITIES: dict = {
    "Length": "m",
    "Time": "s",
    "Mass": "kg",
    "Angle": "rad",
    "Velocity": "m/s",
    "Acceleration": "m/s2",
    "NoiseIntensity": "m/s1.5",
    "AngularVelocity": "rad/s",
    "AngularAcceleration": "rad/s2",
    "Rate": "1/s",
    "RateOfRate": "1/s2",
    "Curvature": "1/m",
    "BitRate": "bit/s",
    "Bits": "bit",
    "DataSize": "byte",
    "Force": "N",
    "Torque": "N.m",
    "ForceRate": "N/s",
    "TorqueRate": "N.m/s",
    "MassPerLength": "kg/m",
    "MomentOfInertia": "kg.m2",
    "MassPerAngle": "kg/rad",
    "MassLengthPerAngle": "kg.m/rad",
    "InertiaPerAngleSquared": "kg.m2/rad2",
    # dimensionless quantities: each variable of unit "1" names one of these
    "Ratio": "1",
    "Probability": "1",
    "Count": "1",
    "Seed": "1",
    "VehicleNumber": "1",
    "Weight": "1",
    "PathParameter": "1",
    "NormalisedCoordinate": "1",
    "Multiplier": "1",
}

#: unit -> its quantity when a variable names none ("1" has no default: say what is dimensionless)
DEFAULT_QUANTITY: dict = {unit: q for q, unit in QUANTITIES.items() if unit != "1"}

#: kind -> Python type of the value
_TYPES = {"Real": float, "Integer": int, "String": str}


def check(variables) -> None:
    """Units, quantities, kinds and enumerations of the declarations (a ValueError names the variable)."""
    for var in variables:
        if var.unit not in UNITS:
            raise ValueError(f"variable {var.name}: unknown unit {var.unit!r}")
        if var.kind == "String" and var.causality != "parameter":
            raise ValueError(f"variable {var.name}: String variables can only be parameters")
        if var.items and (var.kind != "Integer" or not var.type_name):
            raise ValueError(f"variable {var.name}: an enumeration is an Integer with a type_name")
        if var.kind == "String" or var.enumeration:
            continue
        quantity = var.the_quantity
        if quantity not in QUANTITIES:
            raise ValueError(f"variable {var.name}: unit {var.unit!r} needs a quantity (one of QUANTITIES), got {var.quantity!r}")
        if QUANTITIES[quantity] != var.unit:
            raise ValueError(f"variable {var.name}: quantity {quantity} is in {QUANTITIES[quantity]!r}, not {var.unit!r}")


def enumerated(*names: str, first: int = 0) -> tuple:
    """The items ((value, name, ""), ...) of a code whose values count from ``first`` in the order of ``names``."""
    return tuple((first + k, name, "") for k, name in enumerate(names))


def variability(var) -> str:
    """FMI variability of a declaration: parameters fixed, Integer (and enumeration) signals discrete, Real continuous."""
    if var.causality == "parameter":
        return "fixed"
    return "discrete" if var.kind == "Integer" else "continuous"


def enumeration_types(variables) -> dict:
    """type_name -> items of every enumeration of the declarations (a ValueError if one name has two sets of items)."""
    types = {}
    for var in variables:
        if var.items:
            if types.setdefault(var.type_name, var.items) != var.items:
                raise ValueError(f"variable {var.name}: enumeration type {var.type_name} declared with other items")
    return types


def out_of_bounds(var, value) -> str | None:
    """Why ``value`` is refused for ``var`` (its bounds, its items), or None when it is accepted."""
    if var.kind == "String":
        return None
    if var.kind == "Real" and not math.isfinite(value):
        return f"{var.name} = {value!r} is not finite"
    if var.items and value not in {v for v, _, _ in var.items}:
        names = ", ".join(f"{v} ({n})" for v, n, _ in var.items)
        return f"{var.name} = {value!r} is none of its values: {names}"
    if var.min is not None and value < var.min:
        bound = "> 0" if var.min == POSITIVE else f">= {var.min!r}"
        return f"{var.name} = {value!r} is below its bound: {var.name} must be {bound}"
    if var.max is not None and value > var.max:
        return f"{var.name} = {value!r} is above its bound: {var.name} must be <= {var.max!r}"
    return None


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
    is offered to the loader shim (:func:`auvsync_fmu_support.shared.offer`), which
    then moves its Real inputs and outputs without pythonfmu's wrapper.
    """
    check(variables)
    for var in variables:
        if not hasattr(slave, var.name):
            setattr(slave, var.name, _TYPES[var.kind](var.start))
    if getattr(slave, "fmi_version", 2) == 3:  # pythonfmu3: the adapter of auvsync_fmu_support.fmi3 registers (arrays)
        guard(slave, variables, slave.error_status)
        slave.register_declared(variables)
        return
    from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Variability, Integer, Real, String
    from pythonfmu.enums import Fmi2Status

    guard(slave, variables, Fmi2Status.error)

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


#: the model's own errors, which a guarded call reports as Error (anything else stays pythonfmu's Fatal)
MODEL_ERRORS = (ValueError, ArithmeticError)


def guard(slave, variables, error_status) -> None:
    """Make the slave report a bad parameter and the model's own errors as Error instead of raising them.

    pythonfmu (and pythonfmu3) turn every exception of a callback into
    Fatal, which poisons every instance of the FMU in the process.  Here
    ``enter_initialization_mode`` and ``exit_initialization_mode`` first
    check every parameter against its declaration (:func:`out_of_bounds`),
    and they, ``do_step``, ``_refresh`` and ``_refresh_light`` catch
    :data:`MODEL_ERRORS`: the message goes to the host's logger with status
    ``error_status`` (naming the instance, the variable, the value and the
    bound), and the call returns (``do_step``: False).  The loader shim turns
    a call during which an Error message came into fmi2Error / fmi3Error
    (``src/fmu_shim``); other instances of the FMU go on.  Installed before
    :class:`FastAccess` and the shim's offer take these methods.
    """
    parameters = [var for var in variables if var.causality == "parameter" and var.kind != "String"]
    refused = [0]  # Error messages logged so far: a call during which one was logged (by a guarded call inside it) fails

    def bad_parameter():
        for var in parameters:
            why = out_of_bounds(var, getattr(slave, var.name))
            if why is not None:
                return why
        return None

    def guarded(method, checks: bool, failed):
        def call(*args):
            why = bad_parameter() if checks else None
            if why is None:
                before = refused[0]
                try:
                    result = method(*args)
                except MODEL_ERRORS as err:
                    why = str(err)
                else:
                    return result if refused[0] == before else failed
            head = f"{slave.instance_name}: "
            slave.log(why if why.startswith(head) else head + why, error_status)
            refused[0] += 1
            return failed

        call.__name__ = getattr(method, "__name__", "call")
        return call

    for name, checks, failed in (("enter_initialization_mode", True, None), ("exit_initialization_mode", True, None),
                                 ("do_step", False, False), ("_refresh", False, None), ("_refresh_light", False, None)):
        method = getattr(slave, name, None)
        if method is not None:
            setattr(slave, name, guarded(method, checks, failed))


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
