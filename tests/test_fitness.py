"""Tests for the numpy reference fitness (tests/numpy_fitness.py) against hand-computed values (eq. 30-32)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from numpy_fitness import penalty_counts, penalty_depths, reference_fitness, weight_matrix
from sctm_cosim.scenario import Obstacle, Scenario, Weights, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def load(name: str) -> Scenario:
    return load_scenario(SCENARIOS / f"{name}.toml")


def goal_states(s: Scenario) -> np.ndarray:
    return np.tile(np.array(s.goal_q + s.goal_qd), (s.timing.n_samples, 1))


def arm_centre_on(ox: float, oy: float, theta: float = 0.0) -> np.ndarray:
    """A resting state whose arm midpoint is exactly on (ox, oy)."""
    return np.array([ox - 0.2 * math.cos(theta), oy - 0.2 * math.sin(theta), theta, 0.0, 0.0, 0.0])


# --------------------------------------------------------------------------- weights


def test_weight_matrix_schedule_eq32():
    s = load("case1")
    w = weight_matrix(s)
    assert w.shape == (3200, 6)
    # row k-1 holds W(k); w for k = 1..1599, w_star for k = 1600..3200
    np.testing.assert_array_equal(w[:1599], np.tile(s.weights.w, (1599, 1)))
    np.testing.assert_array_equal(w[1599:], np.tile(s.weights.w_star, (1601, 1)))


@pytest.mark.parametrize("switch, early", [(1, 0), (3200, 3199), (2, 1)])
def test_weight_matrix_edges(switch, early):
    s = load("case1")
    s = s.with_overrides(weights=Weights(switch, s.weights.w, s.weights.w_star))
    w = weight_matrix(s)
    assert (w[:, 0] == 100.0).sum() == early
    assert (w[:, 0] == 1e4).sum() == 3200 - early


# --------------------------------------------------------------------------- tracking


def test_goal_trajectory_has_zero_fitness():
    for name in ("case1", "case2", "psc"):
        s = load(name)
        assert reference_fitness(goal_states(s), s) == {
            "total": 0.0, "tracking": 0.0, "penalty": 0.0, "collisions": 0, "depth": 0.0}


def test_constant_state_tracking_by_hand():
    s = load("psc")
    state = np.array([0.1, -0.2, 0.5, 0.01, 0.0, -0.3])
    e2 = (np.array(s.goal_q + s.goal_qd) - state) ** 2
    n, k0 = s.timing.n_samples, s.weights.switch_sample
    expected = (k0 - 1) * np.sum(np.array(s.weights.w) * e2) + \
        (n - k0 + 1) * np.sum(np.array(s.weights.w_star) * e2)
    # by hand: e2 = [0.01, 0.04, 0.25, 1e-4, 0, 0.09]
    by_hand = 1599 * (100 * 0.30 + 1e-4 + 0.09) + 1601 * (1e4 * 0.30 + 1000 * (1e-4 + 0.09))
    assert expected == pytest.approx(by_hand)
    result = reference_fitness(np.tile(state, (n, 1)), s)
    assert result["tracking"] == pytest.approx(by_hand, rel=1e-12)
    assert result["penalty"] == 0.0 and result["collisions"] == 0
    assert result["total"] == result["tracking"]


def test_case2_goal_angle_is_not_wrapped():
    s = load("case2")
    states = goal_states(s)
    states[:, 2] = -math.pi  # the same physical pose, but a 2 pi error for eq. (8)
    result = reference_fitness(states, s)
    assert result["tracking"] == pytest.approx((1599 * 10 + 1601 * 1e4) * (2 * math.pi) ** 2)


def test_single_sample_error_uses_that_samples_weight():
    s = load("case1")
    for k, weight in ((1, 100.0), (1599, 100.0), (1600, 1e4), (3200, 1e4)):
        states = goal_states(s)
        states[k - 1, 1] = 0.5  # y error 0.5 only at sample k
        assert reference_fitness(states, s)["tracking"] == pytest.approx(weight * 0.25)


# --------------------------------------------------------------------------- penalty


def test_arm_centre_on_the_obstacle_for_seven_samples():
    s = load("case1")
    states = goal_states(s)  # at the goal the arm is clear of (0.25, 0.25)
    states[100:107] = arm_centre_on(0.25, 0.25, theta=0.3)
    result = reference_fitness(states, s)
    assert result["collisions"] == 7
    assert result["penalty"] == pytest.approx(7 * 10000.0)
    assert result["total"] == pytest.approx(result["tracking"] + result["penalty"])
    counts = penalty_counts(states, s)
    assert counts.sum() == 7 and np.flatnonzero(counts).tolist() == list(range(100, 107))


def test_penalty_counts_pairs_but_collisions_count_samples():
    s = load("case2")
    # a pose whose inflated arm ellipse (a = 0.34, b = 0.12) holds both obstacle centres:
    # arm centre midway between (0.25, -0.15) and (-0.15, 0.25), along the line joining them
    mid = (0.05, 0.05)
    theta = math.atan2(0.25 - -0.15, -0.15 - 0.25)  # direction from obstacle 0 to obstacle 1
    half_gap = math.hypot(0.4, 0.4) / 2              # 0.283 < a = 0.34
    assert half_gap < 0.34
    states = goal_states(s)
    states[10:13] = arm_centre_on(*mid, theta=theta)
    result = reference_fitness(states, s)
    assert penalty_counts(states, s)[10:13].tolist() == [2, 2, 2]
    assert result["collisions"] == 3
    assert result["penalty"] == pytest.approx(6 * 10000.0)


def test_unchecked_links_do_not_count():
    s = load("case1").with_overrides(obstacles=(Obstacle(0.25, 0.0, 0.08),))
    assert [link.checked for link in s.links] == [False, False, True]
    states = np.tile([2.0, 2.0, 0.0, 0.0, 0.0, 0.0], (s.timing.n_samples, 1))  # far away
    # X carriage centred on the obstacle; pivot 0.4 above it, arm pointing up (+Y), far away
    states[:5] = [0.25, 0.4, math.pi / 2, 0, 0, 0]
    assert penalty_counts(states, s).sum() == 0
    assert reference_fitness(states, s)["collisions"] == 0
    # the same trajectory counts once the X carriage is checked
    links = (dataclasses.replace(s.links[0], checked=True),) + s.links[1:]
    checked = s.with_overrides(links=links)
    assert penalty_counts(states, checked)[:6].tolist() == [1, 1, 1, 1, 1, 0]
    assert reference_fitness(states, checked)["collisions"] == 5


def test_penalty_switches_at_the_ellipse_boundary():
    s = load("case1").with_overrides(obstacles=(Obstacle(0.25, 0.25, 0.08),))
    states = goal_states(s)
    # obstacle centre exactly on the tip of the inflated arm ellipse (a = 0.34): f = 0 up to rounding
    states[0] = [0.25 - 0.2 - 0.34, 0.25, 0.0, 0, 0, 0]
    states[1] = [0.25 - 0.2 - 0.34 + 1e-6, 0.25, 0.0, 0, 0, 0]  # just inside
    states[2] = [0.25 - 0.2 - 0.34 - 1e-6, 0.25, 0.0, 0, 0, 0]  # just outside
    counts = penalty_counts(states[:3], s)
    assert counts[1] == 1 and counts[2] == 0


def test_depth_is_one_at_the_ellipse_centre_and_falls_to_zero_at_its_edge():
    s = load("case1").with_overrides(obstacles=(Obstacle(0.25, 0.25, 0.08),))
    states = goal_states(s)[:4]
    states[0] = arm_centre_on(0.25, 0.25, theta=0.7)             # the centre on the obstacle
    states[1] = [0.25 - 0.2 - 0.34 * 0.5, 0.25, 0.0, 0, 0, 0]     # halfway out along the major axis
    states[2] = [0.25 - 0.2 - 0.34 + 1e-9, 0.25, 0.0, 0, 0, 0]    # just inside the tip
    depths = penalty_depths(states, s)
    assert depths[0] == pytest.approx(1.0, abs=1e-12)
    assert depths[1] == pytest.approx(0.75, abs=1e-12)           # 1 - (1/2)^2
    assert 0.0 < depths[2] < 1e-8 and depths[3] == 0.0


def test_zero_zeta_keeps_collisions_but_no_penalty():
    s = load("case1")
    s = s.with_overrides(penalty=type(s.penalty)(zeta=0.0, margin=s.penalty.margin))
    states = goal_states(s)
    states[:3] = arm_centre_on(0.25, 0.25)
    result = reference_fitness(states, s)
    assert result["collisions"] == 3 and result["penalty"] == 0.0


def test_against_a_plain_loop_on_a_random_trajectory():
    s = load("case2")
    rng = np.random.default_rng(7)
    n = s.timing.n_samples
    states = np.cumsum(rng.normal(0, 0.02, (n, 6)), axis=0) + np.array(s.q0 + s.qd0)
    w, w_star = s.weights.w, s.weights.w_star
    desired = s.goal_q + s.goal_qd
    tracking, pairs, hit_samples = 0.0, 0, 0
    a, b = s.link("arm").semi_axes(s.penalty.margin)
    for k in range(1, n + 1):
        x = states[k - 1]
        weights = w if k < s.weights.switch_sample else w_star
        tracking += sum(weights[i] * (desired[i] - x[i]) ** 2 for i in range(6))
        cx, cy = x[0] + 0.2 * math.cos(x[2]), x[1] + 0.2 * math.sin(x[2])
        here = 0
        for o in s.obstacles:
            du, dv = o.x - cx, o.y - cy
            u = math.cos(x[2]) * du + math.sin(x[2]) * dv
            v = -math.sin(x[2]) * du + math.cos(x[2]) * dv
            here += (u / a) ** 2 + (v / b) ** 2 < 1
        pairs += here
        hit_samples += here > 0
    result = reference_fitness(states, s)
    assert hit_samples > 0  # the walk does pass through the obstacles
    assert result["tracking"] == pytest.approx(tracking, rel=1e-10)
    assert result["collisions"] == hit_samples
    assert result["penalty"] == pytest.approx(s.penalty.zeta * pairs)


def test_wrong_shape_is_refused():
    s = load("case1")
    with pytest.raises(ValueError, match=r"\(3200, 6\)"):
        reference_fitness(np.zeros((3201, 6)), s)
    with pytest.raises(ValueError):
        reference_fitness(np.zeros((3200, 3)), s)
