"""Every score in one place (sctm_cosim.scores): eq. (30) from the running sums against the
numpy reference on a simulated trajectory, and the rankings built on it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sctm_cosim.evaluation import Evaluation, Evaluator
from sctm_cosim.scenario import load_scenario
from sctm_cosim.scores import (COLLISION_WEIGHT, DEPTH_FACTOR, FAILED_FITNESS, FINAL_TOLERANCE, FINAL_WEIGHT,
                               fitness_of, refine_objective, selection_score, weighted_sums)

from numpy_fitness import reference_fitness  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _evaluation(total: float = 10.0, collisions: int = 0, final_state=(0.0,) * 6, error=None,
                depth: float = 0.0) -> Evaluation:
    return Evaluation(total, total, 0.0, collisions, tuple(final_state), 3, error, depth=depth)


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_eq30_from_the_running_sums_is_the_numpy_reference_on_the_trajectory(case: str):
    """The FMU's sums weighted by ``weighted_sums`` equal eq. (30) computed in numpy from the
    states at the sample instants of the same run."""
    scenario = load_scenario(ROOT / "scenarios" / f"{case}.toml")
    genes = np.random.default_rng(4).integers(1, 4, scenario.gene_count)
    with Evaluator(scenario) as ev:
        evaluation = ev.evaluate(genes)
        traj = ev.simulate(genes)
    ref = reference_fitness(traj.states[traj.sample], scenario)
    assert evaluation.total == pytest.approx(ref["total"], rel=1e-9)
    assert evaluation.tracking == pytest.approx(ref["tracking"], rel=1e-9)
    assert evaluation.penalty == pytest.approx(ref["penalty"], rel=1e-12, abs=0)
    assert evaluation.collisions == ref["collisions"] > 0
    # the graded penalty: the FMU's form of eq. (29) in the ellipse's frame against the conic
    assert 0.0 < evaluation.depth <= ref["penalty"] / scenario.penalty.zeta
    assert evaluation.depth == pytest.approx(ref["depth"], rel=1e-9)


def test_weighted_sums_switch_the_weights_where_they_are_read():
    before = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    end = [2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 9.0]
    w, w_star = (1.0,) * 6, (10.0,) * 6
    total, tracking, penalty = weighted_sums(before, end, w, w_star, zeta=100.0)
    assert penalty == 900.0
    assert tracking == sum(before[:6]) + 10.0 * sum(e - b for e, b in zip(end[:6], before[:6]))
    assert total == tracking + penalty


def test_a_failed_or_non_finite_evaluation_gets_the_worst_fitness_everywhere():
    for bad in (_evaluation(error="fmi2DoStep failed"), _evaluation(total=math.nan), _evaluation(total=math.inf)):
        assert fitness_of(bad) == selection_score(bad) == refine_objective(bad, (0.0,) * 6) == FAILED_FITNESS
    assert refine_objective(_evaluation(final_state=(math.nan,) * 6), (0.0,) * 6) == FAILED_FITNESS


def test_collisions_rank_after_every_collision_free_sequence():
    assert selection_score(_evaluation(10.0, collisions=3)) == 10.0 + 3 * COLLISION_WEIGHT
    assert selection_score(_evaluation(10.0, collisions=3, depth=0.5)) == 10.0 + (3 + 0.5 * DEPTH_FACTOR) * COLLISION_WEIGHT
    assert selection_score(_evaluation(1e6, collisions=0)) < selection_score(_evaluation(1.0, collisions=1,
                                                                                         depth=1e-9))


def test_among_equal_collision_counts_the_shallower_pass_ranks_first():
    deep, shallow = _evaluation(1.0, collisions=5, depth=3.0), _evaluation(1e5, collisions=5, depth=0.2)
    assert selection_score(shallow) < selection_score(deep)


def test_the_refinement_objective_costs_only_final_errors_beyond_the_tolerance():
    goal = (0.0,) * 6
    inside = _evaluation(final_state=(FINAL_TOLERANCE * 0.99, -FINAL_TOLERANCE, 0, 0, 0, 0))
    assert refine_objective(inside, goal) == selection_score(inside)
    outside = _evaluation(final_state=(FINAL_TOLERANCE + 1e-3, 0, 0, 0, 0, -(FINAL_TOLERANCE + 2e-3)))
    excess = (1e-3) ** 2 + (2e-3) ** 2
    assert refine_objective(outside, goal) == pytest.approx(selection_score(outside) + FINAL_WEIGHT * excess,
                                                            rel=1e-12)
