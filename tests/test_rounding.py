"""Issue #18, rounding a relaxed law weighting to a schedule (``sctm_cosim.bound.rounding``).

Every check here is independent of the code under test: deviations are recomputed from their
definition, optimality is checked against enumerating all L^N schedules, and the SUR bound is the
published constant (1/2 + ... + 1/L) max dt. Timing is not asserted."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sctm_cosim.bound.rounding import CIAResult, cia_rounding, deviation, sum_up_rounding, switches

LAWS = (1, 2, 3)


def accumulated(alpha, schedule, dt, laws=LAWS) -> float:
    """max_k |sum_{j<=k} (alpha_j - omega_j) dt_j|_inf, straight from the definition."""
    alpha = np.asarray(alpha, dtype=float)
    dt = np.broadcast_to(np.asarray(dt, dtype=float), (alpha.shape[0],))
    omega = (np.asarray(schedule)[:, None] == np.asarray(laws)[None, :]).astype(float)
    assert np.all(omega.sum(axis=1) == 1), "every interval must carry exactly one known law"
    return float(np.abs(np.cumsum((alpha - omega) * dt[:, None], axis=0)).max(initial=0.0))


def count_switches(schedule) -> int:
    return sum(1 for a, b in zip(schedule[:-1], schedule[1:]) if a != b)


def brute_force(alpha, dt, max_switches, laws=LAWS) -> float:
    """The least max accumulated deviation over all L^N schedules with at most max_switches switches."""
    n, n_laws = alpha.shape
    every = np.array(list(itertools.product(range(n_laws), repeat=n)))
    ok = (every[:, 1:] != every[:, :-1]).sum(axis=1) <= max_switches
    omega = np.eye(n_laws)[every[ok]]
    dt = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    dev = np.abs(np.cumsum((alpha[None] - omega) * dt[None, :, None], axis=1)).max(axis=(1, 2))
    return float(dev.min())


def random_alpha(rng, n, n_laws=3):
    """Relaxed weights from fully fractional to nearly bang-bang."""
    return rng.dirichlet(np.full(n_laws, rng.choice([0.1, 0.5, 1.0, 5.0])), size=n)


def random_dt(rng, n):
    return float(rng.uniform(0.01, 0.5)) if rng.random() < 0.5 else rng.uniform(0.01, 0.5, n)


@pytest.mark.parametrize("n_laws", [2, 3, 4])
def test_sum_up_rounding_keeps_the_known_bound(n_laws):
    """Sager et al.: SUR's max accumulated deviation is at most (1/2 + ... + 1/L) max dt."""
    rng = np.random.default_rng(18 + n_laws)
    laws = tuple(range(1, n_laws + 1))
    bound = sum(1.0 / i for i in range(2, n_laws + 1))
    for _ in range(60):
        n = int(rng.integers(1, 400))
        alpha, dt = random_alpha(rng, n, n_laws), random_dt(rng, n)
        schedule = sum_up_rounding(alpha, dt, laws)
        assert schedule.shape == (n,) and set(schedule.tolist()) <= set(laws)
        assert accumulated(alpha, schedule, dt, laws) <= bound * np.max(dt) + 1e-12


def test_deviation_and_switches_follow_their_definitions():
    rng = np.random.default_rng(1)
    alpha = random_alpha(rng, 50)
    dt = rng.uniform(0.1, 1.0, 50)
    for _ in range(20):
        schedule = rng.integers(1, 4, 50)
        assert deviation(alpha, schedule, dt) == pytest.approx(accumulated(alpha, schedule, dt), abs=1e-12)
        assert switches(schedule) == count_switches(schedule.tolist())
    assert switches([2, 2, 2]) == 0 and switches([1, 3, 1, 1, 2]) == 3
    assert deviation([[0.25, 0.75]], [7], 2.0, laws=(7, 9)) == pytest.approx(1.5)


def test_a_one_hot_alpha_rounds_to_itself():
    rng = np.random.default_rng(2)
    laws = (4, 7, 9)
    for n in (1, 2, 17, 300):
        schedule = np.repeat(rng.choice(laws, size=max(1, n // 6)), 6)[:n]
        schedule = np.concatenate([schedule, np.full(n - schedule.size, laws[0])])
        alpha = (schedule[:, None] == np.array(laws)[None, :]).astype(float)
        dt = random_dt(rng, n)
        assert np.array_equal(sum_up_rounding(alpha, dt, laws), schedule)
        for extra in (0, 3):
            r = cia_rounding(alpha, dt, count_switches(schedule.tolist()) + extra, laws)
            assert np.array_equal(r.schedule, schedule) and r.deviation == 0.0


def test_cia_respects_the_switch_limit_and_beats_sur_and_constants():
    """These hold whether or not the result is proven optimal: a small node limit keeps the
    non-uniform grids (where the branch and bound rarely finishes) quick."""
    rng = np.random.default_rng(3)
    for trial in range(40):
        n = int(rng.integers(2, 160))
        alpha, dt = random_alpha(rng, n), random_dt(rng, n)
        sur = sum_up_rounding(alpha, dt)
        sur_dev, sur_sw = accumulated(alpha, sur, dt), count_switches(sur.tolist())
        for max_sw in sorted({0, 1, 2, 5, int(rng.integers(0, n)), sur_sw}):
            r = cia_rounding(alpha, dt, max_sw, node_limit=5_000)
            assert isinstance(r, CIAResult)
            assert r.schedule.shape == (n,) and set(r.schedule.tolist()) <= set(LAWS)
            assert count_switches(r.schedule.tolist()) == r.switches <= max_sw
            assert r.deviation == pytest.approx(accumulated(alpha, r.schedule, dt), abs=1e-12)
            if sur_sw <= max_sw:
                assert r.deviation <= sur_dev + 1e-12
            constants = [accumulated(alpha, np.full(n, law), dt) for law in LAWS]
            assert r.deviation <= min(constants) + 1e-12
            if max_sw == 0:
                assert r.proven_optimal and r.deviation == pytest.approx(min(constants), abs=1e-12)
                assert len(set(r.schedule.tolist())) == 1


@pytest.mark.parametrize("method", ["auto", "dp", "bnb"])
def test_proven_cia_agrees_with_enumerating_every_schedule(method):
    rng = np.random.default_rng({"auto": 4, "dp": 5, "bnb": 6}[method])
    proven = 0
    for trial in range(45):
        n = int(rng.integers(1, 10)) if trial else 10
        n_laws = 3 if trial % 4 else 2
        laws = LAWS[:n_laws]
        alpha = random_alpha(rng, n, n_laws)
        dt = float(rng.uniform(0.05, 2.0)) if method == "dp" else random_dt(rng, n)
        max_sw = int(rng.integers(0, n + 1))
        r = cia_rounding(alpha, dt, max_sw, laws, method=method)
        best = brute_force(alpha, dt, max_sw, laws)
        assert count_switches(r.schedule.tolist()) <= max_sw
        assert r.deviation == pytest.approx(accumulated(alpha, r.schedule, dt, laws), abs=1e-12)
        assert r.deviation >= best - 1e-12
        if r.proven_optimal:
            proven += 1
            assert r.deviation == pytest.approx(best, rel=1e-9, abs=1e-12)
    assert proven >= 40   # instances this small are all solved to optimality


def test_the_dp_and_the_branch_and_bound_agree_where_both_prove_optimality():
    rng = np.random.default_rng(7)
    for _ in range(6):
        n = int(rng.integers(20, 60))
        alpha = random_alpha(rng, n)
        for max_sw in (1, 2, 3):
            dp = cia_rounding(alpha, 0.1, max_sw, method="dp")
            bnb = cia_rounding(alpha, 0.1, max_sw, method="bnb", node_limit=2_000_000)
            assert dp.proven_optimal and dp.method == "dp"
            if bnb.proven_optimal:
                assert dp.deviation == pytest.approx(bnb.deviation, rel=1e-9)
            else:
                assert dp.deviation <= bnb.deviation + 1e-12


def test_a_large_uniform_grid_is_solved_within_the_limit():
    """The size the bound command meets (N = 1000); only correctness is checked, not time."""
    rng = np.random.default_rng(8)
    alpha = random_alpha(rng, 1000)
    devs = []
    for max_sw in (5, 40):
        r = cia_rounding(alpha, 0.02, max_sw)
        assert count_switches(r.schedule.tolist()) <= max_sw
        assert r.deviation == pytest.approx(accumulated(alpha, r.schedule, 0.02), abs=1e-12)
        devs.append(r.deviation)
    assert devs[1] <= devs[0] < min(accumulated(alpha, np.full(1000, law), 0.02) for law in LAWS)


def test_solver_noise_below_the_clip_is_accepted():
    alpha = np.array([[1 + 5e-10, -5e-10, 0.0], [0.0, 0.2, 0.8]])
    assert sum_up_rounding(alpha, 1.0).tolist() == [1, 3]
    assert cia_rounding(alpha, 1.0, 1).switches <= 1


@pytest.mark.parametrize("alpha, dt, max_sw, laws, message", [
    ([0.2, 0.3, 0.5], 0.1, 1, LAWS, "2-D"),
    (np.ones((2, 3, 1)), 0.1, 1, LAWS, "2-D"),
    (np.zeros((0, 3)), 0.1, 1, LAWS, "non-empty"),
    ([[0.5, 0.6, -0.1]], 0.1, 1, LAWS, "negative entry -0.1 at interval 0, column 2"),
    ([[1.0, 0.0, 0.0], [0.5, np.nan, 0.5]], 0.1, 1, LAWS, "non-finite entry nan at interval 1, column 1"),
    ([[np.inf, 0.0, 0.0]], 0.1, 1, LAWS, "non-finite"),
    ([[1.0, 0.0, 0.0], [0.5, 0.4, 0.0]], 0.1, 1, LAWS, "row 1 sums to 0.9, not 1"),
    ([[1.0, 0.0, 0.0]], 0.1, -1, LAWS, "max_switches must be a non-negative integer, got -1"),
    ([[1.0, 0.0, 0.0]], 0.1, 1.5, LAWS, "max_switches must be a non-negative integer"),
    ([[1.0, 0.0, 0.0]], 0.1, 1, (1, 2), "one law per column of alpha: 3 column"),
    ([[1.0, 0.0, 0.0]], 0.1, 1, (1, 1, 2), "distinct"),
    ([[1.0, 0.0, 0.0]], [0.1, 0.2], 1, LAWS, "array of 1 interval lengths"),
    ([[1.0, 0.0, 0.0]], -0.1, 1, LAWS, "positive and finite"),
    ([[1.0, 0.0, 0.0]], np.nan, 1, LAWS, "positive and finite"),
])
def test_bad_input_names_the_problem(alpha, dt, max_sw, laws, message):
    with pytest.raises(ValueError, match=message):
        cia_rounding(alpha, dt, max_sw, laws)
    if not isinstance(max_sw, float) and max_sw >= 0:
        with pytest.raises(ValueError, match=message):
            sum_up_rounding(alpha, dt, laws)


def test_bad_schedules_and_methods_name_the_problem():
    alpha = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    with pytest.raises(ValueError, match="law 4, not one of"):
        deviation(alpha, [1, 4], 0.1)
    with pytest.raises(ValueError, match="one law per interval"):
        deviation(alpha, [1, 2, 3], 0.1)
    with pytest.raises(ValueError, match="method must be"):
        cia_rounding(alpha, 0.1, 1, method="greedy")
    with pytest.raises(ValueError, match="uniform grid"):
        cia_rounding(alpha, [0.1, 0.2], 1, method="dp")
