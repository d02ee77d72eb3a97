"""PPRSCTM's penalty of rectangle and polygon obstacles (docs/OBSTACLES.md): against the numpy
reference on simulated runs, exactly at the ellipse's boundary, refusing bad polygons with a
reason, the same in FMI 2.0 and FMI 3.0 and in the native library."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import fmi2Error, fmi2OK
from numpy_fitness import penalty_counts, reference_fitness
from sctm_cosim.evaluation import Evaluator, fmu_start_values
from sctm_cosim.obstacles import PolygonObstacle, RectangleObstacle
from sctm_cosim.scenario import Obstacle, Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def shapes_scenario() -> Scenario:
    """Case 3's wall plus a disc, a triangle and a pentagon near the straight path."""
    s = load_scenario(ROOT / "scenarios" / "case3.toml")
    pentagon = tuple((0.05 + 0.08 * math.cos(2 * math.pi * k / 5), 0.45 + 0.08 * math.sin(2 * math.pi * k / 5))
                     for k in range(5))
    extra = (Obstacle(-0.3, -0.2, 0.05), PolygonObstacle(((0.5, 0.1), (0.7, 0.12), (0.6, 0.25))),
             PolygonObstacle(pentagon[::-1]))
    return s.with_overrides(obstacles=s.obstacles + extra)


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_the_fmu_penalty_is_the_numpy_reference_on_a_run_among_rectangles_and_polygons(seed):
    """Random schedules through the wall: PPRSCTM's sums give eq. (30), the penalised samples and
    the depth that the closed-form least level of each polygon (numpy, on the printed conic) gives
    at the states of the same run."""
    s = shapes_scenario()
    genes = np.random.default_rng(seed).integers(1, 4, s.gene_count)
    with Evaluator(s) as ev:
        evaluation = ev.evaluate(genes)
        traj = ev.simulate(genes)
    states = traj.states[traj.sample]
    ref = reference_fitness(states, s)
    assert evaluation.penalty == pytest.approx(ref["penalty"], rel=1e-12, abs=0)
    assert evaluation.collisions == ref["collisions"] > 0
    assert evaluation.total == pytest.approx(ref["total"], rel=1e-9)
    assert evaluation.depth == pytest.approx(ref["depth"], rel=1e-9)
    # the polygons themselves were hit, not only the discs
    only_polygons = s.with_overrides(obstacles=tuple(o for o in s.obstacles if o.shape != "disc"))
    assert penalty_counts(states, only_polygons).sum() > 0


def _unit_to_global(u: float, v: float, pose, a: float, b: float, length: float) -> tuple[float, float]:
    x, y, theta = pose
    xc, yc = x + length / 2 * math.cos(theta), y + length / 2 * math.sin(theta)
    return (xc + a * u * math.cos(theta) - b * v * math.sin(theta), yc + a * u * math.sin(theta) + b * v * math.cos(theta))


def _penalty_at(sctm, pose, vertices, a=0.34, b=0.12, length=0.4):
    """(penalised samples, depth sum, samples) over 5 samples at rest at ``pose``, one polygon."""
    values = {"x0": pose[0], "y0": pose[1], "theta0": pose[2], "controller": 0, "n_obstacles": 1,
              "obstacle_kind[1]": 1, "obstacle_first[1]": 3, "obstacle_count[1]": len(vertices),
              "arm_length": length, "ellipse_a[3]": a, "ellipse_b[3]": b, "check_link[3]": True,
              "check_link[1]": False, "check_link[2]": False}
    for k, (x, y) in enumerate(vertices, start=3):
        values[f"vertex_x[{k}]"], values[f"vertex_y[{k}]"] = x, y
    with sctm.instantiate() as inst:
        inst.ok_setup(values)
        inst.ok(inst.do_step(0.0, 0.05), "doStep")
        return inst.get(["penalised_samples", "penalty_depth", "sample_count"])


@pytest.mark.parametrize("pose", [(0.5, 0.5, 1.0), (-700.0, 850.0, -2.9), (998.5, 998.5, 3.1)])
def test_a_polygon_is_penalised_exactly_when_its_nearest_point_is_inside(sctm, pose):
    """Polygons built in the ellipse's unit-circle frame whose least level is 1e-8 (relative) inside
    or outside: a vertex nearest, an edge's interior nearest, and the centre inside the polygon.
    The depth is 1 - the nearest point's squared radius."""
    a, b, length = 0.34, 0.12, 0.4
    rng = np.random.default_rng(3)
    for phi in rng.uniform(0, 2 * math.pi, 6):
        c, s = math.cos(phi), math.sin(phi)
        for rho, inside in ((1 - 1e-8, True), (1 + 1e-8, False)):
            # a triangle with its vertex at (rho, phi), pointing at the centre
            vertex = [(rho * c, rho * s), (3 * math.cos(phi + 0.1), 3 * math.sin(phi + 0.1)),
                      (3 * math.cos(phi - 0.1), 3 * math.sin(phi - 0.1))]
            # a triangle whose edge is tangent-like at (rho, phi): the foot of the perpendicular
            edge = [(rho * c - 0.5 * s, rho * s + 0.5 * c), (3 * c, 3 * s), (rho * c + 0.5 * s, rho * s - 0.5 * c)]
            for unit in (vertex, edge):
                pts = [_unit_to_global(u, v, pose, a, b, length) for u, v in unit]
                penalised, depth, samples = _penalty_at(sctm, pose, pts, a, b, length)
                assert samples == 5
                assert penalised == (5 if inside else 0), (phi, rho, unit is edge)
                if inside:
                    assert depth == pytest.approx(5 * (1 - rho * rho), rel=1e-5, abs=1e-10)   # 1 km out: rounding
    square = [_unit_to_global(u, v, pose, a, b, length) for u, v in ((-2, -2), (2, -2), (2, 2), (-2, 2))]
    penalised, depth, _ = _penalty_at(sctm, pose, square, a, b, length)
    assert penalised == 5 and depth == 5.0


BAD_POLYGONS = [
    ({"obstacle_count[1]": 2}, ["obstacle_count[1] = 2", "needs at least 3 vertices"]),
    ({"obstacle_first[1]": 127, "obstacle_count[1]": 4}, ["obstacle_first[1] = 127", "vertex_x/vertex_y[1..128]"]),
    ({"vertex_x[3]": 0.3, "vertex_y[3]": 0.3}, ["obstacle_first[1] = 1", "vertex 3", "not convex"]),
    ({"vertex_x[2]": 1.0, "vertex_y[2]": 1.0}, ["vertex 2", "repeats its neighbour"]),
    ({"vertex_x[2]": 0.5, "vertex_y[2]": 0.5}, ["vertex 2", "straight line"]),
]


@pytest.mark.parametrize("change, words", BAD_POLYGONS, ids=[w[-1] for _, w in BAD_POLYGONS])
def test_a_bad_polygon_is_refused_at_initialisation_with_a_reason(sctm, change, words):
    square = {"n_obstacles": 1, "obstacle_kind[1]": 1, "obstacle_first[1]": 1, "obstacle_count[1]": 4,
              "vertex_x[1]": 0.0, "vertex_y[1]": 0.0, "vertex_x[2]": 1.0, "vertex_y[2]": 0.0,
              "vertex_x[3]": 1.0, "vertex_y[3]": 1.0, "vertex_x[4]": 0.0, "vertex_y[4]": 1.0}
    with sctm.instantiate() as inst:
        assert inst.setup(square) == fmi2OK, inst.take_log()
    with sctm.instantiate() as inst:
        assert inst.setup(square | change) == fmi2Error
        log = inst.take_log()
        for w in words:
            assert w in log, log
    # the same polygon as an unused obstacle (beyond n_obstacles) is not looked at
    with sctm.instantiate() as inst:
        assert inst.setup(square | change | {"n_obstacles": 0}) == fmi2OK, inst.take_log()


def test_a_star_whose_edges_cross_and_an_unknown_kind_are_refused(sctm):
    star = {"n_obstacles": 1, "obstacle_kind[1]": 1, "obstacle_first[1]": 1, "obstacle_count[1]": 5}
    for k in range(5):
        star[f"vertex_x[{k + 1}]"], star[f"vertex_y[{k + 1}]"] = math.cos(4 * math.pi * k / 5), math.sin(4 * math.pi * k / 5)
    with sctm.instantiate() as inst:
        assert inst.setup(star) == fmi2Error
        assert "edges cross" in inst.take_log()
    with sctm.instantiate() as inst:
        assert inst.setup({"obstacle_kind[1]": 2}) == fmi2Error
        assert "'obstacle_kind[1]' = 2 is outside its range [0, 1]" in inst.take_log()


def test_fmi3_gives_fmi2_s_penalty_among_polygons_bit_for_bit():
    """Case 3's wall and polygons with a seeded random law schedule: every output of the FMI 3.0
    PPRSCTM equals the FMI 2.0 one's after every step, and the penalty counted something."""
    from test_fmu_fmi3 import Slaves

    s = shapes_scenario()
    values = fmu_start_values(s)
    laws = np.random.default_rng(5).integers(1, 4, 40)
    both = Slaves("PPRSCTM")
    try:
        both.start(values | {"controller": int(laws[0])})
        names = [v.name for v in both.md.modelVariables if v.type == "Real" and v.causality == "output"]
        for k in range(800):
            if k % 20 == 0:
                both.set({"controller": int(laws[k // 20])})
            both.step(k * 0.01, 0.01)
            a, b = both.reals()
            assert a == b, k
        assert dict(zip(names, a))["penalty_sum"] > 0
    finally:
        both.close()


def test_the_native_library_penalises_polygons_like_the_fmu(native):
    s = shapes_scenario()
    genes = np.random.default_rng(4).integers(1, 4, s.gene_count)
    fitness, collisions = native.NativeEvaluator(s).evaluate(genes)
    with Evaluator(s) as ev:
        evaluation = ev.evaluate(genes)
    assert collisions == evaluation.collisions > 0
    assert fitness == evaluation.total


def test_a_rectangle_reaches_the_fmu_as_its_four_corners():
    r = RectangleObstacle(0.3, -0.2, 0.2, 0.1, 0.5)
    s = shapes_scenario().with_overrides(obstacles=(Obstacle(0.0, 2.0, 0.1), r))
    v = fmu_start_values(s)
    assert (v["obstacle_kind[1]"], v["obstacle_kind[2]"]) == (0, 1)
    assert (v["obstacle_first[2]"], v["obstacle_count[2]"]) == (1, 4)
    assert [(v[f"vertex_x[{k}]"], v[f"vertex_y[{k}]"]) for k in range(1, 5)] == list(r.vertices)
    assert (v["obstacle_x[2]"], v["obstacle_y[2]"]) == (0.3, -0.2)


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_polygons_far_away_leave_the_discs_results_bit_for_bit(case):
    """The disc branch of the penalty is the code of before the shapes: the shipped cases' results
    do not move, bit for bit, when rectangles and polygons that never come near are added."""
    s = load_scenario(ROOT / "scenarios" / f"{case}.toml")
    far = s.with_overrides(obstacles=s.obstacles + (RectangleObstacle(50.0, 50.0, 1.0, 0.5, 0.3),
                                                    PolygonObstacle(((-60.0, 0.0), (-59.0, 0.0), (-59.5, 1.0)))))
    genes = np.random.default_rng(1).integers(1, 4, s.gene_count)
    with Evaluator(s) as ev:
        before = ev.evaluate(genes)
    with Evaluator(far) as ev:
        after = ev.evaluate(genes)
    assert before.collisions > 0
    assert (after.total, after.penalty, after.collisions, after.depth, after.final_state) == \
        (before.total, before.penalty, before.collisions, before.depth, before.final_state)
