"""The scenario's errors: :class:`ScenarioError`, and pydantic's ValidationError said in one line.

Every message names the field by its path in the file (``vehicles[2].path.R``), the
rule and the value (``must be > 0, got -3.0``), and suggests the closest known key for
a misspelt one, or the table a key written at the wrong level belongs in
(``stop_time: unknown field here; it belongs in [experiment]``).  :func:`translate`
turns the errors pydantic reports into those lines, in the order of the file, at most
:data:`MAX_ERRORS` of them.
"""

from __future__ import annotations

import difflib

from pydantic import BaseModel, ValidationError

from .models.base import Msg, field_msg, known_fields, show, step
from .placement import belongs_in

#: The most errors of one file reported (the rest are counted in a last line).
MAX_ERRORS = 20


class ScenarioError(ValueError):
    """A scenario is invalid; the message names the field, one line per error.

    ``lines``: every error found, one line each (the message is them joined by newlines).
    """

    def __init__(self, message: str, lines: list | None = None):
        super().__init__(message)
        self.lines = list(lines) if lines else [message]


def did_you_mean(word, choices) -> str:
    """" (did you mean 'x'?)" for the closest of ``choices`` to a misspelt ``word``, or "".

    A close match (difflib's ratio >= 0.6) is named alone; failing that, the
    few names at ratio >= 0.4 (``kk`` -> ``k0`` ... ``k4``), since a short key
    has no close match by that ratio.
    """
    if not isinstance(word, str) or len(word) >= 100:
        return ""
    names = [c for c in choices if isinstance(c, str)]
    near = difflib.get_close_matches(word, names, n=1) or sorted(difflib.get_close_matches(word, names, n=5, cutoff=0.4))
    if not near:
        return ""
    return f" (did you mean {near[0]!r}?)" if len(near) == 1 else " (did you mean one of " + ", ".join(map(repr, near)) + "?)"


def where(loc) -> str:
    """``('vehicles', 2, 'path', 'R')`` -> ``vehicles[2].path.R``."""
    out = ""
    for item in loc:
        out += f"[{item}]" if isinstance(item, int) else (f".{item}" if out else str(item))
    return out


def _number(value) -> str:
    try:
        return repr(float(value))
    except (OverflowError, TypeError, ValueError):
        return show(value)


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _span(ctx: dict) -> str:
    lo, hi = ctx.get("ge"), ctx.get("le")
    return f"in {lo}..{hi}" if lo is not None and hi is not None else (f">= {lo}" if lo is not None else f"<= {hi}")


def _choices(expected: str) -> list:
    """pydantic's "'a', 'b' or 'c'" back into ['a', 'b', 'c']."""
    import ast

    return list(ast.literal_eval("[" + expected.replace("' or '", "', '").replace(" or ", ", ") + "]"))


def _rule(kind: str, value, ctx: dict, msg: Msg | None, data_at, parent_known) -> str:
    """The rule broken, in today's words (``must be > 0, got -3.0``)."""
    custom = msg.get(kind) if msg is not None else None
    if custom is not None:
        return custom.format(value=value, shown=show(value), number=_number(value) if not isinstance(value, str) else value, **ctx)
    if kind == "float_type":
        if _is_int(value):
            return f"must be a finite number, got an integer too large for a float ({show(value)})"
        return f"must be a number, got {show(value)}"
    if kind == "finite_number":
        return f"must be finite, got {_number(value)}"
    if kind in ("greater_than", "greater_than_equal", "less_than_equal", "less_than"):
        if all(_is_int(v) for v in ctx.values()) and (msg is None or not msg.number):  # an integer field
            return f"must be an integer {msg.span if msg and msg.span else _span(ctx)}{msg.why if msg else ''}, got {show(value)}"
        op = {"greater_than": "> {gt}", "greater_than_equal": ">= {ge}", "less_than_equal": "<= {le}", "less_than": "< {lt}"}[kind]
        bound = op.format(**{k: (int(v) if float(v).is_integer() else v) for k, v in ctx.items()})
        return f"must be {bound}, got {_number(value)}"
    if kind in ("int_type", "int_from_float", "int_parsing"):
        return f"must be an integer, got {show(value)}"
    if kind in ("string_type", "str_type"):
        return f"must be a string, got {show(value)}"
    if kind == "literal_error" or kind == "union_tag_invalid":
        options = _choices(ctx["expected"]) if kind == "literal_error" else _choices(ctx["expected_tags"])
        if all(isinstance(o, str) for o in options):
            if not isinstance(value, str):
                return f"must be a string, got {show(value)}"
            return f"unknown value {show(value)}{did_you_mean(value, options)}; expected one of {options}"
        if not _is_int(value):
            return f"must be an integer, got {show(value)}"
        return f"must be one of {options}, got {show(value)}"
    if kind in ("list_type", "tuple_type"):
        return f"must be a list of numbers, got {show(value)}"
    if kind in ("too_short", "too_long"):
        return f"must have {ctx.get('min_length') if kind == 'too_short' else ctx.get('max_length')} entries, got {ctx.get('actual_length')}"
    if kind == "missing":  # a hint among the keys not read before this one
        near = [k for k in (data_at if isinstance(data_at, dict) else {}) if isinstance(k, str) and len(k) < 100 and k not in parent_known]
        hint = difflib.get_close_matches(value, near, n=1)
        return "missing" + (f" (there is an unknown field {hint[0]!r}: misspelt?)" if hint else "")
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return f"must be a table, got {type(value).__name__} {show(value)}"
    raise KeyError(kind)


def translate(err: ValidationError, root: type[BaseModel], data) -> ScenarioError:
    """Every error of ``err`` (validating ``data`` as ``root``), one line each in the order of the file.

    At most :data:`MAX_ERRORS` lines, then one saying how many more there are.
    """
    errors = err.errors(include_url=False)
    ordered = sorted(range(len(errors)), key=lambda k: (_position(data, errors[k]["loc"]), k))
    lines, seen = [], set()
    for done, k in enumerate(ordered):
        if len(lines) == MAX_ERRORS:  # the rest counted, not worded (a fleet of thousands can hold thousands)
            lines.append(f"... and {len(ordered) - done} more error(s) (the first {MAX_ERRORS} shown)")
            break
        line = str(_one(errors[k], root, data))
        if line not in seen:  # (a union's options can repeat one error)
            seen.add(line)
            lines.append(line)
    return ScenarioError("\n".join(lines), lines)


def _position(data, loc) -> tuple:
    """Where ``loc`` is in the file: the index of each key in its table (tomllib keeps the file's order); a key the
    file lacks (a missing field) sorts after its table's keys."""
    out = []
    for item in loc:
        if isinstance(data, dict) and item in data:
            out.append(list(data).index(item))
            data = data[item]
        elif isinstance(data, list) and isinstance(item, int) and item < len(data):
            out.append(item)
            data = data[item]
        elif isinstance(data, dict) or isinstance(data, list):
            out.append(len(data))
            data = None
    return tuple(out)


def _one(first: dict, root: type[BaseModel], data) -> ScenarioError:
    """One error of pydantic's as a one-line ScenarioError."""
    kind, loc, value, ctx = first["type"], list(first["loc"]), first.get("input"), dict(first.get("ctx") or {})
    if kind == "scenario":  # a model validator's own message; ctx "at": the field it is about
        at = ctx.get("at")
        path = where(_clean(root, loc) + (at if isinstance(at, list) else [] if at is None else [at]))
        return ScenarioError(f"{path}: {ctx['message']}" if path else ctx["message"])
    clean = _clean(root, loc)
    parent_model, msg = field_msg(root, loc)
    if kind in ("missing", "extra_forbidden"):
        value = clean[-1]
        if kind == "extra_forbidden" and parent_model is not None:
            if value in parent_model.EXTRA_RULES:
                return ScenarioError(f"{where(clean)}: {parent_model.EXTRA_RULES[value]}")
            if isinstance(value, str) and len(value) > 60:
                clean[-1] = value[:40] + "..."
            home = belongs_in(root, value, parent_model)
            if home:
                variant = f"for {parent_model.TAG!r}" if parent_model.TAG is not None else "here"
                return ScenarioError(f"{where(clean)}: {parent_model.EXTRA} {variant}; it belongs in {home}")
            return ScenarioError(f"{where(clean)}: {parent_model.EXTRA}{did_you_mean(value, sorted(known_fields(parent_model)))}")
    data_at = _walk(data, loc[:-1])
    if kind in ("model_type", "dict_type", "model_attributes_type") and not clean:
        return ScenarioError(f"scenario: must be a table, got {type(value).__name__} {show(value)}")
    known = set()
    if kind in ("union_tag_not_found", "union_tag_invalid"):  # the discriminator (path type, model) is the field
        key = ctx["discriminator"].strip("'").removesuffix("()")
        data_at, known, clean = _walk(data, loc), {key}, clean + [key]
        kind, value = ("missing", key) if kind == "union_tag_not_found" else (kind, data_at.get(key))
    elif parent_model is not None and kind == "missing":
        names = list(parent_model.model_fields)
        known = set(names[:names.index(value) + 1]) if value in names else set(names)
    if clean and isinstance(clean[-1], int) and kind in ("float_type", "finite_number") and not _is_int(value):
        return ScenarioError(f"{where(clean)}: must be a finite number, got {show(value)}")
    try:
        rule = _rule(kind, value, ctx, msg, data_at, known)
    except KeyError:  # a rule of pydantic's this module does not word: pydantic's own words
        rule = f"{first['msg'][0].lower()}{first['msg'][1:]}, got {show(value)}"
    if msg is not None and msg.parent and msg.get(kind) is not None:
        clean = clean[:-1]
    return ScenarioError(f"{where(clean)}: {rule}")


def _clean(root, loc) -> list:
    """``loc`` without pydantic's union tags (``vehicles.0.path.circle.R`` -> ``vehicles.0.path.R``)."""
    out, model = [], root
    for item in loc:
        model, is_tag = step(model, item)
        if not is_tag:
            out.append(item)
    return out


def _walk(data, loc):
    for item in loc:
        if isinstance(data, dict) and item in data:
            data = data[item]
        elif isinstance(data, list) and isinstance(item, int) and item < len(data):
            data = data[item]
    return data
