"""The variable reference of the three FMUs, from their one declaration per variable.

Each slave module declares its interface once, as :class:`auvsync_fmu_support.declare.Var` (name,
causality, unit, description, start, bounds); :func:`auvsync_fmu_support.declare.register` turns them
into the FMU's variables, and the build writes the same declarations into modelDescription.xml.
Here a slave is constructed in this process, as the FMU constructs it, and each variable it
registered is listed with its declaration: causality and variability as registered, unit,
start, bounds and description as declared.

The synchronisation FMU is built per fleet size N (``variables(n)`` of :mod:`auvsync_sync_fmu.slave`):
its per-vehicle variables are one row each as a pattern (``rho_i``, i = 1..N; ``link_k_w``,
k = 1..4N), found by comparing the declarations for two fleet sizes.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

from .cells import code, escape

#: fleet sizes whose declarations are compared to find the sync FMU's patterns: large enough that
#: an index is not mistaken for another number of a description
SIZES = (6, 7)


@dataclass
class Row:
    name: str
    causality: str
    variability: str
    unit: str
    start: str
    bounds: str
    description: str
    kind: str


def _slaves() -> list:
    """[(title, FMU model name, slave class, declarations, the sync module or None)]."""
    from auvsync_controller_fmu import slave as controller
    from auvsync_sync_fmu import slave as sync
    from auvsync_vehicle_fmu import slave as vehicle

    return [
        ("Vehicle", vehicle.AuvsyncVehicle, vehicle.VARIABLES, None),
        ("Controller", controller.AuvsyncController, controller.VARIABLES, None),
        ("Synchronisation", sync.AuvsyncSync, sync.VARIABLES, sync),
    ]


def _registered(cls) -> dict:
    """{name: (causality, variability)} of the variables a slave of ``cls`` registers."""
    slave = cls(instance_name="docs")
    return {v.name: (v.causality.name, v.variability.name) for v in slave.vars.values()}


def _value(value) -> str:
    if isinstance(value, str):
        return code(json.dumps(value))
    return code(f"{value:g}" if isinstance(value, float) else value)


def _bounds(var) -> str:
    return _bound_text(var.min, var.max, var.items) or "-"


def _bound_text(vmin, vmax, items=()) -> str:
    """">= a, <= b" (a min of the least positive double reads "> 0"); an enumeration's items "0 name, 1 name"."""
    if items:
        return ", ".join(f"{value} {name}" for value, name, _ in items)
    low = ("> 0" if vmin == math.nextafter(0.0, 1.0) else f">= {_plain(vmin)}") if vmin is not None else ""
    parts = [low, f"<= {_plain(vmax)}" if vmax is not None else ""]
    return ", ".join(p for p in parts if p)


def _plain(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _rows(variables, registered: dict) -> list:
    rows = []
    for var in variables:
        causality, variability = registered[var.name]
        start = "(calculated)" if var.causality == "output" else _value(var.start)
        rows.append(Row(code(var.name), causality, variability, var.unit, start, _bounds(var), escape(var.description), var.kind))
    return rows


_INDEX = re.compile(r"(?<=_)\d+(?=_|$)")


def _family(name: str) -> str:
    return _INDEX.sub("#", name)


def sync_patterns(module) -> list:
    """The sync FMU's declarations as patterns: [(pattern Var-like dict, index letter, count text)].

    A name with a number between underscores (``rho_7``, ``link_12_w``) is one member of a family;
    the family's size at the two :data:`SIZES` gives its range (N, 4N...), its member with the
    largest index gives the pattern (that index replaced by ``i``, or ``k`` for a range other
    than 1..N, in the name, the description and a bound equal to N).  Every member's declaration
    is checked against the pattern; one that differs otherwise raises.
    """
    a, b = SIZES
    decl = {n: module.variables(n) for n in SIZES}
    families: dict = {}
    for var in decl[b]:
        families.setdefault(_family(var.name), []).append(var)
    counts = {}
    for var in decl[a]:
        counts[_family(var.name)] = counts.get(_family(var.name), 0) + 1
    out = []
    for family, members in families.items():
        if "#" not in family:
            out.append((members[0], None, None))
            continue
        slope = len(members) - counts.get(family, 0)
        offset = len(members) - slope * b
        letter = "i" if (slope, offset) == (1, 0) else "k"
        count = ("" if slope == 1 else str(slope)) + "N" + (f" {offset:+d}".replace("+", "+ ").replace("-", "- ") if offset else "")
        out.append((_pattern(members, letter, b), letter, count))
    return out


def _pattern(members, letter: str, n: int):
    last = members[-1]
    index = int(_INDEX.search(last.name).group())
    hole = "\0"  # where the index stands in the pattern
    name = _INDEX.sub(hole, last.name, count=1)
    text = re.sub(rf"(?<![\w.]){index}(?![\w.])|(?<=_){index}(?![\w.])", hole, last.description)

    def bound(value):
        return "N" if value == n and value else value

    shape = (last.unit, last.causality, last.kind, bound(last.min), bound(last.max))
    for var in members:
        k = str(int(_INDEX.search(var.name).group()))
        if (name.replace(hole, k), text.replace(hole, k), shape) != (var.name, var.description,
                                                                    (var.unit, var.causality, var.kind, bound(var.min), bound(var.max))):
            raise ValueError(f"the sync FMU's {var.name} does not follow the pattern of {last.name}")
    starts = [m.start for m in members]
    start = _value(starts[0]) if len(set(starts)) == 1 else "varies: " + ", ".join(_plain(s) for s in starts[:n + 1]) + ", ..."
    vmin, vmax = shape[3], shape[4]
    bounds = _bound_text(vmin, vmax)
    return {"name": name.replace(hole, letter), "description": text.replace(hole, letter), "unit": last.unit, "causality": last.causality,
            "kind": last.kind, "start": start, "bounds": bounds or "-", "member": last.name}


def _sync_rows(module, registered: dict) -> list:
    rows = []
    for pattern, letter, count in sync_patterns(module):
        if letter is None:
            rows += _rows([pattern], registered)
            continue
        member = _INDEX.sub("1", pattern["member"], count=1)  # a member that exists at every size, as registered
        causality, variability = registered[member]
        name = f"{code(pattern['name'])} ({letter} = 1..{count})"
        if pattern["causality"] == "output":
            pattern["start"] = "(calculated)"
        if "varies" in pattern["start"]:
            pattern["start"] += f" (N = {SIZES[1]})"
        rows.append(Row(name, causality, variability, pattern["unit"], pattern["start"], pattern["bounds"],
                        escape(pattern["description"]), pattern["kind"]))
    return rows


def tables() -> list:
    """[(title, FMU class name, rows)] of the three FMUs."""
    out = []
    for title, cls, variables, module in _slaves():
        registered = _registered(cls)
        rows = _sync_rows(module, registered) if module is not None else _rows(variables, registered)
        out.append((title, cls.__name__, rows))
    return out


_UNIT = {"1": "1 (dimensionless)"}


def fmu_markdown() -> str:
    lines = []
    for title, model, rows in tables():
        lines += ["", f"## {title} FMU ({code(model + ('N' if title == 'Synchronisation' else ''))}) {{ #{title.lower()} }}", ""]
        if title == "Synchronisation":
            lines += ["One FMU per fleet size N (`AuvsyncSync2`, `AuvsyncSync3`, ...). A variable of each vehicle i = 1..N, "
                      "or of each entry k of the edge list, is one row: `rho_i` stands for `rho_1` ... `rho_N`.", ""]
        lines += ["| variable | causality | variability | type | unit | start | bounds | description |",
                  "|---|---|---|---|---|---|---|---|"]
        lines += [f"| {r.name} | {r.causality} | {r.variability} | {r.kind} | {_UNIT.get(r.unit, code(r.unit))} | {r.start} | {r.bounds} | "
                  f"{r.description} |" for r in rows]
    return "\n".join(lines).lstrip() + "\n"
