"""The path as typed FMU parameters (no code in strings), both ways.

``path_type`` selects the geometry (0 line, 1 circle, 2 polynomial,
3 waypoints, 4 spline, 5 lissajous); the parameters of the other types are
ignored.  ``path_offset`` shifts any of them laterally (positive to the left
of the direction of travel).  The polynomial has the paper's five
coefficients per axis, a_1 ... a_5 and b_1 ... b_5
(x = sum a_i lambda^(i-1)).

Waypoints and splines take their points as one String parameter,
``path_points``, holding ``"x0 y0; x1 y1; ..."`` (numbers only, read with
``float``; :func:`auvsync_core.survey_paths.points_to_text` writes them with
``repr`` so the round trip is exact), so any FMI tool can set a path of any
length.  A lawnmower reaches the FMU as the waypoint path it generates.
"""

from __future__ import annotations

from auvsync_core.paths import Circle, Line, Offset, Polynomial
from auvsync_core.survey_paths import Lissajous, Spline, Waypoints, points_from_text, points_to_text

PATH_TYPES = {"line": 0, "circle": 1, "polynomial": 2, "waypoints": 3, "spline": 4, "lissajous": 5}
N_POLY = 5
LISSAJOUS = ("x_c", "y_c", "A", "B", "a", "b", "phase")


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
    elif kind == PATH_TYPES["waypoints"]:
        base = Waypoints(points_from_text(values["path_points"]), values["path_turn_radius"])
    elif kind == PATH_TYPES["spline"]:
        base = Spline(points_from_text(values["path_points"]))
    elif kind == PATH_TYPES["lissajous"]:
        base = Lissajous(*(int(values[f"liss_{k}"]) if k in ("a", "b") else values[f"liss_{k}"] for k in LISSAJOUS))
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
    elif isinstance(path, Waypoints):
        values.update(path_type=PATH_TYPES["waypoints"], path_points=points_to_text(path.points), path_turn_radius=float(path.turn_radius))
    elif isinstance(path, Spline):
        values.update(path_type=PATH_TYPES["spline"], path_points=points_to_text(path.points))
    elif isinstance(path, Lissajous):
        values["path_type"] = PATH_TYPES["lissajous"]
        values.update({f"liss_{k}": getattr(path, k) for k in LISSAJOUS})
    else:
        raise ValueError(f"the controller FMU cannot represent a path of type {type(path).__name__}")
    return values
