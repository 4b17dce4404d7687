"""Where a key belongs: the tables of a scenario file that have a field of that name.

A key written at the wrong level (``stop_time`` at the top of the file instead of in
``[experiment]``) is an unknown field where it stands; :func:`belongs_in` names the
table(s) where it is known, as the file writes them (``[experiment]``,
``[[vehicles]]``, ``[vehicles.path]``), read from the models' declarations.
"""

from __future__ import annotations

import functools
import typing
from types import UnionType
from typing import Union

from .models.base import _is_model, _unwrap

#: How deep below the top of the file tables are searched (``[network.loss]`` is at depth 2).
MAX_DEPTH = 4


def _models(tp) -> list:
    """The (model, is_array) a field's type holds: a table, an optional one, an array of tables, the variants of a union."""
    tp, _ = _unwrap(tp)
    origin = typing.get_origin(tp)
    if origin in (Union, UnionType):
        return [m for a in typing.get_args(tp) if a is not type(None) for m in _models(a)]
    if origin in (list, tuple):
        args = typing.get_args(tp)
        return [(m, True) for m, _ in _models(args[0])] if args else []
    return [(tp, False)] if _is_model(tp) else []


@functools.cache
def tables_of(root) -> tuple:
    """Every table below ``root``: (its name as the file writes it, its model), top first, in declaration order."""
    out, queue = [], [("", root, 0)]
    while queue:
        prefix, model, depth = queue.pop(0)
        if depth >= MAX_DEPTH:
            continue
        for name, info in model.model_fields.items():
            for child, array in _models(info.annotation):
                dotted = f"{prefix}.{name}" if prefix else name
                out.append((f"[[{dotted}]]" if array else f"[{dotted}]", child))
                queue.append((dotted, child, depth + 1))
    return tuple(out)


def belongs_in(root, key, here) -> str:
    """The table(s) below ``root`` with a field ``key``, other than the model ``here`` ("" when none):
    ``[experiment]``, or ``[vehicles.path] (type 'line', 'circle')`` for variants of a union."""
    if not isinstance(key, str):
        return ""
    found: dict = {}
    if key in root.model_fields and root is not here:
        found["the top level of the file"] = []
    for name, model in tables_of(root):
        if model is here or key not in model.model_fields:
            continue
        tags = found.setdefault(name, [])
        if model.TAG is not None and model.TAG not in tags:
            tags.append(model.TAG)
    return " or ".join(name + (f" (for {', '.join(map(repr, tags))})" if tags else "") for name, tags in found.items())
