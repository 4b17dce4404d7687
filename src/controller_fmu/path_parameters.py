"""The path as typed FMU parameters (no code in strings), both ways.

``path_type`` selects the geometry (0 line, 1 circle, 2 polynomial); the
parameters of the other types are ignored.  ``path_offset`` shifts any of them
laterally (positive to the left of the direction of travel).  The polynomial
has the paper's five coefficients per axis, a_1 ... a_5 and b_1 ... b_5
(x = sum a_i lambda^(i-1)).
"""

from __future__ import annotations

from auvsync_core.paths import Circle, Line, Offset, Polynomial

PATH_TYPES = {"line": 0, "circle": 1, "polynomial": 2}
N_POLY = 5


def path_from_parameters(values: dict):
    """Build the path object from a dict of the controller's path parameters."""
    kind = int(values["path_type"])
    if kind == PATH_TYPES["line"]:
        base = Line(values["line_x0"], values["line_y0"], values["line_chi"])
    elif kind == PATH_TYPES["circle"]:
        base = Circle(values["circle_x_c"], values["circle_y_c"], values["circle_R"], int(values["circle_direction"]), values["circle_theta0"])
    elif kind == PATH_TYPES["polynomial"]:
        base = Polynomial(
            tuple(values[f"poly_a{i}"] for i in range(1, N_POLY + 1)),
            tuple(values[f"poly_b{i}"] for i in range(1, N_POLY + 1)),
        )
    else:
        raise ValueError(f"path_type must be one of {sorted(PATH_TYPES.values())} ({PATH_TYPES}), got {kind!r}")
    offset = values.get("path_offset", 0.0)
    return Offset(base, offset) if offset != 0.0 else base


def parameters_from_path(path) -> dict:
    """The controller's path parameters for a path object (inverse of :func:`path_from_parameters`)."""
    values = {"path_offset": 0.0}
    if isinstance(path, Offset):
        values["path_offset"] = float(path.d)
        path = path.base
    if isinstance(path, Line):
        values.update(path_type=PATH_TYPES["line"], line_x0=path.x0, line_y0=path.y0, line_chi=path.chi)
    elif isinstance(path, Circle):
        values.update(
            path_type=PATH_TYPES["circle"],
            circle_x_c=path.x_c,
            circle_y_c=path.y_c,
            circle_R=path.R,
            circle_direction=path.direction,
            circle_theta0=path.theta0,
        )
    elif isinstance(path, Polynomial):
        if len(path.a) > N_POLY or len(path.b) > N_POLY:
            raise ValueError(f"the controller FMU takes at most {N_POLY} polynomial coefficients per axis")
        a = list(path.a) + [0.0] * (N_POLY - len(path.a))
        b = list(path.b) + [0.0] * (N_POLY - len(path.b))
        values["path_type"] = PATH_TYPES["polynomial"]
        values.update({f"poly_a{i + 1}": float(v) for i, v in enumerate(a)})
        values.update({f"poly_b{i + 1}": float(v) for i, v in enumerate(b)})
    else:
        raise ValueError(f"the controller FMU cannot represent a path of type {type(path).__name__}")
    return values
