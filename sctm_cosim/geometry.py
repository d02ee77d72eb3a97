"""Link ellipses (eq. 28-29), link rectangles and exact link-to-obstacle clearance.

The ellipses are what the paper's penalty (eq. 30-31) uses (the FMU evaluates it; eq. 29's conic
in numpy is the tests' reference, tests/numpy_fitness.py); the rectangles are the links'
actual shapes and give the exact clearance check against each obstacle's disc or convex polygon
(a rectangle obstacle is its 4-corner polygon).  The placement of each link follows the
convention documented in ``sctm_cosim.scenario``:

* ``x_carriage``: centre (x, 0), angle 0;
* ``y_carriage``: centre (x, y), angle 0;
* ``arm``: centre (x + L/2 cos theta, y + L/2 sin theta), angle theta (L = arm length).

All functions take a single state or an array of states (last axis = state vector; only the
first three entries x, y, theta are used) and broadcast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from .obstacles import AnyObstacle, Obstacle, polygon_of
from .scenario import Scenario

class LinkEllipse(NamedTuple):
    """A link's ellipse: centre, angle (rad, CCW from X) and semi-axes a (along), b (across)."""

    xc: np.ndarray
    yc: np.ndarray
    angle: np.ndarray
    a: float
    b: float


class LinkRectangle(NamedTuple):
    """A link's rectangle: centre, angle and half-sides (half_l along, half_w across)."""

    xc: np.ndarray
    yc: np.ndarray
    angle: np.ndarray
    half_l: float
    half_w: float


def _pose(q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a state (or array of states) into x, y, theta arrays."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1] < 3:
        raise ValueError(f"state must have at least 3 entries (x, y, theta), got shape {q.shape}")
    return q[..., 0], q[..., 1], q[..., 2]


def _placements(q: npt.ArrayLike, scenario: Scenario) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Centre and angle of each link for the state(s) q, per the module's convention."""
    x, y, theta = _pose(q)
    zero = np.zeros_like(x)
    half_arm = scenario.link("arm").a_hat
    return {
        "x_carriage": (x, zero, zero),
        "y_carriage": (x, y, zero.copy()),
        "arm": (x + half_arm * np.cos(theta), y + half_arm * np.sin(theta), theta),
    }


def link_ellipses(q: npt.ArrayLike, scenario: Scenario) -> dict[str, LinkEllipse]:
    """Each link's inflated ellipse (semi-axes with the scenario's margin d), keyed by link name."""
    places = _placements(q, scenario)
    out = {}
    for link in scenario.links:
        a, b = link.semi_axes(scenario.penalty.margin)
        out[link.name] = LinkEllipse(*places[link.name], a, b)
    return out


def link_rectangles(q: npt.ArrayLike, scenario: Scenario) -> dict[str, LinkRectangle]:
    """Each link's actual rectangle, keyed by link name."""
    places = _placements(q, scenario)
    return {link.name: LinkRectangle(*places[link.name], link.a_hat, link.b_hat) for link in scenario.links}


def rectangle_disc_distance(centre: npt.ArrayLike, angle: npt.ArrayLike, half_l: float, half_w: float,
                            disc_xy: npt.ArrayLike, r: npt.ArrayLike) -> np.ndarray:
    """Signed distance between a rotated rectangle and a disc: > 0 gap, 0 touching, < 0 overlap.

    A negative value is minus the penetration depth (the shortest move that separates them).
    ``centre`` and ``disc_xy`` have a last axis of length 2; everything broadcasts.
    """
    centre = np.asarray(centre, dtype=float)
    disc_xy = np.asarray(disc_xy, dtype=float)
    angle = np.asarray(angle, dtype=float)
    dx = disc_xy[..., 0] - centre[..., 0]
    dy = disc_xy[..., 1] - centre[..., 1]
    c, s = np.cos(angle), np.sin(angle)
    # disc centre in the rectangle's frame, folded into the first quadrant
    u = np.abs(c * dx + s * dy) - half_l
    v = np.abs(-s * dx + c * dy) - half_w
    outside = np.hypot(np.maximum(u, 0.0), np.maximum(v, 0.0))
    inside = np.minimum(np.maximum(u, v), 0.0)
    distance: np.ndarray = outside + inside - np.asarray(r, dtype=float)
    return distance


def rectangle_corners_array(centre: npt.ArrayLike, angle: npt.ArrayLike, half_l: float, half_w: float) -> np.ndarray:
    """The corners (..., 4, 2) of rotated rectangles, counter-clockwise; ``centre`` has a last axis of 2."""
    centre = np.asarray(centre, dtype=float)
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    u = np.array([-half_l, half_l, half_l, -half_l])
    v = np.array([-half_w, -half_w, half_w, half_w])
    return np.stack([centre[..., 0, None] + c * u - s * v, centre[..., 1, None] + s * u + c * v], axis=-1)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments a-b (last axis 2, everything broadcasts)."""
    ab, ap = b - a, p - a
    t = np.clip(np.sum(ap * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
    gap: np.ndarray = np.linalg.norm(ap - t[..., None] * ab, axis=-1)
    return gap


def convex_polygon_distance(p: npt.ArrayLike, q: npt.ArrayLike) -> np.ndarray:
    """Signed distance between convex polygons p (..., n, 2) and q (..., m, 2), vertices in order
    (either orientation): > 0 gap, 0 touching, < 0 overlap, minus the penetration depth.

    Apart, the nearest points are a vertex of one and an edge of the other.  Overlapping, the
    shortest move that separates them is along an edge normal of one of them (separating axes),
    by the least overlap of their projections on those normals."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    batch = np.broadcast_shapes(p.shape[:-2], q.shape[:-2])
    p, q = np.broadcast_to(p, batch + p.shape[-2:]), np.broadcast_to(q, batch + q.shape[-2:])
    gap = np.minimum(
        _point_segment_distance(q[..., None, :, :], p[..., :, None, :], np.roll(p, -1, axis=-2)[..., :, None, :]).min(
            axis=(-1, -2)),
        _point_segment_distance(p[..., None, :, :], q[..., :, None, :], np.roll(q, -1, axis=-2)[..., :, None, :]).min(
            axis=(-1, -2)))
    edges = np.concatenate([np.roll(p, -1, axis=-2) - p, np.roll(q, -1, axis=-2) - q], axis=-2)
    normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    normals = normals / np.linalg.norm(normals, axis=-1, keepdims=True)               # (..., n + m, 2)
    on_p = np.einsum("...ad,...vd->...av", normals, p)
    on_q = np.einsum("...ad,...vd->...av", normals, q)
    overlap = np.minimum(on_p.max(-1) - on_q.min(-1), on_q.max(-1) - on_p.min(-1)).min(-1)
    distance: np.ndarray = np.where(overlap > 0.0, -overlap, gap)
    return distance


def nearest_points(p: npt.ArrayLike, q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """For two apart convex polygons (n, 2) and (m, 2): the nearest point of each (a vertex of one and
    the foot of its perpendicular on an edge of the other); touching or overlapping, such a pair at
    the least vertex-edge distance."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    best: tuple[float, np.ndarray, np.ndarray] = (math.inf, p[0], q[0])
    for first, second, swap in ((p, q, False), (q, p, True)):
        for vertex in first:
            for a, b in zip(second, np.roll(second, -1, axis=0)):
                ab = b - a
                foot = a + float(np.clip(np.dot(vertex - a, ab) / np.dot(ab, ab), 0.0, 1.0)) * ab
                gap = float(np.hypot(*(vertex - foot)))
                if gap < best[0]:
                    best = (gap, foot, vertex) if swap else (gap, vertex, foot)
    return best[1], best[2]


def obstacle_distance(rect: LinkRectangle, obstacle: AnyObstacle) -> np.ndarray:
    """Signed distance (see ``rectangle_disc_distance``) of a link's rectangle(s) to one obstacle."""
    centre = np.stack([np.asarray(rect.xc, dtype=float), np.asarray(rect.yc, dtype=float)], axis=-1)
    vertices = polygon_of(obstacle)
    if vertices is None:
        assert isinstance(obstacle, Obstacle)
        return rectangle_disc_distance(centre, rect.angle, rect.half_l, rect.half_w, obstacle.centre, obstacle.r)
    corners = rectangle_corners_array(centre, rect.angle, rect.half_l, rect.half_w)
    return convex_polygon_distance(corners, np.array(vertices, dtype=float))


@dataclass(frozen=True)
class LinkClearance:
    """Smallest clearance of one link to any obstacle, when it happens and to which obstacle."""

    min_clearance: float
    time: float | None
    obstacle: int | None


@dataclass(frozen=True)
class Clearance:
    """Exact clearance of a trajectory: headline over CHECKED links, plus every link in per_link."""

    min_clearance: float
    time: float | None
    link: str | None
    obstacle: int | None
    collision_free: bool
    per_link: dict[str, LinkClearance]


def clearance(times: npt.ArrayLike, states: npt.ArrayLike, scenario: Scenario) -> Clearance:
    """Minimum distance between each link's rectangle and each obstacle (any shape) over the trajectory.

    ``times`` is (N,), ``states`` (N, >=3).  The headline fields cover the checked links only;
    ``collision_free`` is True when that minimum is > 0 (inf with no obstacles or checked links).
    """
    times = np.asarray(times, dtype=float).reshape(-1)
    states = np.atleast_2d(np.asarray(states, dtype=float))
    if states.shape[0] != times.shape[0]:
        raise ValueError(f"times has {times.shape[0]} entries but states has {states.shape[0]} rows")
    rects = link_rectangles(states, scenario)
    per_link: dict[str, LinkClearance] = {}
    for name, rect in rects.items():
        best = LinkClearance(math.inf, None, None)
        if scenario.obstacles and times.size:
            dist = np.stack([obstacle_distance(rect, o) for o in scenario.obstacles], axis=-1)   # (N, M)
            k, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
            best = LinkClearance(float(dist[k, j]), float(times[k]), int(j))
        per_link[name] = best
    checked = [link.name for link in scenario.links if link.checked]
    worst = min(checked, key=lambda n: per_link[n].min_clearance, default=None)
    if worst is None or per_link[worst].obstacle is None:
        return Clearance(math.inf, None, None, None, True, per_link)
    head = per_link[worst]
    return Clearance(head.min_clearance, head.time, worst, head.obstacle, head.min_clearance > 0, per_link)
