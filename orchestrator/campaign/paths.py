"""Dotted paths into TOML/JSON data: ``gains.k1``, ``vehicles[*].u0``, ``final.u[0]``.

A path is names separated by dots, each optionally followed by indices in
brackets: an integer (``vehicles[0]``) or ``*`` (every element of the list).
Names are TOML bare keys (letters, digits, ``_`` and ``-``).  Paths address
a scenario's data when a campaign sets a parameter, and a run's
``summary.json`` when it reads a metric.  Nothing is evaluated as code.
"""

from __future__ import annotations

import re

from ..scenario import did_you_mean

_NAME = re.compile(r"[A-Za-z0-9_-]+")
_INDEX = re.compile(r"\[(\*|[0-9]+)\]")
#: the step of a ``[*]`` index
ALL = slice(None)


class PathError(ValueError):
    """A dotted path is malformed, or does not fit the data it addresses."""


def parse_path(text: str) -> tuple:
    """``"vehicles[*].path.R"`` -> ``("vehicles", ALL, "path", "R")`` (indices as int, ``[*]`` as :data:`ALL`)."""
    if not isinstance(text, str) or not text:
        raise PathError(f"a dotted path must be a non-empty string, got {text!r}")
    steps = []
    for part in text.split("."):
        m = _NAME.match(part)
        if m is None:
            raise PathError(f"{text!r}: each part must start with a name (letters, digits, _ or -), got {part!r}")
        steps.append(m.group(0))
        pos = m.end()
        while pos < len(part):
            ix = _INDEX.match(part, pos)
            if ix is None:
                raise PathError(f"{text!r}: after {part[:pos]!r} expected [integer] or [*], got {part[pos:]!r}")
            steps.append(ALL if ix.group(1) == "*" else int(ix.group(1)))
            pos = ix.end()
    return tuple(steps)


def parse_paths(names) -> list:
    """Each of ``names`` parsed as :func:`parse_path`; the PathError of the first that is not a path starts "[i]: "."""
    out = []
    for i, name in enumerate(names):
        try:
            out.append(parse_path(name))
        except PathError as err:
            raise PathError(f"[{i}]: {err}") from None
    return out


def format_path(steps) -> str:
    out = ""
    for s in steps:
        if not isinstance(s, str):
            out += "[*]" if s == ALL else f"[{s}]"
        else:
            out += ("." if out else "") + s
    return out


def set_path(data: dict, text: str, value) -> list:
    """Set ``value`` at every place ``text`` addresses in ``data`` (changed in place).

    A missing last name is created (the scenario's validation then rejects
    unknown fields, naming them); a missing table on the way is created too.
    Indices must exist.  Returns the concrete paths that were set.
    """
    steps = parse_path(text)
    done = []

    def walk(node, k, where):
        step = steps[k]
        last = k == len(steps) - 1
        if isinstance(step, str):
            if not isinstance(node, dict):
                raise PathError(f"{format_path(where) or 'the scenario'} is not a table, so it has no field {step!r}")
            if last:
                node[step] = value
                done.append(format_path(where + (step,)))
                return
            if step not in node:
                if isinstance(steps[k + 1], str):
                    node[step] = {}
                else:
                    extra = did_you_mean(step, node)
                    raise PathError(f"{format_path(where + (step,))} does not exist{extra}, so it cannot be indexed")
            walk(node[step], k + 1, where + (step,))
            return
        if not isinstance(node, list):
            raise PathError(f"{format_path(where)} is not a list, so it cannot be indexed")
        if step == ALL:
            if not node:
                raise PathError(f"{format_path(where)} is an empty list")
            targets = range(len(node))
        else:
            if step >= len(node):
                raise PathError(f"index {step} is out of range; {format_path(where)} has {len(node)} entries")
            targets = (step,)
        for i in targets:
            if last:
                node[i] = value
                done.append(format_path(where + (i,)))
            else:
                walk(node[i], k + 1, where + (i,))

    walk(data, 0, ())
    return done


def get_path(data, text: str):
    """The value at ``text`` in ``data``; ``[*]`` gives a list.  Raises :class:`PathError` when absent."""
    steps = parse_path(text)

    def walk(node, k, where):
        if k == len(steps):
            return node
        step = steps[k]
        if isinstance(step, str):
            if not isinstance(node, dict) or step not in node:
                keys = sorted(node) if isinstance(node, dict) else []
                raise PathError(f"{format_path(where + (step,))} is absent" + (f" (present: {keys})" if keys else ""))
            return walk(node[step], k + 1, where + (step,))
        if not isinstance(node, list):
            raise PathError(f"{format_path(where)} is not a list")
        if step == ALL:
            return [walk(item, k + 1, where + (i,)) for i, item in enumerate(node)]
        if step >= len(node):
            raise PathError(f"index {step} is out of range; {format_path(where)} has {len(node)} entries")
        return walk(node[step], k + 1, where + (step,))

    return walk(data, 0, ())
