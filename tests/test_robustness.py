"""PPRSCTM's robustness measures (docs/FIDELITY.md): the fragile-use count (det_guard,
swing_guard) and the twin (twin_eps, twin_deviation), through the Evaluator, checked against
invariants and against independent re-simulations; and their place in the "sctm" ranking."""

from __future__ import annotations

import dataclasses
import math
import numpy as np
import pytest

from sctm_cosim.convergence import TOLERANCE, FinalStateCheck, check_convergence, variants
from sctm_cosim.evaluation import Evaluator, fmu_start_values
from sctm_cosim.ga.pick import pick_converged, trail_sample
from sctm_cosim.ga.toolbox import individual
from sctm_cosim.scenario import ScenarioError, parse_scenario
from sctm_cosim.scores import (COLLISION_WEIGHT, FRAGILE_WEIGHT, SENSITIVE_WEIGHT, SENSITIVITY_LIMIT,
                               selection_score, sensitivity_penalty)

def with_guards(scenario, **guards):
    return scenario.with_overrides(penalty=dataclasses.replace(scenario.penalty, **guards))


def held(scenario, law: int) -> np.ndarray:
    return np.full(scenario.gene_count, law, dtype=np.int64)


def evaluate(scenario, genes):
    with Evaluator(scenario) as ev:
        return ev.evaluate(genes)


# ------------------------------------------------------------------ the fragile-use count

def test_guards_off_count_nothing(case2):
    e = evaluate(with_guards(case2, det_guard=0.0, swing_guard=0.0, twin_eps=0.0), held(case2, 2))
    assert e.fragile == 0 and e.sensitivity is None


def test_a_det_guard_above_every_det_counts_every_sample(case1):
    """No law's |det(Mc)| reaches 1e6, so every sample under a law is fragile use."""
    s = with_guards(case1, det_guard=1e6, swing_guard=0.0)
    assert evaluate(s, held(case1, 3)).fragile == case1.timing.n_samples


def test_law_1_never_comes_near_its_det_guard(case1):
    """Law 1's |det(Mc)| stays within 0.54..0.60 whatever the pose: 0.5 counts nothing, 0.61 all."""
    assert evaluate(with_guards(case1, det_guard=0.5, swing_guard=0.0), held(case1, 1)).fragile == 0
    assert evaluate(with_guards(case1, det_guard=0.61, swing_guard=0.0), held(case1, 1)).fragile == \
        case1.timing.n_samples


def test_a_force_never_swings_over_twice_its_limit(case2):
    """Each force lies in [-f_max, f_max], so a swing over 2 f_max is impossible; a swing over 0 N
    is most samples of a moving law (not those where both forces stay clipped)."""
    genes = np.array([2, 3] * (case2.gene_count // 2), dtype=np.int64)
    f_max = case2.controller.f_max
    assert evaluate(with_guards(case2, det_guard=0.0, swing_guard=2.0 * f_max), genes).fragile == 0
    assert evaluate(with_guards(case2, det_guard=0.0, swing_guard=1e-12), genes).fragile > 0.5 * case2.timing.n_samples


def test_actuators_off_is_never_fragile(case1):
    s = with_guards(case1, det_guard=1e6, swing_guard=1e-12)
    assert evaluate(s, held(case1, 0)).fragile == 0


def test_law_2_through_its_singularity_is_fragile_and_law_1_is_not(case2_exact):
    """Case 2 starts at theta = 0, law 2's singularity: guards of 0.22 and 50 N count law 2 held
    from there (the exact law), not law 1 held."""
    s = with_guards(case2_exact, det_guard=0.22, swing_guard=50.0)
    assert evaluate(s, held(s, 2)).fragile > 0
    assert evaluate(s, held(s, 1)).fragile == 0


# ------------------------------------------------------------------ the twin

def test_the_twin_is_the_start_variant_at_twice_the_step(case1):
    """One law held is one communication step, so the twin's RK4 grid is that of an evaluation
    at twice the step whose samples fall on it: its final deviation is the distance of
    convergence's start+ variant (the same signs and offset) at step 2h from the nominal at h,
    computed here by two separate evaluations."""
    s = with_guards(case1, twin_eps=1e-6)
    genes = held(case1, 1)
    plain = s.without_robustness()
    nominal = evaluate(plain, genes)
    start_plus = dict((name, v) for name, _, v in variants(plain))["start+"]
    with Evaluator(start_plus) as ev:
        h = plain.timing.integrator_step
        ev.start_values = {**ev.start_values, "step_size": 2 * h, "sample_period": 2 * h}
        ev.n_samples = plain.timing.n_samples // 2
        moved = ev.evaluate(genes)
    expected = float(np.max(np.abs(np.subtract(moved.final_state, nominal.final_state))))
    twin = evaluate(s, genes)
    assert twin.final_state == nominal.final_state          # the twin never touches the state
    assert twin.sensitivity == pytest.approx(expected, rel=1e-6, abs=1e-15)
    assert 0.0 < twin.sensitivity < SENSITIVITY_LIMIT


def test_the_twin_sees_a_step_sensitive_schedule(case2_exact):
    """Law 2 alternating with law 3 from the singular start (the exact law): the check finds
    metres between the steps, and the twin (another step grid, another start) is far off too."""
    case2 = case2_exact
    genes = np.array([2, 3] * (case2.gene_count // 2), dtype=np.int64)
    twin = evaluate(with_guards(case2, twin_eps=1e-6), genes)
    assert twin.sensitivity > 1e3 * SENSITIVITY_LIMIT


def test_the_twin_agrees_with_the_check_on_a_converged_switching_schedule(case1):
    genes = np.array([3] * 100 + [1] * (case1.gene_count - 100), dtype=np.int64)
    report = check_convergence(case1, genes)
    assert report.converged
    twin = evaluate(with_guards(case1, twin_eps=1e-6), genes)
    assert twin.sensitivity <= TOLERANCE


def test_the_twin_costs_nothing_to_the_cost_sums(case2):
    """eq. (30) and every count are those of the evaluation without twin or guards."""
    genes = np.array([1, 3, 3, 2] * (case2.gene_count // 4), dtype=np.int64)
    a = evaluate(case2.without_robustness(), genes)
    b = evaluate(with_guards(case2, twin_eps=1e-6, det_guard=0.3, swing_guard=20.0), genes)
    assert (a.total, a.tracking, a.penalty, a.collisions, a.final_state) == \
           (b.total, b.tracking, b.penalty, b.collisions, b.final_state)


# ------------------------------------------------------------------ scenario fields

@pytest.mark.parametrize("key, value", [("det_guard", -0.1), ("swing_guard", math.inf),
                                        ("twin_eps", "1e-6")])
def test_a_bad_guard_names_the_field(case1, key, value):
    data = case1.to_dict()
    data["penalty"][key] = value
    with pytest.raises(ScenarioError, match=f"penalty.{key}"):
        parse_scenario(data, "test.toml")


def test_a_twin_offset_the_fmu_refuses_is_refused_by_the_scenario(case1):
    data = case1.to_dict()
    data["penalty"]["twin_eps"] = 0.5
    with pytest.raises(ScenarioError, match="penalty.twin_eps"):
        parse_scenario(data, "test.toml")


def test_the_guards_are_optional_and_default_off(case1):
    data = case1.to_dict()
    for key in ("det_guard", "swing_guard", "twin_eps"):
        del data["penalty"][key]
    p = parse_scenario(data, "test.toml").penalty
    assert (p.det_guard, p.swing_guard, p.twin_eps) == (0.0, 0.0, 0.0)


# ------------------------------------------------------------------ the ranking

def test_sensitivity_penalty_is_zero_below_the_limit_and_a_weight_per_decade():
    assert sensitivity_penalty(None) == 0.0
    assert sensitivity_penalty(0.0) == 0.0
    assert sensitivity_penalty(SENSITIVITY_LIMIT) == 0.0
    assert sensitivity_penalty(10 * SENSITIVITY_LIMIT) == pytest.approx(SENSITIVE_WEIGHT)
    assert sensitivity_penalty(1e3 * SENSITIVITY_LIMIT) == pytest.approx(3 * SENSITIVE_WEIGHT)
    assert sensitivity_penalty(math.nan) >= sensitivity_penalty(1e30) > 0


def test_a_robust_sequence_ranks_before_a_fragile_or_sensitive_one(case1):
    e = evaluate(case1, held(case1, 1))
    robust = dataclasses.replace(e, total=5e4, collisions=0, depth=0.0, fragile=0,
                                 sensitivity=SENSITIVITY_LIMIT / 2)
    fragile = dataclasses.replace(robust, total=1e4, fragile=1)
    sensitive = dataclasses.replace(robust, total=1e4, sensitivity=1.0)
    colliding = dataclasses.replace(robust, collisions=1)
    assert selection_score(robust) < selection_score(fragile)
    assert selection_score(robust) < selection_score(sensitive)
    assert selection_score(fragile) - fragile.total == pytest.approx(FRAGILE_WEIGHT)
    assert FRAGILE_WEIGHT < COLLISION_WEIGHT
    assert selection_score(colliding) - robust.total == pytest.approx(COLLISION_WEIGHT)


# ------------------------------------------------------------------ the final pick

def test_the_final_state_check_agrees_with_the_full_check(case1, case2):
    converged = np.array([3] * 100 + [1] * (case1.gene_count - 100), dtype=np.int64)
    sensitive = np.array([2, 3] * (case2.gene_count // 2), dtype=np.int64)
    with FinalStateCheck(case1) as check:
        assert check.passes(converged) == check_convergence(case1, converged).converged is True
    with FinalStateCheck(case2) as check:
        assert check.passes(sensitive) == check_convergence(case2, sensitive).converged is False


def test_the_pick_skips_a_better_sequence_that_does_not_converge(case2):
    """Law 2 alternating with law 3 from the singular start, ranked first by a doctored fitness,
    is passed over for law 1 held, which converges."""
    sensitive = np.array([2, 3] * (case2.gene_count // 2), dtype=np.int64)
    steady = held(case2, 1)
    with Evaluator(case2) as ev:
        goal = (*case2.goal_q, *case2.goal_qd)
        a = individual(sensitive, dataclasses.replace(ev.evaluate(sensitive), total=0.0, tracking=0.0,
                                                      penalty=0.0, collisions=0, final_state=goal),
                       selection_score)
        b = individual(steady, ev.evaluate(steady), selection_score)
    picked, checked = pick_converged(case2, [a, b, a])
    assert list(picked) == list(steady) and checked == 2
    none, checked = pick_converged(case2, [a])
    assert none is None and checked == 1


def test_the_trail_offered_to_the_pick_is_newest_first_and_reaches_back_to_the_oldest():
    assert trail_sample([]) == [] and trail_sample(["a", "b"]) == ["b", "a"]
    trail = list(range(100))
    sample = trail_sample(trail, limit=16)
    assert len(sample) == 16 and sample[0] == 99 and sample[-1] == 0
    assert sample == sorted(sample, reverse=True) and len(set(sample)) == 16
    assert max(a - b for a, b in zip(sample, sample[1:])) <= 7   # evenly spread, not bunched
    assert trail_sample(list(range(17)), limit=16)[0] == 16


# ------------------------------------------------------------------ the damped-everywhere law

@pytest.mark.parametrize("value", [[0.0, -0.1, 0.0], [10.5, 0.0, 0.0], [0.0, 0.0, math.nan], ["0.1", 0.0, 0.0],
                                   0.1, [0.1, 0.1]])
def test_a_bad_dls_lambda_names_the_field(case1, value):
    data = case1.to_dict()
    data["controller"]["dls_lambda"] = value
    with pytest.raises(ScenarioError, match="controller.dls_lambda"):
        parse_scenario(data, "test.toml")


def test_dls_lambda_is_optional_round_trips_and_reaches_the_fmu(case1):
    """Absent: 0 for every law, the exact law (and to_dict leaves it out, so older scenario
    files and their run folders stay the same); set: kept by to_dict and passed per law as
    dls_lambda[k]."""
    data = case1.to_dict()
    del data["controller"]["dls_lambda"]
    exact = parse_scenario(data, "test.toml")
    assert exact.controller.dls_lambda == (0.0, 0.0, 0.0) and "dls_lambda" not in exact.to_dict()["controller"]
    data["controller"]["dls_lambda"] = [0.0, 0.1, 0.2]
    s = parse_scenario(data, "test.toml")
    assert s.controller.dls_lambda == (0.0, 0.1, 0.2) == parse_scenario(s.to_dict()).controller.dls_lambda
    assert [fmu_start_values(s)[f"dls_lambda[{k}]"] for k in (1, 2, 3)] == [0.0, 0.1, 0.2]
    assert [fmu_start_values(exact)[f"dls_lambda[{k}]"] for k in (1, 2, 3)] == [0.0, 0.0, 0.0]


def test_the_damped_everywhere_law_changes_the_run_and_removes_the_jump(case2_exact):
    """Law 2 held from Case 2's start (theta = 0, its singularity): the exact law's x force
    jumps between the limits from one sample to the next, the law damped everywhere (with the
    clip still) does not (its largest jump is under a quarter of the range), and the two
    trajectories differ."""
    case2 = case2_exact
    genes = held(case2, 2)
    damped = dataclasses.replace(case2, controller=dataclasses.replace(case2.controller, dls_lambda=(0.1, 0.1, 0.1)))
    jumps = {}
    for name, s in (("exact", case2), ("damped", damped)):
        with Evaluator(s) as ev:
            tr = ev.simulate(genes)
        jumps[name] = (np.abs(np.diff(tr.forces[:, 0])).max(), tr.states[-1])
    f_max = case2.controller.f_max
    assert jumps["exact"][0] > f_max and jumps["damped"][0] < 0.5 * f_max
    assert np.abs(jumps["exact"][1] - jumps["damped"][1]).max() > 1e-3
