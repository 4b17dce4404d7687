"""The generated ``variables.h`` of a C model: its variables, from the declarations and the finished description.

One header per model and FMI version (``src/auvsync_c/fmi/model.h`` says
how the shared layer and the model use it):

* ``ModelVariables``: one member per variable of the FMI 3 layout
  (:func:`auvsync_fmu_support.declare.layout`) under the declaration's name: Reals
  ``double``, Integers ``int32_t``, Strings ``const char *`` (texts of any length the layer allocates),
  an FMI 3 array a C array of its elements (FMI 2's scalars ``rho_1`` ...
  are its elements, in order);
* ``MODEL_LEN_<array>``, ``MODEL_N_VEHICLES`` (the sync FMU), the model
  identifier and the FMU's token;
* ``VR_<name>``: the value reference of every variable of the FMU's FMI
  version, read from the description (so equal to the Python FMU's);
* under ``MODEL_VARIABLE_TABLE`` (the layer's): ``MODEL_STARTS`` (every
  start value, as a C initialiser) and ``MODEL_VARIABLES`` (name, value
  reference, type, causality, offset, elements, min/max of each FMI variable,
  in the order of the description).

:func:`network_size` writes the second generated header, ``network_size.h``:
``NETWORK_MAX_N``, the fleet the C network core is sized for (the sync FMU's
N, 1 in the FMUs without a network; ``src/auvsync_c/core/network.h``).

Start values and bounds are written with ``repr`` (17 significant digits,
which a C compiler rounds back to the same double).
"""

from __future__ import annotations

import math

from .description import variables_of

_C_TYPES = {"Real": "double", "Integer": "int32_t", "Int64": "int64_t", "Enumeration": "int32_t", "Boolean": "int32_t"}
_TABLE_TYPES = {"Real": "MODEL_FLOAT64", "Integer": "MODEL_INT32", "Int64": "MODEL_INT64", "Enumeration": "MODEL_ENUMERATION",
                "Boolean": "MODEL_BOOLEAN", "String": "MODEL_STRING"}


def _kind(var) -> str:
    """The C twin's kind of a declaration: Real, Integer, Int64 (an Integer that FMI 3 moves as Int64), Enumeration, String."""
    if var.kind == "Integer" and getattr(var, "items", ()):
        return "Enumeration"
    if var.kind == "Integer" and getattr(var, "fmi3_type", "") == "Int64":
        return "Int64"
    return var.kind
_CAUSALITIES = {"parameter": "MODEL_PARAMETER", "input": "MODEL_INPUT", "output": "MODEL_OUTPUT",
                "independent": "MODEL_INDEPENDENT"}


class HeaderError(ValueError):
    """A declaration that the C twin cannot hold (a name that is no C identifier, an unknown kind)."""


def c_number(value, kind: str = "Real") -> str:
    """A C literal of a start value or bound: exact for doubles (repr round-trips), INFINITY for infinities."""
    if kind != "Real":
        return str(int(value)) + ("LL" if abs(int(value)) > 2**31 - 1 else "")
    value = float(value)
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    if math.isnan(value):
        raise HeaderError("a NaN start value or bound")
    text = repr(value)
    return text if any(c in text for c in ".en") else text + ".0"


def c_string(text: str) -> str:
    """A C string literal (printable ASCII kept, the rest escaped in octal)."""
    out = []
    for ch in str(text):
        if ch in '"\\':
            out.append("\\" + ch)
        elif " " <= ch <= "~":
            out.append(ch)
        else:
            out.extend(f"\\{b:03o}" for b in ch.encode())
    return '"' + "".join(out) + '"'


def _comment(text: str) -> str:
    return text.replace("*/", "* /").replace("\n", " ")


def _check_name(name: str) -> str:
    if not name.isidentifier() or not name.isascii():
        raise HeaderError(f"variable {name!r}: not a C identifier")
    return name


def _member(name, members):
    first = members[0]
    if first.kind == "String":
        return f"const char *{name}"
    kind = _kind(first)
    if kind not in _C_TYPES:
        raise HeaderError(f"variable {first.name}: kind {first.kind!r} has no C type")
    return f"{_C_TYPES[kind]} {name}" + (f"[{len(members)}]" if first.array else "")


def _start(name, members) -> str:
    first = members[0]
    if first.kind == "String":
        return f".{name} = {c_string(first.start)}"
    kind = "Real" if first.kind == "Real" else "Integer"
    if first.array:
        return f".{name} = {{{', '.join(c_number(v.start, kind) for v in members)}}}"
    return f".{name} = {c_number(first.start, kind)}"


def _bounds(var) -> str:
    """has_min, min, has_max, max, the items' values (a static array, or NULL), their number, their text."""
    has_min, has_max = var.min is not None, var.max is not None
    low = c_number(var.min, "Real") if has_min else "0.0"
    high = c_number(var.max, "Real") if has_max else "0.0"
    items = getattr(var, "items", ())
    values = f"ITEMS_{var.array[0] if var.array else var.name}" if items else "NULL"
    text = c_string(", ".join(f"{v} ({n})" for v, n, _ in items)) if items else "NULL"
    return f"{int(has_min)}, {low}, {int(has_max)}, {high}, {values}, {len(items)}, {text}"


def _items(shape) -> list:
    """The static arrays of the enumerations' item values (the table's ITEMS_<name>)."""
    out = []
    for name, members, _ in shape:
        items = getattr(members[0], "items", ())
        if items:
            out.append(f"static const int32_t ITEMS_{name}[] = {{{', '.join(str(v) for v, _, _ in items)}}};")
    return out


def network_size(spec) -> str:
    """The text of ``network_size.h``: the capacities of the C network core follow from the FMU's own N."""
    n = spec.n_vehicles if spec.n_vehicles is not None else 1
    return (f"/* Generated by auvsync build --impl c for {spec.model_identifier}; do not edit. */\n"
            "#ifndef AUVSYNC_NETWORK_SIZE_H\n#define AUVSYNC_NETWORK_SIZE_H\n"
            f"#define NETWORK_MAX_N {n}\n#endif\n")


def generate(spec, variables, description: bytes, fmu_token: str) -> str:
    """The text of ``variables.h`` for ``spec`` (its FMI version) from its declarations and finished description."""
    from auvsync_fmu_support.declare import layout

    shape = layout(variables)
    by_name = {v.name: v for v in variables}
    where = {}  # FMI 2 name -> (member, element index or None)
    for name, members, _ in shape:
        _check_name(name)
        for i, var in enumerate(members):
            where[var.name] = (name, i if var.array else None)
    lines = [
        f"/* Generated by auvsync build --impl c from the declarations of {spec.model_identifier} "
        f"(src/{spec.package}); do not edit. */",
        "#ifndef AUVSYNC_VARIABLES_H",
        "#define AUVSYNC_VARIABLES_H",
        "",
        "#include <math.h>",
        "#include <stddef.h>",
        "#include <stdint.h>",
        "",
        f"#define MODEL_FMI_VERSION {spec.fmi}",
        f"#define MODEL_IDENTIFIER_STRING {c_string(spec.model_identifier)}",
        f"#define MODEL_TOKEN {c_string(fmu_token)}",
    ]
    if spec.n_vehicles is not None:
        lines.append(f"#define MODEL_N_VEHICLES {spec.n_vehicles}")
    lines += [f"#define MODEL_LEN_{name} {len(members)}" for name, members, _ in shape if members[0].array]
    lines += ["", "typedef struct {"]
    for name, members, text in shape:
        first = members[0]
        lines.append(f"    {_member(name, members)};  /* {first.causality} [{first.unit}] {_comment(text)} */")
    lines += ["} ModelVariables;", ""]
    rows = []
    for name, vr, _tag, causality in variables_of(description):
        _check_name(name)
        lines.append(f"#define VR_{name} {vr}u")
        if causality == "independent":
            rows.append(f'    {{"{name}", {vr}u, MODEL_TIME, MODEL_INDEPENDENT, 0, 1, 0, 0.0, 0, 0.0, NULL, 0, NULL}},')
            continue
        member, index = where[name] if name in where else (name, None)
        members = next(m for n, m, _ in shape if n == member)
        first = members[0]
        count = len(members) if (first.array and index is None) else 1
        offset = f"offsetof(ModelVariables, {member}" + (f"[{index}]" if index is not None else "") + ")"
        kind = _kind(by_name[name] if name in by_name else first)
        rows.append(f'    {{"{name}", {vr}u, {_TABLE_TYPES[kind]}, {_CAUSALITIES[causality]}, {offset}, {count}, '
                    f"{_bounds(first)}}},")
    lines += ["", "#ifdef MODEL_VARIABLE_TABLE", "static const ModelVariables MODEL_STARTS = {"]
    lines += [f"    {_start(name, members)}," for name, members, _ in shape]
    lines += ["};", "", *_items(shape), "static const ModelVariableInfo MODEL_VARIABLES[] = {", *rows, "};",
              "#define MODEL_N_VARIABLES (sizeof MODEL_VARIABLES / sizeof MODEL_VARIABLES[0])",
              "#endif", "", "#endif", ""]
    return "\n".join(lines)
