"""Obstacle shapes of a scenario: discs, rotated rectangles and convex polygons.

All three are frozen dataclasses with the same small protocol:

* ``shape``: "disc", "rectangle" or "polygon" (the scenario file's ``shape`` key);
* ``centre``: a representative point (the disc's centre, the rectangle's centre, the polygon's
  vertex mean), where figures put the obstacle's label;
* ``bounds()``: the axis-aligned box (x0, x1, y0, y1) holding the shape;
* ``to_dict()``: the ``[[obstacles]]`` table that ``scenario_parser`` reads back.

A disc is ``Obstacle(x, y, r)`` as before (its table has no ``shape`` key, so files and run folders
written before shapes existed load and fingerprint unchanged).  Rectangles and polygons also give
``vertices``: the corners of the convex polygon that the penalty and the exact clearance use.

The FMU's penalty (eq. 31) tests a disc's centre point, and an extended shape's whole polygon,
against each checked link's ellipse (docs/OBSTACLES.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

Point = tuple[float, float]

CONVEX_TOLERANCE = 1e-9
"""The smallest turn at a polygon vertex, |sin| of the angle between its edges: a smaller one is a
vertex on a straight edge (or a spike), which the shape does not need and the checks refuse."""


@dataclass(frozen=True)
class Obstacle:
    """A circular obstacle of radius r centred at (x, y)."""

    x: float
    y: float
    r: float
    shape: ClassVar[str] = "disc"

    @property
    def centre(self) -> Point:
        return (self.x, self.y)

    def bounds(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of the disc."""
        return (self.x - self.r, self.x + self.r, self.y - self.r, self.y + self.r)

    def to_dict(self) -> dict[str, Any]:
        return {"x": self.x, "y": self.y, "r": self.r}


@dataclass(frozen=True)
class RectangleObstacle:
    """A rectangle centred at (x, y): ``width`` along its own X axis, which is rotated by ``angle``
    (rad, counter-clockwise from the global X), ``height`` across it."""

    x: float
    y: float
    width: float
    height: float
    angle: float = 0.0
    shape: ClassVar[str] = "rectangle"

    @property
    def centre(self) -> Point:
        return (self.x, self.y)

    @property
    def vertices(self) -> tuple[Point, ...]:
        """The 4 corners, counter-clockwise, the first edge running along ``angle``."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        hw, hh = self.width / 2, self.height / 2
        return tuple((self.x + c * u - s * v, self.y + s * u + c * v)
                     for u, v in ((-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)))

    def bounds(self) -> tuple[float, float, float, float]:
        return _bounds(self.vertices)

    def to_dict(self) -> dict[str, Any]:
        return {"shape": "rectangle", "x": self.x, "y": self.y, "width": self.width, "height": self.height,
                "angle": self.angle}


@dataclass(frozen=True)
class PolygonObstacle:
    """A convex polygon given by its vertices in order (either orientation)."""

    vertices: tuple[Point, ...]
    shape: ClassVar[str] = "polygon"

    @property
    def centre(self) -> Point:
        n = len(self.vertices)
        return (sum(v[0] for v in self.vertices) / n, sum(v[1] for v in self.vertices) / n)

    def bounds(self) -> tuple[float, float, float, float]:
        return _bounds(self.vertices)

    def to_dict(self) -> dict[str, Any]:
        return {"shape": "polygon", "vertices": [list(v) for v in self.vertices]}


AnyObstacle = Obstacle | RectangleObstacle | PolygonObstacle
"""Any obstacle of a scenario (``Scenario.obstacles`` holds these)."""

SHAPES = ("disc", "rectangle", "polygon")


def _bounds(vertices: tuple[Point, ...]) -> tuple[float, float, float, float]:
    xs, ys = [v[0] for v in vertices], [v[1] for v in vertices]
    return (min(xs), max(xs), min(ys), max(ys))


def polygon_of(obstacle: AnyObstacle) -> tuple[Point, ...] | None:
    """The vertices of an extended obstacle's polygon, None for a disc."""
    return None if isinstance(obstacle, Obstacle) else obstacle.vertices


def convexity_problem(vertices: tuple[Point, ...]) -> str | None:
    """Why ``vertices`` (in order, either orientation) are not a strictly convex, simple polygon,
    or None if they are.  Every turn must go the same way by more than CONVEX_TOLERANCE (no
    repeated vertex, none on a straight edge) and the turns must add up to one full turn (a
    star whose edges cross turns twice)."""
    n = len(vertices)
    if n < 3:
        return f"has {n} vertices: a polygon needs at least 3"
    sign, total = 0, 0.0
    for k in range(n):
        (ax, ay), (bx, by), (cx, cy) = vertices[k - 1], vertices[k], vertices[(k + 1) % n]
        ex, ey, fx, fy = bx - ax, by - ay, cx - bx, cy - by
        le, lf = math.hypot(ex, ey), math.hypot(fx, fy)
        if le == 0.0 or lf == 0.0:
            first, second = ((k - 1) % n, k) if le == 0.0 else (k, (k + 1) % n)
            return f"vertices {first} and {second} are the same point: give each corner once"
        cross = ex * fy - ey * fx
        if abs(cross) <= CONVEX_TOLERANCE * le * lf:
            return (f"vertex {k} lies on the straight line through its neighbours (or turns back): "
                    "leave it out, or move it off the line")
        turn = 1 if cross > 0 else -1
        if sign and turn != sign:
            return (f"is not convex: the polygon turns the other way at vertex {k} (list the corners of a "
                    "convex shape in order; split a concave one into convex pieces)")
        sign = turn
        total += math.atan2(cross, ex * fx + ey * fy)
    if abs(abs(total) - 2 * math.pi) > 1e-6:
        return (f"winds {abs(total) / (2 * math.pi):.0f} times round: its edges cross (list the corners "
                "in order round the shape)")
    return None
