"""Obstacle shapes (rectangles, convex polygons) in scenario files, the exact clearance to them and
the numpy reference of their penalty, each against an independent computation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import tomllib
from matplotlib.path import Path as MplPath

from numpy_fitness import ellipse_coefficients, ellipse_value, penalty_counts, penalty_depths, polygon_min_level
from sctm_cosim.geometry import clearance, convex_polygon_distance, link_ellipses, link_rectangles, obstacle_distance
from sctm_cosim.obstacles import PolygonObstacle, RectangleObstacle, convexity_problem
from sctm_cosim.scenario import Obstacle, ScenarioError, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
SQUARE = [[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]]


def case1_dict() -> dict:
    return tomllib.loads((SCENARIOS / "case1.toml").read_text())


def with_obstacles(*obstacles: dict, source: str = "shapes.toml"):
    data = case1_dict()
    data["obstacles"] = list(obstacles)
    return parse_scenario(data, source)


# --------------------------------------------------------------------------- the file format


def test_every_shape_loads_and_round_trips_through_toml():
    s = with_obstacles({"x": 0.25, "y": 0.25, "r": 0.08},
                       {"shape": "disc", "x": -0.5, "y": 0.1, "r": 0.05},
                       {"shape": "rectangle", "x": 0.3, "y": -0.3, "width": 0.2, "height": 0.05, "angle": 0.3},
                       {"shape": "rectangle", "x": -0.3, "y": -0.3, "width": 0.1, "height": 0.4},
                       {"shape": "polygon", "vertices": [[0, 1], [1, 1], [0.5, 1.5]]},
                       {"shape": "polygon", "vertices": [[0, 2], [0.5, 2.5], [1, 2]]})   # clockwise
    assert s.obstacles == (Obstacle(0.25, 0.25, 0.08), Obstacle(-0.5, 0.1, 0.05),
                           RectangleObstacle(0.3, -0.3, 0.2, 0.05, 0.3), RectangleObstacle(-0.3, -0.3, 0.1, 0.4, 0.0),
                           PolygonObstacle(((0.0, 1.0), (1.0, 1.0), (0.5, 1.5))),
                           PolygonObstacle(((0.0, 2.0), (0.5, 2.5), (1.0, 2.0))))
    text = s.to_toml()
    assert parse_scenario(tomllib.loads(text)) == s
    assert s.with_overrides() == s
    # a disc is written as before shapes existed: old run folders and checkpoint fingerprints hold
    assert s.to_dict()["obstacles"][0] == s.to_dict()["obstacles"][1] | {"x": 0.25, "y": 0.25, "r": 0.08}
    assert "shape" not in s.to_dict()["obstacles"][1]
    assert "shape" not in load_scenario(SCENARIOS / "case1.toml").to_toml()


def test_a_rectangle_is_its_four_corners_counter_clockwise():
    r = RectangleObstacle(1.0, 2.0, 0.4, 0.2, math.pi / 2)
    np.testing.assert_allclose(r.vertices, [(1.1, 1.8), (1.1, 2.2), (0.9, 2.2), (0.9, 1.8)], atol=1e-15)
    assert r.bounds() == pytest.approx((0.9, 1.1, 1.8, 2.2))
    assert convexity_problem(r.vertices) is None


BAD = [
    ({"shape": "square", "x": 0, "y": 0, "r": 1}, "obstacles[1].shape = 'square'", "must be one of 'disc', 'rectangle'"),
    ({"shape": 3, "x": 0, "y": 0, "r": 1}, "obstacles[1].shape = 3", "or left out for a disc"),
    ({"shape": "disc", "x": 0, "y": 0, "r": 1, "width": 2}, "obstacles[1].width", "unknown key"),
    ({"shape": "rectangle", "x": 0, "y": 0, "height": 0.1}, "obstacles[1].width", "missing"),
    ({"shape": "rectangle", "x": 0, "y": 0, "width": 0.0, "height": 0.1}, "obstacles[1].width = 0.0", "must be > 0"),
    ({"shape": "rectangle", "x": 0, "y": 0, "width": 1, "height": -1}, "obstacles[1].height = -1", "must be > 0"),
    ({"shape": "rectangle", "x": 0, "y": 0, "width": 1, "height": 1, "angle": "45"}, "obstacles[1].angle = '45'",
     "must be a number"),
    ({"shape": "rectangle", "x": 0, "y": 0, "width": 1, "height": 1, "r": 1}, "obstacles[1].r", "unknown key"),
    ({"shape": "polygon"}, "obstacles[1].vertices", "missing (expected the corners of a convex polygon"),
    ({"shape": "polygon", "vertices": 4}, "obstacles[1].vertices = 4", "must be an array"),
    ({"shape": "polygon", "vertices": [[0, 0], [1, 0]]}, "obstacles[1].vertices = [[0, 0], [1, 0]]",
     "has 2 vertices, expected at least 3"),
    ({"shape": "polygon", "vertices": [[0, 0], [1, 0], [1]]}, "obstacles[1].vertices[2] = [1]", "a pair [x, y]"),
    ({"shape": "polygon", "vertices": [[0, 0], [1, 0], [1, "a"]]}, "obstacles[1].vertices[2][1] = 'a'",
     "must be a number"),
    ({"shape": "polygon", "vertices": [[0, 0], [1, 0], [1, 1], [0.8, 0.2]]}, "obstacles[1].vertices",
     "is not convex: the polygon turns the other way at vertex 3"),
    ({"shape": "polygon", "vertices": [[0, 0], [1, 0], [2, 0], [1, 1]]}, "obstacles[1].vertices",
     "vertex 1 lies on the straight line through its neighbours"),
    ({"shape": "polygon", "vertices": [[0, 0], [1, 0], [1, 0], [1, 1]]}, "obstacles[1].vertices",
     "vertices 1 and 2 are the same point: give each corner once"),
    ({"shape": "polygon", "vertices": [[math.cos(k * 4 * math.pi / 5), math.sin(k * 4 * math.pi / 5)]
                                       for k in range(5)]}, "obstacles[1].vertices", "winds 2 times round"),
    ({"shape": "polygon", "vertices": SQUARE, "x": 1}, "obstacles[1].x", "expected one of: shape, vertices"),
    ({"shape": "polygon", "vertices": [[0, 0], [1, 0], [2000, 1]]}, "obstacles[1].vertices[2][0] = 2000.0",
     "'vertex_x[3]' = 2000 is outside its range"),
    ({"shape": "rectangle", "x": 999.99, "y": 0, "width": 1, "height": 1}, "obstacles[1] (a corner of the rectangle)",
     "is outside its range"),
]


@pytest.mark.parametrize("bad, where, words", BAD, ids=[w for _, w, _ in BAD])
def test_a_bad_obstacle_is_refused_naming_the_file_the_field_and_the_fix(bad, where, words):
    with pytest.raises(ScenarioError) as info:
        with_obstacles({"x": 0.25, "y": 0.25, "r": 0.08}, bad)
    assert str(info.value).startswith(f"shapes.toml: {where}"), str(info.value)
    assert words in str(info.value)


def test_more_obstacles_or_vertices_than_the_fmu_has_are_refused():
    discs = [{"x": 0.1 * i, "y": 2.0, "r": 0.01} for i in range(33)]
    with pytest.raises(ScenarioError, match=r"^shapes.toml: obstacles: 33 obstacles; PPRSCTM.fmu takes at most 32"):
        with_obstacles(*discs)
    ring = [[math.cos(k * math.pi / 4), 3 + math.sin(k * math.pi / 4)] for k in range(8)]
    polygons = [{"shape": "polygon", "vertices": [[x + 3 * i, y] for x, y in ring]} for i in range(17)]   # 136
    with pytest.raises(ScenarioError, match=r"136 vertices in all; PPRSCTM.fmu takes at most 128 \(a rectangle has 4\)"):
        with_obstacles(*polygons)
    assert len(with_obstacles(*polygons[:16]).obstacles) == 16   # 128 vertices: exactly the pool


def test_case3_is_a_wall_of_rectangles_with_a_gap_between_the_start_and_the_goal():
    s = load_scenario(SCENARIOS / "case3.toml")
    assert len(s.obstacles) == 10 and all(isinstance(o, RectangleObstacle) for o in s.obstacles)
    c1 = load_scenario(SCENARIOS / "case1.toml")
    # the penalty's but the twin, which Case 1's sctm ranking has and case3 was not measured with
    assert (s.robot, s.controller, s.q0, s.goal_q, s.links, s.weights, s.penalty) == \
        (c1.robot, c1.controller, c1.q0, c1.goal_q, c1.links, c1.weights, c1.without_robustness().penalty)
    ends = np.array([list(s.q0) + [0.0] * 3, list(s.goal_q) + [0.0] * 3])
    assert penalty_counts(ends, s).tolist() == [0, 0]
    assert clearance([0.0, 1.0], ends, s).min_clearance > 0.15
    # the straight line from the start pivot to the goal pivot passes the gap: x + y = 0.68 at (0.34, 0.34)
    centres = np.array([o.centre for o in s.obstacles])
    along = (centres[:, 0] - centres[:, 1]) / math.sqrt(2)
    assert np.allclose(centres.sum(axis=1), 0.68)
    assert sorted(np.round(np.abs(along), 6)) == sorted([round(0.25 + 0.075 + 0.15 * k, 6) for k in range(5)] * 2)


# --------------------------------------------------------------------------- exact clearance


def _random_convex(rng: np.random.Generator, centre: np.ndarray, size: float) -> np.ndarray:
    """3..8 vertices on a random ellipse (so strictly convex), counter-clockwise or not."""
    n = int(rng.integers(3, 9))
    while True:
        t = np.sort(rng.uniform(0, 2 * math.pi, n))
        if np.min(np.diff(np.r_[t, t[0] + 2 * math.pi])) > 0.2:
            break
    a, b, phi = size * rng.uniform(0.3, 1.0), size * rng.uniform(0.3, 1.0), rng.uniform(0, math.pi)
    u, v = a * np.cos(t), b * np.sin(t)
    pts = np.c_[centre[0] + u * math.cos(phi) - v * math.sin(phi), centre[1] + u * math.sin(phi) + v * math.cos(phi)]
    return pts[::-1] if rng.random() < 0.5 else pts


def _boundary(poly: np.ndarray, per_edge: int = 400) -> np.ndarray:
    s = np.linspace(0, 1, per_edge, endpoint=False)[:, None]
    return np.concatenate([a + s * (b - a) for a, b in zip(poly, np.roll(poly, -1, axis=0))])


def _support_distance(p: np.ndarray, q: np.ndarray, directions: int = 200_000) -> float:
    """Signed distance of convex sets as max over unit d of (min_q q.d - max_p p.d): the gap when
    apart, minus the penetration depth when overlapping (from the vertices' projections alone).
    Sampling d gives a lower bound, within about the sets' size times the angle step (the
    function has kinks at the edge normals, where an overlap's maximum is)."""
    t = np.linspace(0, 2 * math.pi, directions, endpoint=False)
    d = np.c_[np.cos(t), np.sin(t)]
    return float(np.max((q @ d.T).min(axis=0) - (p @ d.T).max(axis=0)))


@pytest.mark.parametrize("seed", range(24))
def test_polygon_distance_against_sampled_boundaries_and_support_functions(seed):
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-0.5, 0.5, 2)
    half_l, half_w, angle = rng.uniform(0.02, 0.3), rng.uniform(0.005, 0.1), rng.uniform(-math.pi, math.pi)
    c, s = math.cos(angle), math.sin(angle)
    rect = np.array([[centre[0] + c * u - s * v, centre[1] + s * u + c * v]
                     for u, v in ((-half_l, -half_w), (half_l, -half_w), (half_l, half_w), (-half_l, half_w))])
    poly = _random_convex(rng, centre + rng.uniform(-0.6, 0.6, 2), rng.uniform(0.05, 0.4))
    assert convexity_problem(tuple(map(tuple, poly))) is None
    d = float(convex_polygon_distance(rect, poly))
    support = _support_distance(rect, poly)
    assert support - 1e-12 <= d <= support + 2e-5
    if d > 0:   # apart: the nearest pair of boundary points
        gaps = np.linalg.norm(_boundary(rect)[:, None, :] - _boundary(poly)[None, :, :], axis=-1)
        assert d <= gaps.min() + 1e-12 and gaps.min() - d < 2e-3
    else:   # overlapping: some boundary point of one lies in the other
        inside = MplPath(poly).contains_points(_boundary(rect)).any() or MplPath(rect).contains_points(_boundary(poly)).any()
        assert inside


def test_clearance_to_a_rectangle_touching_clear_or_overlapping():
    wall = RectangleObstacle(1.0, 1.0, 0.6, 0.1)
    s = with_obstacles(wall.to_dict())
    far = np.array([-3.0, -3.0, 0.0, 0, 0, 0])
    for gap, free in ((0.0, False), (0.001, True), (-0.002, False), (0.05, True)):
        arm_y = 1.0 - 0.05 - gap - 0.01            # the arm's top edge gap below the wall
        states = np.stack([far, [0.8, arm_y, 0.0, 0, 0, 0], far])
        result = clearance([0.01, 0.02, 0.03], states, s)
        assert result.min_clearance == pytest.approx(gap, abs=1e-12)
        assert (result.time, result.link, result.obstacle, result.collision_free) == (0.02, "arm", 0, free)
    # a corner of a rotated rectangle nearest: the diagonal gap
    diamond = RectangleObstacle(2.0, 0.5, 0.2, 0.2, math.pi / 4)
    rect = link_rectangles(np.array([1.0, 0.5, 0.0]), with_obstacles(diamond.to_dict()))["arm"]
    corner = 2.0 - 0.1 * math.sqrt(2)
    assert float(obstacle_distance(rect, diamond)) == pytest.approx(corner - 1.4, abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_no_penalty_for_a_polygon_means_the_arm_is_clear_by_the_ellipse_margin(seed):
    """The arm's inflated ellipse is at least 0.0838 m from its rectangle: a polygon that eq. (31)
    by the least level does not penalise is at least that far from the arm."""
    rng = np.random.default_rng(seed)
    poly = PolygonObstacle(tuple(map(tuple, _random_convex(rng, np.zeros(2), 0.2))))
    s = with_obstacles(poly.to_dict())
    states = np.c_[rng.uniform(-1, 1, (3000, 2)), rng.uniform(-math.pi, math.pi, 3000), np.zeros((3000, 3))]
    free = penalty_counts(states, s) == 0
    rect = link_rectangles(states, s)["arm"]
    dist = obstacle_distance(rect, poly)
    assert free.any() and (~free).any()
    assert dist[free].min() > 0.0838
    assert (dist[~free] < 0).any()   # and penalised ones include real overlaps


# --------------------------------------------------------------------------- the numpy reference of the rule


@pytest.mark.parametrize("seed", range(30))
def test_a_polygon_s_least_level_in_closed_form_is_the_dense_sampled_one(seed):
    rng = np.random.default_rng(100 + seed)
    xc, yc, th = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-math.pi, math.pi)
    a, b = rng.uniform(0.1, 0.4), rng.uniform(0.02, 0.2)
    poly = _random_convex(rng, np.array([xc, yc]) + rng.uniform(-0.5, 0.5, 2), rng.uniform(0.05, 0.4))
    coeffs = ellipse_coefficients(xc, yc, th, a, b)
    level = float(polygon_min_level(coeffs, xc, yc, poly))
    points = _boundary(poly, 4000)
    sampled = float(ellipse_value(coeffs, points[:, 0], points[:, 1]).min())
    if MplPath(poly).contains_point((xc, yc)):
        assert level == -1.0
    else:
        assert level <= sampled + 1e-12 and sampled - level < 1e-5


def test_a_polygon_counts_where_its_edge_enters_the_ellipse_though_its_centre_is_outside():
    """A long thin rectangle crossing the arm's ellipse has its centre far outside: it is penalised
    (the centre test would not), with the depth of its deepest point, and two such count twice."""
    bar = RectangleObstacle(0.2, 1.0, 0.02, 1.9)        # x = 0.19..0.21, y = 0.05..1.95
    other = RectangleObstacle(0.2, -1.0, 0.02, 1.9)     # y = -1.95..-0.05
    s = with_obstacles(bar.to_dict(), other.to_dict())
    rest = np.zeros((5, 6))                              # arm along X from the origin: ellipse centre (0.2, 0)
    rest[1, 1] = 0.5                                      # the ellipse 0.5 up: bar crosses its centre
    rest[2, 1] = 3.0                                      # far above both
    counts = penalty_counts(rest, s)
    assert counts.tolist() == [2, 1, 0, 2, 2]
    b = s.link("arm").semi_axes(s.penalty.margin)[1]   # 0.12
    depths = penalty_depths(rest, s)
    assert depths[0] == pytest.approx(2 * (1 - (0.05 / b) ** 2), rel=1e-12)
    assert depths[1] == pytest.approx(1.0, rel=1e-12)   # the ellipse centre inside the bar
    e = link_ellipses(rest[0], s)["arm"]
    assert ellipse_value(ellipse_coefficients(*e), *bar.centre) > 0   # its centre alone is outside


# --------------------------------------------------------------------------- figures


def test_figures_draw_every_shape_and_frame_it(tmp_path):
    from matplotlib.patches import Circle, Polygon

    from sctm_cosim import plotting
    from sctm_cosim.evaluation import Trajectory
    from sctm_cosim.robot_view import draw_robot, new_figure, view_limits

    wall = RectangleObstacle(2.0, 0.0, 0.2, 1.0, 0.2)
    tri = PolygonObstacle(((-1.0, 1.5), (-0.5, 1.5), (-0.75, 2.5)))
    s = with_obstacles({"x": 0.25, "y": 1.0, "r": 0.08}, wall.to_dict(), tri.to_dict())
    fig = new_figure(4, 4, 50)
    robot = draw_robot(fig.add_subplot(), [0.0, 0.0, 0.0], s)
    assert [type(p) for p in robot.obstacles] == [Circle, Polygon, Polygon]
    np.testing.assert_allclose(robot.obstacles[1].get_xy()[:4], wall.vertices)
    states = np.array([[0.0, 0.0, 0.0, 0, 0, 0], [1.2, 0.0, 0.0, 0, 0, 0]])
    traj = Trajectory(np.array([0.0, 1.0]), states, np.zeros((2, 2)), np.array([1, 1]), np.array([False, True]),
                      np.array([False, False]))
    x0, x1, y0, y1 = view_limits(traj, s)
    assert x0 < -1.0 and x1 > wall.bounds()[1] and y1 > 2.5
    near = clearance(traj.time, traj.states, s)   # the arm's tip at 1.6, the wall from about 1.8
    assert (near.obstacle, near.collision_free) == (1, True)
    on_rect, on_wall = plotting._closest_points(link_rectangles(states[1], s)["arm"], wall)
    assert float(np.hypot(*(on_wall - on_rect))) == pytest.approx(near.min_clearance, abs=1e-12)
    out = plotting.plot_xy(traj, s, tmp_path / "xy.png", clearance=near)
    assert out.stat().st_size > 1000


def test_the_relaxed_bound_refuses_a_rectangle_saying_why(tmp_path, capsys):
    from sctm_cosim.bound.grid import extended_obstacles_message
    from sctm_cosim.cli import main

    assert extended_obstacles_message(load_scenario(SCENARIOS / "case1.toml")) is None
    assert main(["bound", str(SCENARIOS / "case3.toml"), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "obstacles[0] is a rectangle: the relaxed bound constrains disc centres only" in err
    assert "use discs, or run the GA" in err
    assert not (tmp_path / "b").exists()
