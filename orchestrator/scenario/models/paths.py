"""``[vehicles.path]``: one model per path ``type`` (a union on ``type``).

The geometry is :mod:`auvsync_core.paths` and :mod:`auvsync_core.survey_paths`;
every type takes ``offset`` (m, to the left).
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import Field, PlainValidator, WithJsonSchema

from .base import MAX_DISTANCE, MAX_FREQUENCY, MAX_LANES, MAX_POINTS, MAX_SPLINE_POINTS, Coordinate, Length, Msg, Sign, Table, fail, key, number, numbers, show

_OFFSET = "lateral offset of the path, positive to the left (parallel paths of a formation)"


class _Path(Table):
    offset: Coordinate = number(_OFFSET, 0.0, unit="m")


class LinePath(_Path):
    """A straight line through (x0, y0) with direction chi; lambda is arc length [m]."""

    TAG: ClassVar[str] = "line"
    type: Literal["line"] = key(description="path type: a straight line", unit="-")
    x0: Coordinate = number("x of a point of the line (lambda = 0)", 0.0, unit="m")
    y0: Coordinate = number("y of a point of the line (lambda = 0)", 0.0, unit="m")
    chi: float = number("direction of the line from the x axis, counter-clockwise", 0.0, unit="rad")


class CirclePath(_Path):
    """A circle about (x_c, y_c) of radius R; lambda is arc length [m]."""

    TAG: ClassVar[str] = "circle"
    type: Literal["circle"] = key(description="path type: a circle", unit="-")
    R: Length = number("radius, > 0", unit="m")
    x_c: Coordinate = number("x of the centre", 0.0, unit="m")
    y_c: Coordinate = number("y of the centre", 0.0, unit="m")
    direction: Sign = key(1, description="sense of travel: +1 counter-clockwise, -1 clockwise", unit="1")
    theta0: float = number("polar angle about the centre of the point at lambda = 0", 0.0, unit="rad")


_COEFFICIENTS = Msg(rules={"length": "a and b take at most 5 coefficients each (the controller FMU's polynomial)"}, parent=True)


#: a polynomial's coefficients, each within +-MAX_DISTANCE (the path's point at lambda = 1 m stays on the map)
_Coefficients = numbers(item=Coordinate)


class PolynomialPath(_Path):
    """The paper's polynomial path x = sum a_k lambda^k, y = sum b_k lambda^k."""

    TAG: ClassVar[str] = "polynomial"
    type: Literal["polynomial"] = key(description="path type: a polynomial in lambda", unit="-")
    a: Annotated[_Coefficients, Field(max_length=5), _COEFFICIENTS] = key(
        description="coefficients of x(lambda) (a_k in m per unit of lambda^k), constant term first, at most 5", unit="m")
    b: Annotated[_Coefficients, Field(max_length=5), _COEFFICIENTS] = key(
        description="coefficients of y(lambda) (b_k in m per unit of lambda^k), constant term first, at most 5", unit="m")


def _points(minimum: int, maximum: int, kind: str):
    """The validator of a ``points`` list: [x, y] pairs of numbers within +-MAX_DISTANCE, ``minimum`` to ``maximum`` of them."""

    def check(raw: Any) -> tuple:
        if not isinstance(raw, list):
            raise fail(f"must be a list of [x, y] pairs, got {show(raw)}")
        if len(raw) > maximum:
            raise fail(f"a {kind} path takes at most {maximum} points, got {len(raw)}")
        points = []
        for i, p in enumerate(raw):
            if not isinstance(p, list) or len(p) != 2 or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in p):
                raise fail(f"must be an [x, y] pair of numbers, got {show(p)}", at=i)
            for v in p:
                if not abs(v) <= MAX_DISTANCE:  # (an integer too large for a float compares too)
                    raise fail(f"must be within +-{MAX_DISTANCE:g} m (10,000 km), got {show(v)}", at=i)
            points.append((float(p[0]), float(p[1])))
        if len(points) < minimum:
            raise fail(f"a {kind} path needs at least {minimum} points, got {len(points)}")
        return tuple(points)

    schema = {"type": "array", "minItems": minimum, "maxItems": maximum,
              "items": {"type": "array", "items": {"type": "number", "minimum": -MAX_DISTANCE, "maximum": MAX_DISTANCE},
                        "minItems": 2, "maxItems": 2}}
    return Annotated[Any, PlainValidator(check), WithJsonSchema(schema)]


_TURN = "radius of the arcs that join the legs, > 0"


class WaypointsPath(_Path):
    """Straight legs joined by arcs of turn_radius; lambda is arc length [m]."""

    TAG: ClassVar[str] = "waypoints"
    type: Literal["waypoints"] = key(description="path type: waypoints joined by arcs", unit="-")
    points: _points(2, MAX_POINTS, "waypoints") = key(description=f"the waypoints, [x, y] pairs, 2 to {MAX_POINTS}", unit="m")
    turn_radius: Length = number(_TURN + "; every leg must hold its arcs", unit="m")


class LawnmowerPath(_Path):
    """A waypoint path sweeping an area lane by lane."""

    TAG: ClassVar[str] = "lawnmower"
    type: Literal["lawnmower"] = key(description="path type: a lawnmower survey pattern", unit="-")
    lanes: Annotated[int, Field(ge=1, le=MAX_LANES), Msg(rules={"greater_than_equal": "must be >= 1, got {value}",
                                                                    "less_than_equal": f"must be at most {MAX_LANES}, got {{shown}}"})] = key(
        description=f"number of lanes, 1 to {MAX_LANES}", unit="1")
    x0: Coordinate = number("x of the start of the first lane", 0.0, unit="m")
    y0: Coordinate = number("y of the start of the first lane", 0.0, unit="m")
    heading: float = number("direction of the first lane from the x axis", 0.0, unit="rad")
    lane_spacing: Length = number("distance between neighbouring lanes, >= 2 turn_radius", unit="m")
    lane_length: Length = number("length of a lane, >= 2 turn_radius", unit="m")
    turn_radius: Length = number(_TURN + " (each U-turn is two quarter arcs and a cross leg)", unit="m")
    side: Sign = key(1, description="where the next lane lies: +1 to the left, -1 to the right", unit="1")


class SplinePath(_Path):
    """A natural quintic spline through the points (C^4), chord-length lambda [m]."""

    TAG: ClassVar[str] = "spline"
    type: Literal["spline"] = key(description="path type: a quintic spline through points", unit="-")
    points: _points(3, MAX_SPLINE_POINTS, "spline") = key(description=f"the points, [x, y] pairs, 3 to {MAX_SPLINE_POINTS}, no repeats", unit="m")


_CLOSED = Msg(why=" (a closed figure; check samples 400 points per lobe)", span=f"in 1..{MAX_FREQUENCY}")


class LissajousPath(_Path):
    """x = x_c + A sin(a lambda + phase), y = y_c + B sin(b lambda); lambda [rad]."""

    TAG: ClassVar[str] = "lissajous"
    type: Literal["lissajous"] = key(description="path type: a Lissajous figure", unit="-")
    a: Annotated[int, Field(ge=1, le=MAX_FREQUENCY), _CLOSED] = key(
        1, description=f"frequency of x per unit lambda, an integer in 1..{MAX_FREQUENCY}", unit="1/rad")
    b: Annotated[int, Field(ge=1, le=MAX_FREQUENCY), _CLOSED] = key(
        2, description=f"frequency of y per unit lambda, an integer in 1..{MAX_FREQUENCY}", unit="1/rad")
    x_c: Coordinate = number("x of the centre", 0.0, unit="m")
    y_c: Coordinate = number("y of the centre", 0.0, unit="m")
    A: Length = number("amplitude in x, > 0", unit="m")
    B: Length = number("amplitude in y, > 0", unit="m")
    phase: float = number("phase of x", 0.0, unit="rad")


PATHS = (LinePath, CirclePath, PolynomialPath, WaypointsPath, LawnmowerPath, SplinePath, LissajousPath)
PathTable = Annotated[Union[PATHS], Field(discriminator="type")]  # noqa: UP007 (a tuple of classes)
