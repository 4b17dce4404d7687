"""``[vehicles.path]``: one model per path ``type`` (a union on ``type``).

The geometry is :mod:`auvsync_core.paths` and :mod:`auvsync_core.survey_paths`;
every type takes ``offset`` (m, to the left).
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import Field, PlainValidator, WithJsonSchema

from .base import Msg, Sign, Table, fail, number, numbers

_OFFSET = "lateral offset of the path [m], positive to the left (parallel paths of a formation)"


class _Path(Table):
    offset: float = number(_OFFSET, 0.0)


class LinePath(_Path):
    """A straight line through (x0, y0) with direction chi; lambda is arc length [m]."""

    TAG: ClassVar[str] = "line"
    type: Literal["line"] = Field(description="path type: a straight line")
    x0: float = number("x of a point of the line (lambda = 0) [m]", 0.0)
    y0: float = number("y of a point of the line (lambda = 0) [m]", 0.0)
    chi: float = number("direction of the line from the x axis, counter-clockwise [rad]", 0.0)


class CirclePath(_Path):
    """A circle about (x_c, y_c) of radius R; lambda is arc length [m]."""

    TAG: ClassVar[str] = "circle"
    type: Literal["circle"] = Field(description="path type: a circle")
    R: float = number("radius [m], > 0", gt=0)
    x_c: float = number("x of the centre [m]", 0.0)
    y_c: float = number("y of the centre [m]", 0.0)
    direction: Sign = Field(1, description="sense of travel: +1 counter-clockwise, -1 clockwise")
    theta0: float = number("polar angle about the centre of the point at lambda = 0 [rad]", 0.0)


_COEFFICIENTS = Msg(rules={"length": "a and b take at most 5 coefficients each (the controller FMU's polynomial)"}, parent=True)


class PolynomialPath(_Path):
    """The paper's polynomial path x = sum a_k lambda^k, y = sum b_k lambda^k."""

    TAG: ClassVar[str] = "polynomial"
    type: Literal["polynomial"] = Field(description="path type: a polynomial in lambda")
    a: Annotated[numbers(), Field(max_length=5), _COEFFICIENTS] = Field(
        description="coefficients of x(lambda) [m, m, m, ...: a_k in m per unit lambda^k], constant term first, at most 5")
    b: Annotated[numbers(), Field(max_length=5), _COEFFICIENTS] = Field(
        description="coefficients of y(lambda) [m per unit lambda^k], constant term first, at most 5")


def _points(minimum: int, kind: str):
    """The validator of a ``points`` list: [x, y] pairs of numbers, at least ``minimum``."""

    def check(raw: Any) -> tuple:
        if not isinstance(raw, list):
            raise fail(f"must be a list of [x, y] pairs, got {raw!r}")
        points = []
        for i, p in enumerate(raw):
            if not isinstance(p, list) or len(p) != 2 or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in p):
                raise fail(f"must be an [x, y] pair of numbers, got {p!r}", at=i)
            points.append((float(p[0]), float(p[1])))
        if len(points) < minimum:
            raise fail(f"a {kind} path needs at least {minimum} points, got {len(points)}")
        return tuple(points)

    schema = {"type": "array", "minItems": minimum,
              "items": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}}
    return Annotated[Any, PlainValidator(check), WithJsonSchema(schema)]


_TURN = "radius of the arcs that join the legs [m], > 0"


class WaypointsPath(_Path):
    """Straight legs joined by arcs of turn_radius; lambda is arc length [m]."""

    TAG: ClassVar[str] = "waypoints"
    type: Literal["waypoints"] = Field(description="path type: waypoints joined by arcs")
    points: _points(2, "waypoints") = Field(description="the waypoints, [x, y] pairs [m], at least 2")
    turn_radius: float = number(_TURN + "; every leg must hold its arcs", gt=0)


class LawnmowerPath(_Path):
    """A waypoint path sweeping an area lane by lane."""

    TAG: ClassVar[str] = "lawnmower"
    type: Literal["lawnmower"] = Field(description="path type: a lawnmower survey pattern")
    lanes: Annotated[int, Field(ge=1), Msg(rules={"range": "must be >= 1, got {value}"})] = Field(
        description="number of lanes, >= 1")
    x0: float = number("x of the start of the first lane [m]", 0.0)
    y0: float = number("y of the start of the first lane [m]", 0.0)
    heading: float = number("direction of the first lane from the x axis [rad]", 0.0)
    lane_spacing: float = number("distance between neighbouring lanes [m], >= 2 turn_radius", gt=0)
    lane_length: float = number("length of a lane [m], >= 2 turn_radius", gt=0)
    turn_radius: float = number(_TURN + " (each U-turn is two quarter arcs and a cross leg)", gt=0)
    side: Sign = Field(1, description="where the next lane lies: +1 to the left, -1 to the right")


class SplinePath(_Path):
    """A natural quintic spline through the points (C^4), chord-length lambda [m]."""

    TAG: ClassVar[str] = "spline"
    type: Literal["spline"] = Field(description="path type: a quintic spline through points")
    points: _points(3, "spline") = Field(description="the points, [x, y] pairs [m], at least 3, no repeats")


_CLOSED = Msg(why=" (a closed figure)")


class LissajousPath(_Path):
    """x = x_c + A sin(a lambda + phase), y = y_c + B sin(b lambda); lambda [rad]."""

    TAG: ClassVar[str] = "lissajous"
    type: Literal["lissajous"] = Field(description="path type: a Lissajous figure")
    a: Annotated[int, Field(ge=1), _CLOSED] = Field(1, description="frequency of x per unit lambda [1/rad], an integer >= 1")
    b: Annotated[int, Field(ge=1), _CLOSED] = Field(2, description="frequency of y per unit lambda [1/rad], an integer >= 1")
    x_c: float = number("x of the centre [m]", 0.0)
    y_c: float = number("y of the centre [m]", 0.0)
    A: float = number("amplitude in x [m], > 0", gt=0)
    B: float = number("amplitude in y [m], > 0", gt=0)
    phase: float = number("phase of x [rad]", 0.0)


PATHS = (LinePath, CirclePath, PolynomialPath, WaypointsPath, LawnmowerPath, SplinePath, LissajousPath)
PathTable = Annotated[Union[PATHS], Field(discriminator="type")]  # noqa: UP007 (a tuple of classes)
