"""Tests for sctm_cosim.geometry: eq. (29), link placement, rectangle-disc distance, clearance."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sctm_cosim.geometry import (
    Clearance,
    clearance,
    link_ellipses,
    link_rectangles,
    rectangle_disc_distance,
)
from sctm_cosim.scenario import Obstacle, Scenario, load_scenario

from numpy_fitness import ellipse_coefficients, ellipse_value

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def case1() -> Scenario:
    return load_scenario(SCENARIOS / "case1.toml")


def direct_ellipse(px, py, xc, yc, theta, a, b):
    """((R^T (p - c))_x / a)^2 + ((R^T (p - c))_y / b)^2 - 1, the textbook membership value."""
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = np.asarray(px) - xc, np.asarray(py) - yc
    u = c * dx + s * dy
    v = -s * dx + c * dy
    return (u / a) ** 2 + (v / b) ** 2 - 1


# --------------------------------------------------------------------------- eq. (29)

coord = st.floats(min_value=-2.0, max_value=2.0)
axis = st.floats(min_value=0.01, max_value=1.0)
angle = st.floats(min_value=-10.0, max_value=10.0)


@settings(max_examples=300, deadline=None)
@given(coord, coord, angle, axis, axis, st.integers(0, 2**32 - 1))
def test_eq29_matches_rotated_ellipse_membership(xc, yc, theta, a, b, seed):
    rng = np.random.default_rng(seed)
    px = xc + rng.uniform(-1.5, 1.5, 200) * max(a, b)
    py = yc + rng.uniform(-1.5, 1.5, 200) * max(a, b)
    value = ellipse_value(ellipse_coefficients(xc, yc, theta, a, b), px, py)
    expected = direct_ellipse(px, py, xc, yc, theta, a, b)
    # eq. (29) expands around the origin, so it loses precision ~ (|c| / min(a, b))^2 * eps
    tol = 1e-12 * (1 + (abs(xc) + abs(yc) + 3 * max(a, b)) ** 2 / min(a, b) ** 2)
    np.testing.assert_allclose(value, expected, rtol=1e-9, atol=tol)
    clear = np.abs(expected) > 10 * tol
    assert np.array_equal((value < 0)[clear], (expected < 0)[clear])


def test_eq29_is_vectorised_over_poses():
    theta = np.linspace(-np.pi, np.pi, 7)
    xc = np.linspace(-1, 1, 7)
    coeffs = ellipse_coefficients(xc, 0.3, theta, 0.3, 0.1)
    assert all(np.shape(c) == (7,) for c in coeffs)
    # the centre is inside (value -1) and the tip of the major axis is on the ellipse
    np.testing.assert_allclose(ellipse_value(coeffs, xc, 0.3), -1.0, atol=1e-12)
    tip_x, tip_y = xc + 0.3 * np.cos(theta), 0.3 + 0.3 * np.sin(theta)
    np.testing.assert_allclose(ellipse_value(coeffs, tip_x, tip_y), 0.0, atol=1e-12)
    side_x, side_y = xc - 0.1 * np.sin(theta), 0.3 + 0.1 * np.cos(theta)
    np.testing.assert_allclose(ellipse_value(coeffs, side_x, side_y), 0.0, atol=1e-12)


def test_eq29_axis_aligned_special_case():
    A, B, C, D, E, F = ellipse_coefficients(1.0, 2.0, 0.0, 2.0, 0.5)
    assert (A, B, C) == pytest.approx((1 / 4, 0.0, 4.0))
    assert (D, E) == pytest.approx((-2 * 1.0 / 4, -2 * 2.0 * 4.0))
    assert F == pytest.approx(1 / 4 + 4 * 4.0 - 1)


# --------------------------------------------------------------------------- placement


def test_link_ellipses_follow_the_convention():
    s = case1()
    q = np.array([0.3, -0.2, math.pi / 2, 9.0, 9.0, 9.0])
    ell = link_ellipses(q, s)
    assert list(ell) == ["x_carriage", "y_carriage", "arm"]
    xcar, ycar, arm = ell["x_carriage"], ell["y_carriage"], ell["arm"]
    assert (float(xcar.xc), float(xcar.yc), float(xcar.angle)) == (0.3, 0.0, 0.0)
    assert (float(ycar.xc), float(ycar.yc), float(ycar.angle)) == (0.3, -0.2, 0.0)
    assert float(arm.xc) == pytest.approx(0.3)
    assert float(arm.yc) == pytest.approx(-0.2 + 0.2)
    assert float(arm.angle) == pytest.approx(math.pi / 2)
    assert (arm.a, arm.b) == pytest.approx((0.34, 0.12))
    assert (xcar.a, xcar.b) == pytest.approx((0.05 * 1.415 + 0.1, 0.025 * 1.415 + 0.1))
    assert (ycar.a, ycar.b) == pytest.approx((0.05 * 1.415 + 0.1, 0.05 * 1.415 + 0.1))


def test_link_shapes_broadcast_over_state_arrays():
    s = case1()
    states = np.zeros((5, 6))
    states[:, 0] = np.arange(5)
    states[:, 2] = np.linspace(0, 1, 5)
    for shapes in (link_ellipses(states, s), link_rectangles(states, s)):
        for shape in shapes.values():
            assert np.shape(shape.xc) == (5,) and np.shape(shape.angle) == (5,)
    rect = link_rectangles(states, s)["arm"]
    np.testing.assert_allclose(rect.xc, states[:, 0] + 0.2 * np.cos(states[:, 2]))
    assert (rect.half_l, rect.half_w) == pytest.approx((0.2, 0.01))
    # accepts q with only (x, y, theta) too
    assert float(link_rectangles([1.0, 2.0, 0.0], s)["y_carriage"].yc) == 2.0
    with pytest.raises(ValueError):
        link_rectangles([1.0, 2.0], s)


# --------------------------------------------------------------------------- rectangle vs disc


def test_disc_beside_the_long_side():
    # rectangle 0.4 x 0.02 at the origin; disc above its middle
    d = rectangle_disc_distance((0.0, 0.0), 0.0, 0.2, 0.01, (0.05, 0.5), 0.08)
    assert float(d) == pytest.approx(0.5 - 0.01 - 0.08)


def test_disc_near_a_corner():
    dx, dy = 0.03, 0.04
    d = rectangle_disc_distance((1.0, 1.0), 0.0, 0.2, 0.01, (1.2 + dx, 1.01 + dy), 0.01)
    assert float(d) == pytest.approx(math.hypot(dx, dy) - 0.01)


def test_rotated_rectangle():
    # the same geometry rotated by 90 degrees: long side along Y
    d = rectangle_disc_distance((0.0, 0.0), math.pi / 2, 0.2, 0.01, (-0.5, 0.05), 0.08)
    assert float(d) == pytest.approx(0.5 - 0.01 - 0.08)
    corner = rectangle_disc_distance((0.0, 0.0), math.pi / 2, 0.2, 0.01, (-0.01 - 0.03, 0.2 + 0.04), 0.0)
    assert float(corner) == pytest.approx(0.05)


def test_overlap_is_minus_the_penetration_depth():
    # disc centre 0.05 above the top edge, radius 0.08: 0.03 overlap
    d = rectangle_disc_distance((0.0, 0.0), 0.0, 0.2, 0.01, (0.0, 0.06), 0.08)
    assert float(d) == pytest.approx(-0.03)
    # disc centre inside the rectangle, 0.05 from the nearest (short) side
    d = rectangle_disc_distance((0.0, 0.0), 0.0, 0.2, 0.1, (0.15, 0.0), 0.02)
    assert float(d) == pytest.approx(-(0.05 + 0.02))


def test_rectangle_disc_distance_broadcasts():
    centres = np.array([[0.0, 0.0], [1.0, 0.0]])[:, None, :]
    discs = np.array([[0.0, 0.5], [1.0, 0.5], [5.0, 5.0]])[None, :, :]
    d = rectangle_disc_distance(centres, np.zeros((2, 1)), 0.2, 0.01, discs, np.array([[0.1, 0.1, 0.1]]))
    assert d.shape == (2, 3)
    assert d[0, 0] == pytest.approx(0.39) and d[1, 1] == pytest.approx(0.39)
    assert d[0, 1] == pytest.approx(math.hypot(0.8, 0.49) - 0.1)


@settings(max_examples=200, deadline=None)
@given(coord, coord, angle, axis, axis, coord, coord, st.floats(0.0, 0.5))
def test_rectangle_disc_distance_against_sampled_boundary(cx, cy, theta, hl, hw, px, py, r):
    """Outside the rectangle, the distance equals the distance to the nearest boundary point, minus r."""
    t = np.linspace(-1, 1, 2001)
    local = np.concatenate([
        np.stack([t * hl, np.full_like(t, hw)], 1), np.stack([t * hl, np.full_like(t, -hw)], 1),
        np.stack([np.full_like(t, hl), t * hw], 1), np.stack([np.full_like(t, -hl), t * hw], 1)])
    c, s = math.cos(theta), math.sin(theta)
    world = local @ np.array([[c, s], [-s, c]]) + (cx, cy)
    nearest = np.min(np.hypot(world[:, 0] - px, world[:, 1] - py))
    u, v = c * (px - cx) + s * (py - cy), -s * (px - cx) + c * (py - cy)
    inside = abs(u) <= hl and abs(v) <= hw
    got = float(rectangle_disc_distance((cx, cy), theta, hl, hw, (px, py), r))
    step = 2 * max(hl, hw) / 2000
    if inside:
        assert got <= -r + 1e-12
        assert got == pytest.approx(-nearest - r, abs=step)
    else:
        assert got == pytest.approx(nearest - r, abs=step)
        assert got >= -r - 1e-12


@settings(max_examples=300, deadline=None)
@given(coord, coord, angle, coord, coord)
def test_obstacle_centre_outside_inflated_arm_ellipse_means_no_overlap(x, y, theta, ox, oy):
    """With the shipped arm geometry and d = 0.1, a zero penalty implies no overlap (r = 0.08)."""
    s = case1()
    q = np.array([x, y, theta])
    ell = link_ellipses(q, s)["arm"]
    rect = link_rectangles(q, s)["arm"]
    f = ellipse_value(ellipse_coefficients(*ell), ox, oy)
    if f >= 0:
        d = rectangle_disc_distance((rect.xc, rect.yc), rect.angle, rect.half_l, rect.half_w, (ox, oy), 0.08)
        assert d > 0


# --------------------------------------------------------------------------- clearance


def one_obstacle(scenario: Scenario, x: float, y: float, r: float) -> Scenario:
    return scenario.with_overrides(obstacles=(Obstacle(x, y, r),))


def horizontal_arm_below(ox: float, oy: float, r: float, gap: float, half_w: float = 0.01) -> np.ndarray:
    """State with a horizontal arm centred under (ox, oy) whose top edge is ``gap`` below the disc."""
    arm_centre_y = oy - r - gap - half_w
    return np.array([ox - 0.2, arm_centre_y, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("gap, free", [(0.0, False), (0.001, True), (-0.002, False)])
def test_arm_touching_clear_or_overlapping(gap, free):
    s = one_obstacle(case1(), 1.0, 1.0, 0.08)
    far = np.array([-3.0, -3.0, 0.0, 0, 0, 0])
    states = np.stack([far, horizontal_arm_below(1.0, 1.0, 0.08, gap), far])
    times = np.array([0.01, 0.02, 0.03])
    result = clearance(times, states, s)
    assert isinstance(result, Clearance)
    assert result.min_clearance == pytest.approx(gap, abs=1e-12)
    assert result.time == pytest.approx(0.02)
    assert result.link == "arm" and result.obstacle == 0
    assert result.collision_free is free
    assert result.per_link["arm"].min_clearance == pytest.approx(gap, abs=1e-12)


def test_overlapping_an_unchecked_carriage_is_reported_but_not_a_collision():
    # pivot at the origin, arm along +X; an obstacle below the carriages
    state = np.array([[0.0, 0.0, 0.0, 0, 0, 0]])
    result = clearance([0.5], state, one_obstacle(case1(), 0.0, -0.1, 0.02))
    ycar = result.per_link["y_carriage"]
    assert ycar.min_clearance == pytest.approx(0.1 - 0.05 - 0.02)
    xcar = result.per_link["x_carriage"]
    assert xcar.min_clearance == pytest.approx(0.1 - 0.025 - 0.02)
    # now overlap the carriages only
    result = clearance([0.5], state, one_obstacle(case1(), 0.0, -0.04, 0.02))
    assert result.per_link["x_carriage"].min_clearance < 0
    assert result.per_link["y_carriage"].min_clearance < 0
    assert result.link == "arm"
    assert result.min_clearance == pytest.approx(0.04 - 0.01 - 0.02)
    assert result.collision_free is True


def test_clearance_picks_the_right_obstacle_and_time():
    s = case1().with_overrides(obstacles=(Obstacle(5.0, 5.0, 0.1), Obstacle(1.0, 1.0, 0.08)))
    states = np.stack([horizontal_arm_below(1.0, 1.0, 0.08, g) for g in (0.3, 0.2, 0.05, 0.1)])
    result = clearance(np.arange(1, 5) * 0.01, states, s)
    assert result.obstacle == 1
    assert result.time == pytest.approx(0.03)
    assert result.min_clearance == pytest.approx(0.05)


def test_clearance_without_obstacles():
    s = load_scenario(SCENARIOS / "psc.toml")
    result = clearance([0.0, 0.01], np.zeros((2, 6)), s)
    assert result.min_clearance == math.inf and result.collision_free
    assert result.link is None and result.obstacle is None and result.time is None
    assert set(result.per_link) == {"x_carriage", "y_carriage", "arm"}


def test_clearance_rejects_mismatched_lengths():
    with pytest.raises(ValueError):
        clearance([0.0, 0.01, 0.02], np.zeros((2, 6)), case1())


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_shipped_start_and_goal_poses_are_clear(name):
    s = load_scenario(SCENARIOS / f"{name}.toml")
    states = np.array([s.q0 + s.qd0, s.goal_q + s.goal_qd])
    result = clearance([0.0, s.timing.t_end], states, s)
    assert result.collision_free
    assert result.min_clearance > 0.15
    for ell in [link_ellipses(state, s)["arm"] for state in states]:
        coeffs = ellipse_coefficients(*ell)
        for o in s.obstacles:
            assert ellipse_value(coeffs, o.x, o.y) > 0
