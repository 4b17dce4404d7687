"""What every table model shares: strict types, forbidden extras, and the words of its errors.

A table is a :class:`Table` (``extra="forbid"``, strict: a TOML integer is a number, a
bool is not, ``2.0`` is not an integer; no inf or nan).  :class:`Msg` in a field's
``Annotated`` metadata words a rule differently from the default (``why`` after an
integer range, a rule's own text); :func:`fail` is a model validator's error, worded
as it will be printed.  :func:`step`, :func:`field_msg` and :func:`known_fields` walk
the models along an error's location for :mod:`auvsync_orchestrator.scenario.errors`.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field
from types import UnionType
from typing import Annotated, Any, Union

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field
from pydantic_core import PydanticCustomError

from auvsync_core import SEED_MAX


class Table(BaseModel):
    """A TOML table: unknown keys are errors, types are strict, numbers finite."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, protected_namespaces=(), frozen=True)
    #: the text of an unknown key's error, and of keys that are known elsewhere ({key: text})
    EXTRA: typing.ClassVar[str] = "unknown field"
    EXTRA_RULES: typing.ClassVar[dict] = {}
    #: the value of the discriminator that selects this variant of a union (path type, model)
    TAG: typing.ClassVar[str | None] = None


@dataclass(frozen=True, eq=False)  # hashed by identity (types holding it are hashed)
class Msg:
    """How a field's broken rules are worded, where the default words are not today's.

    ``rules``: {pydantic error type or "range"/"length": text with {value}, {number}};
    ``why``: a reason appended to an integer range; ``parent``: the error is the table's;
    ``number``: a range error on an integer input is still worded as for a number.
    """

    rules: dict = field(default_factory=dict)
    why: str = ""
    span: str = ""
    parent: bool = False
    number: bool = False

    def get(self, kind: str):
        if kind in self.rules:
            return self.rules[kind]
        group = {"greater_than": "range", "greater_than_equal": "range", "less_than_equal": "range", "less_than": "range",
                 "too_short": "length", "too_long": "length"}.get(kind)
        return self.rules.get(group)


def show(value) -> str:
    """A value for an error message: its repr, shortened (a field may hold a huge number or string)."""
    try:
        text = repr(value)
    except ValueError:  # an integer too long to print (Python's int_max_str_digits)
        return "an integer of more than 4300 digits"
    return text if len(text) <= 60 else f"{text[:40]}... ({len(text)} characters)"


def tables(model, key: str, most: int | None = None):
    """A non-empty array of tables (``[[key]]``), of at most ``most`` tables when given."""
    text = f"must be a non-empty array of tables ([[{key}]])"
    rules = {"list_type": text, "too_short": text}
    if most is None:
        return Annotated[list[model], Field(min_length=1), Msg(rules=rules)]
    rules["too_long"] = f"must be at most {most:,} tables ([[{key}]]), got {{actual_length}}"
    return Annotated[list[model], Field(min_length=1, max_length=most), Msg(rules=rules)]


def fail(message: str, at: str | None = None) -> PydanticCustomError:
    """A validator's error, printed as ``<table>.<at>: <message>``."""
    return PydanticCustomError("scenario", "{message}", {"message": message, "at": at})


def _sized(length):
    """Before a list of numbers is read item by item: it is a list, of ``length`` entries ("n": one per vehicle)."""

    def check(value, info):
        if not isinstance(value, list):
            raise fail(f"must be a list of numbers, got {show(value)}")
        n = (info.context or {}).get("n") if length == "n" else length
        if n is not None and len(value) != n:
            raise fail(f"must have {n} entries, got {len(value)}")
        return value

    return check


def numbers(length=None, item=float):
    """A list of finite numbers (each an ``item``: a bounded type), of ``length`` entries ("n": one per vehicle) if given."""
    sized = [Field(min_length=length, max_length=length)] if isinstance(length, int) else []
    return Annotated[list[item], *sized, BeforeValidator(_sized(length))]


def _strict_int(value):
    if isinstance(value, bool) or not isinstance(value, int):
        raise PydanticCustomError("int_type", "Input should be a valid integer")
    return value


def _desc(description: str, **extra) -> dict:
    return {"description": description, **extra}


def number(description: str, default: Any = ..., *, unit: str, **bounds) -> Any:
    """A finite number (a TOML float or integer) in ``unit`` with optional bounds gt/ge/le.

    Every key carries its unit in its JSON Schema as ``"unit"`` (the docs' key reference reads it
    there, and the description ends with it, :func:`with_unit`): an SI symbol ("m", "m/s", "1/s",
    "rad"...), "1" for a dimensionless number (a probability, a count), "-" for what is no quantity
    (a name, a choice, a table).
    """
    return Field(default, description=with_unit(description, unit), json_schema_extra={"unit": unit}, **bounds)


#: units that are not written after a description: "-" (no quantity), "1" (dimensionless)
UNITLESS = ("-", "1")


def with_unit(description: str, unit: str) -> str:
    """The description as the schema gives it: the text, then the unit in brackets (``"radius, > 0 [m]"``)."""
    return description if unit in UNITLESS else f"{description} [{unit}]"


def key(default: Any = ..., *, description: str, unit: str, **kwargs) -> Any:
    """Any other key (a choice, an integer, a list, a table): its description and unit (as :func:`number`'s)."""
    return Field(default, description=with_unit(description, unit), json_schema_extra={"unit": unit}, **kwargs)


#: integer choices (direction, side): strict (a bool or 2.0 is no integer), and listed in the schema
Sign = Annotated[typing.Literal[1, -1], BeforeValidator(_strict_int), Msg(rules={"int_parsing_size": "must be one of [1, -1], got {shown}"})]
#: a seed of the FMUs (a 32-bit FMI Integer)
SEED_WHY = " (the FMUs hold seeds in a 32-bit FMI Integer)"
Seed = Annotated[int, Field(ge=0, le=SEED_MAX), Msg(why=SEED_WHY, span=f"in 0..{SEED_MAX}")]


#: The sizes a user can type are bounded so that ``auvsync check`` of any file ends within about a second
#: and well under 1 GB (benchmarks/check_bounds.py measures the worst file at each bound):
#: every coordinate, offset, radius, amplitude and length of a path or a vehicle [m] (10,000 km; beyond it a
#: path's samples lose their metres and its arc length its millimetres in a float)
MAX_DISTANCE = 1e7
#: the points of a waypoint or spline path, the lanes of a lawnmower, the lobes of a Lissajous figure
MAX_POINTS = 10_000
MAX_SPLINE_POINTS = 1_000
MAX_LANES = 1_000
MAX_FREQUENCY = 500
#: vehicles in one scenario (the pre-flight compares every pair: about a second at this bound)
MAX_VEHICLES = 500
_FAR = f"{MAX_DISTANCE:g} m (10,000 km)"
#: a coordinate or an offset [m], and a radius, amplitude or length (> 0) [m], bounded by :data:`MAX_DISTANCE`
Coordinate = Annotated[float, Field(ge=-MAX_DISTANCE, le=MAX_DISTANCE), Msg(rules={"range": f"must be within +-{_FAR}, got {{number}}"})]
Length = Annotated[float, Field(gt=0, le=MAX_DISTANCE), Msg(rules={"greater_than": "must be > 0, got {number}",
                                                                   "less_than_equal": f"must be at most {_FAR}, got {{number}}"})]


def _unwrap(tp):
    """(type, metadata) without Annotated."""
    meta = []
    while typing.get_origin(tp) is Annotated:
        meta.extend(tp.__metadata__)
        tp = tp.__origin__
    return tp, meta


def _is_model(tp) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def step(tp, item):
    """(the type at ``item`` below ``tp``, whether ``item`` is a union tag) along an error's location."""
    tp, _ = _unwrap(tp)
    origin = typing.get_origin(tp)
    if origin in (Union, UnionType):
        options = [_unwrap(a)[0] for a in typing.get_args(tp) if a is not type(None)]
        for option in options:
            if _is_model(option) and option.TAG == item:
                return option, True
        if len(options) == 1:
            return step(options[0], item)
        return None, False
    if origin in (list, tuple) and isinstance(item, int):
        args = typing.get_args(tp)
        return (args[0] if args else None), False
    if _is_model(tp) and isinstance(item, str) and item in tp.model_fields:
        info = tp.model_fields[item]
        return Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation, False
    return None, False


def field_msg(root, loc):
    """(the model holding the last key of ``loc``, that field's :class:`Msg` or None)."""
    tp, parent, msg = root, None, None
    for item in loc:
        bare, meta = _unwrap(tp)
        while typing.get_origin(bare) in (Union, UnionType):
            options = [a for a in typing.get_args(bare) if a is not type(None)]
            if len(options) != 1:
                break
            bare, more = _unwrap(options[0])
            meta = meta + more
        if _is_model(bare):
            parent = bare
        nxt, is_tag = step(tp, item)
        if is_tag:
            parent = nxt
        msg = None
        if isinstance(item, str) and not is_tag and nxt is not None:
            msg = next((m for m in _metadata(nxt) if isinstance(m, Msg)), None)
        tp = nxt
    return parent, msg


def _metadata(tp) -> list:
    """The Annotated metadata of ``tp``, through an Optional."""
    bare, meta = _unwrap(tp)
    if typing.get_origin(bare) in (Union, UnionType):
        options = [a for a in typing.get_args(bare) if a is not type(None)]
        if len(options) == 1:
            meta = meta + _metadata(options[0])
    return meta


def known_fields(model) -> set:
    return set(model.model_fields) if model is not None else set()
