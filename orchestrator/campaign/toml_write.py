"""A small TOML writer for scenario data (``tomllib`` reads TOML but cannot write it).

Enough for what ``tomllib.loads`` gives back from a scenario: tables,
arrays of tables, lists, strings, booleans, integers and finite floats.
Top-level tables become ``[name]`` sections, arrays of tables ``[[name]]``
sections, anything deeper an inline table.  ``tomllib.loads(dumps(d)) == d``
holds for such data (floats are written with ``repr``, which round-trips).
"""

from __future__ import annotations

import json
import math
import re

_BARE = re.compile(r"[A-Za-z0-9_-]+\Z")


def _key(k) -> str:
    if not isinstance(k, str):
        raise TypeError(f"TOML keys are strings, got {k!r}")
    return k if _BARE.match(k) else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        text = repr(v)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a valid TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }" if v else "{}"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _section(lines: list, header: str, table: dict) -> None:
    lines.append(header)
    for k, v in table.items():
        lines.append(f"{_key(k)} = {_value(v)}")
    lines.append("")


def dumps(data: dict) -> str:
    """TOML text for ``data`` (a dict as ``tomllib.loads`` returns it)."""
    lines = []
    for k, v in data.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            lines.append(f"{_key(k)} = {_value(v)}")
    if lines:
        lines.append("")
    for k, v in data.items():
        if isinstance(v, dict):
            _section(lines, f"[{_key(k)}]", v)
        elif _is_table_array(v):
            for item in v:
                _section(lines, f"[[{_key(k)}]]", item)
    return "\n".join(lines)
