"""Scenario tables of the survey paths (waypoints, lawnmower, spline, lissajous).

Read by :func:`orchestrator.scenario._path` for ``[vehicles.path]`` tables whose
``type`` is one of :data:`SURVEY_PATHS`; the geometry is
:mod:`auvsync_core.survey_paths`.  Points are TOML arrays of ``[x, y]`` pairs
in metres.  Errors name the field (``vehicles[0].path.points[3]``,
``vehicles[0].path.turn_radius``, ``vehicles[0].path.lanes``).
"""

from __future__ import annotations

from auvsync_core.survey_paths import Lissajous, Spline, Waypoints, lawnmower

SURVEY_PATHS = ("waypoints", "lawnmower", "spline", "lissajous")


def _error(where: str, field: str, message: str):
    from .tables import ScenarioError

    return ScenarioError(f"{where}.{field}: {message}")


def _points(t, minimum: int, kind: str) -> tuple:
    raw = t.raw("points")
    if not isinstance(raw, list):
        raise _error(t.where, "points", f"must be a list of [x, y] pairs, got {raw!r}")
    points = []
    for i, p in enumerate(raw):
        if not isinstance(p, list) or len(p) != 2 or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in p):
            raise _error(t.where, f"points[{i}]", f"must be an [x, y] pair of numbers, got {p!r}")
        points.append((float(p[0]), float(p[1])))
    if len(points) < minimum:
        raise _error(t.where, "points", f"a {kind} path needs at least {minimum} points, got {len(points)}")
    return tuple(points)


def _field_of(message: str, fields) -> str | None:
    """The scenario field a ValueError of the geometry is about (its messages name their parameter)."""
    for name in fields:
        if f" {name} " in f" {message} " or f"{name}[" in message or f"{name} =" in message:
            return name
    return None


def survey_path(t, kind: str):
    """The base path of a survey-path table ``t`` (a ``scenario._Table``)."""
    try:
        if kind == "waypoints":
            points = _points(t, 2, kind)
            radius = t.number("turn_radius", positive=True)
            return Waypoints(points, radius)
        if kind == "spline":
            return Spline(_points(t, 3, kind))
        if kind == "lawnmower":
            lanes = t.integer("lanes")
            if lanes < 1:
                raise _error(t.where, "lanes", f"must be >= 1, got {lanes}")
            return lawnmower(
                t.number("x0", 0.0), t.number("y0", 0.0), t.number("heading", 0.0), lanes,
                t.number("lane_spacing", positive=True), t.number("lane_length", positive=True),
                t.number("turn_radius", positive=True), t.integer("side", 1, choices=(1, -1)),
            )
        for name in ("a", "b"):
            if t.has(name):
                t.integer(name)
        return Lissajous(
            t.number("x_c", 0.0), t.number("y_c", 0.0), t.number("A", positive=True), t.number("B", positive=True),
            t.integer("a", 1), t.integer("b", 2), t.number("phase", 0.0),
        )
    except ValueError as err:
        from .tables import ScenarioError

        if isinstance(err, ScenarioError):
            raise
        message = str(err).split(": ", 1)[-1]
        field = _field_of(message, ("turn_radius", "lane_spacing", "lane_length", "lanes", "points", "a", "b", "A", "B"))
        if field is None:
            raise ScenarioError(f"{t.where}: {message}") from None
        if message.startswith(f"{field} must"):  # "a must be ..." -> "path.a: must be ..."
            message = message[len(field) + 1:]
        raise _error(t.where, field, message) from None
