"""The key reference of a scenario file: every table and key, from the models and their JSON Schema.

The models (:mod:`auvsync_orchestrator.scenario.models`) give the tables and how they nest (a union on
``type`` or ``model`` is one section per variant); the JSON Schema they make gives each key's type,
default and bounds, and its ``"unit"`` and description - what ``auvsync schema`` prints, so the
page and the schema cannot disagree.
"""

from __future__ import annotations

import json
import typing
from dataclasses import dataclass, field
from types import UnionType
from typing import Union

from pydantic import BaseModel

from auvsync_orchestrator.scenario.models import ScenarioFile, json_schema
from auvsync_orchestrator.scenario.models.base import UNITLESS

from .cells import code, escape


@dataclass
class Section:
    """One table of the file at one place: its TOML header, the variant it is, its rows."""

    path: str  # "vehicles[*].path" ("" for the top level)
    model: type
    array: bool  # an array of tables ([[...]])
    tag: tuple | None = None  # (discriminator key, value) of a union's variant
    rows: list = field(default_factory=list)

    @property
    def anchor(self) -> str:
        base = self.path.replace("[*]", "").replace(".", "-") or "top-level"
        return base + (f"-{self.tag[1]}" if self.tag else "")

    @property
    def header(self) -> str:
        if not self.path:
            return "Top level"
        name = self.path.replace("[*]", "")
        text = code(f"[[{name}]]" if self.array else f"[{name}]")
        return text + (f" with {code(f'{self.tag[0]} = {json.dumps(self.tag[1])}')}" if self.tag else "")


def _unwrap(tp):
    while typing.get_origin(tp) is typing.Annotated:
        tp = tp.__origin__
    return tp


def _tables(annotation) -> tuple[list, bool]:
    """The models a field holds (several for a union), and whether it is an array of them."""
    tp = _unwrap(annotation)
    array = False
    if typing.get_origin(tp) in (Union, UnionType):
        options = [_unwrap(a) for a in typing.get_args(tp) if a is not type(None)]
        if len(options) == 1:
            return _tables(options[0])
        models = [o for o in options if isinstance(o, type) and issubclass(o, BaseModel)]
        return models, False
    if typing.get_origin(tp) is list:
        tp = _unwrap(typing.get_args(tp)[0])
        array = True
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return [tp], array
    return [], False


def _discriminator(models) -> str | None:
    """The key that selects a union's variant: the one literal field every variant has."""
    if len(models) < 2:
        return None
    common = set.intersection(*(set(m.model_fields) for m in models))
    for name in sorted(common):
        if all(m.TAG is not None and typing.get_origin(m.model_fields[name].annotation) is typing.Literal for m in models):
            return name
    raise ValueError(f"no discriminator common to {[m.__name__ for m in models]}")


def _kind(prop: dict) -> str:
    """A key's type in words, from its JSON Schema."""
    if "anyOf" in prop or "oneOf" in prop:
        options = [o for o in prop.get("anyOf", prop.get("oneOf")) if o.get("type") != "null"]
        if all("$ref" in o for o in options) and len(options) > 1:
            return "table (one of several, see below)"
        return " or ".join(_kind(o) for o in options)
    if "$ref" in prop:
        return "table"
    if "const" in prop:
        return code(json.dumps(prop["const"]))
    if "enum" in prop:
        return "one of " + ", ".join(code(json.dumps(v)) for v in prop["enum"])
    kind = prop.get("type")
    if kind == "array":
        items = prop.get("items", {})
        if "$ref" in items:
            return "array of tables"
        inner = _kind(items) if items else "value"
        if inner.startswith("array"):
            return "array of arrays" + inner[len("array"):]
        return f"array of {inner}s" if " " not in inner else f"array of ({inner})"
    return kind or "value"


_BOUNDS = (("exclusiveMinimum", "> {}"), ("minimum", ">= {}"), ("exclusiveMaximum", "< {}"), ("maximum", "<= {}"),
           ("minItems", "{} or more entries"), ("maxItems", "at most {} entries"),
           ("exactItems", "exactly {} entries"))


def _bounds(prop: dict) -> str:
    """The bounds a key's schema states (through an optional, and of a list's items)."""
    parts = []
    for option in [prop, *prop.get("anyOf", [])]:
        if option.get("minItems") is not None and option.get("minItems") == option.get("maxItems"):
            option = {k: v for k, v in option.items() if k not in ("minItems", "maxItems")} | {"exactItems": option["minItems"]}
        for name, text in _BOUNDS:
            if name in option:
                parts.append(text.format(_number(option[name])))
        items = option.get("items")
        if isinstance(items, dict):
            inner = [text.format(_number(items[name])) for name, text in _BOUNDS[:4] if name in items]
            if inner:
                parts.append("each " + ", ".join(inner))
    return ", ".join(dict.fromkeys(parts)) or "-"


def _number(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _default(name: str, prop: dict, required: list) -> str:
    if name in required:
        return "**required**"
    if "default" not in prop:
        return "see description"
    value = prop["default"]
    if value is None:
        return "none"
    if isinstance(value, dict):
        return "its keys' defaults"
    return code(json.dumps(value))


def _unit(prop: dict) -> str:
    unit = prop.get("unit")
    if unit is None:
        raise ValueError(f"a key without a unit: {prop}")
    return {"1": "1 (dimensionless)", "-": "-"}.get(unit, code(unit))


def _description(prop: dict) -> str:
    text = prop.get("description") or ""
    if not text:
        raise ValueError(f"a key without a description: {prop}")
    unit = prop["unit"]
    if unit not in UNITLESS and text.endswith(f" [{unit}]"):
        text = text[: -len(unit) - 3]  # the unit has a column of its own
    return escape(text)


def sections() -> list[Section]:
    """Every table of a scenario file at every place it may stand, in the order of the file, with its rows."""
    schema = json_schema()
    defs = schema["$defs"]
    out: list[Section] = []

    def visit(model, path: str, array: bool, tag=None):
        props = schema if model is ScenarioFile else defs[model.__name__]
        section = Section(path, model, array, tag)
        out.append(section)
        below = []
        for name, info in model.model_fields.items():
            prop = props["properties"][name]
            models, many = _tables(info.annotation)
            at = f"{path}.{name}" if path else name
            kind = _kind(prop)
            if models:
                below.append((models, at + ("[*]" if many else ""), many))
            section.rows.append((at, name, kind, _unit(prop), _default(name, prop, props.get("required", [])), _bounds(prop),
                                 _description(prop), models, at + ("[*]" if many else "")))
        for models, at, many in below:
            key = _discriminator(models)
            for m in models:
                visit(m, at, many, (key, m.TAG) if key else None)

    visit(ScenarioFile, "", False)
    return out


def _link(section_of: dict, at: str, models, kind: str) -> str:
    """A table's type as links to its section (to each variant's section for a union)."""
    if len(models) == 1:
        return f"[{kind}](#{section_of[at, models[0]].anchor})"
    variants = ", ".join(f"[{code(section_of[at, m].tag[1])}](#{section_of[at, m].anchor})" for m in models)
    return f"table, by {code(section_of[at, models[0]].tag[0])}: {variants}"


def scenario_markdown() -> str:
    """The key reference, one section per table and variant, one row per key."""
    found = sections()
    section_of = {(s.path, s.model): s for s in found}
    lines = []
    for s in found:
        lines += ["", f"## {s.header} {{ #{s.anchor} }}", ""]
        doc = (s.model.__doc__ or "").strip()
        if doc and s.model is not ScenarioFile and not doc.startswith(("A TOML table", "A scenario:")):
            lines += [escape(" ".join(doc.split())), ""]
        lines += ["| TOML path | type | unit | default | bounds | description |", "|---|---|---|---|---|---|"]
        for at, _name, kind, unit, default, bounds, description, models, child in s.rows:
            if models:
                kind = _link(section_of, child, models, kind)
            lines.append(f"| {code(at)} | {kind} | {unit} | {default} | {bounds} | {description} |")
    return "\n".join(lines).lstrip() + "\n"


def key_paths() -> list[str]:
    """Every key's TOML path (``vehicles[*].path.lane_spacing``), the rows of the page."""
    return [row[0] for s in sections() for row in s.rows]


