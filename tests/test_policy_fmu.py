"""The switching policy inside PPRSCTM (issue #16, first part): the law it takes at each sample
instant is the numpy rule evaluation's on the FMU's own states; the outcome does not depend on
the communication step; a rule base it cannot evaluate is refused with the parameter's name."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from conftest import fmi2Error, fmi2OK
from numpy_policy import choose
from sctm_cosim.evaluation import fmu_start_values
from sctm_cosim.fmus import fmu_path
from sctm_cosim.policy.spec import INPUTS, Policy, Rule
from sctm_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
STATE = ["x", "y", "theta", "vx", "vy", "omega"]


def random_policy(seed: int, inference: str = "winner", n: int = 9, dwell: float = 0.0,
                  hysteresis: float = 0.0, inputs: tuple[str, ...] = INPUTS) -> Policy:
    rng = np.random.default_rng(seed)
    rules = tuple(Rule(k % 3 + 1, tuple(rng.normal(0, 0.4, 6)), tuple(rng.uniform(0.2, 1.5, 6))) for k in range(n))
    return Policy(rules, inputs, inference, hysteresis, dwell)


def simulate(policy: Policy, interval: float, t_end: float = 8.0, version: int = 2):
    s = load_scenario(ROOT / "scenarios" / "case1.toml").without_robustness()   # the FMU refuses a twin
    start = {**fmu_start_values(s), **policy.fmu_parameters()}
    return simulate_fmu(str(fmu_path("PPRSCTM", version) if version == 3 else fmu_path("PPRSCTM")),
                        start_values=start, stop_time=t_end, output_interval=interval,
                        output=[*STATE, "active_law", "switch_count", "sample_count"]), s


@pytest.mark.parametrize("seed, inference, dwell, hysteresis",
                         [(1, "winner", 0.0, 0.0), (2, "vote", 0.0, 0.0), (3, "winner", 0.05, 0.3), (4, "vote", 0.1, 1.0)])
def test_each_sample_s_law_is_the_rule_base_s_choice_at_that_state(seed, inference, dwell, hysteresis):
    policy = random_policy(seed, inference, dwell=dwell, hysteresis=hysteresis)
    res, s = simulate(policy, 0.01)
    goal = [*s.goal_q, *s.goal_qd]
    z = np.stack([res[n] for n in STATE], axis=1)
    laws, t = res["active_law"], res["time"]
    current, since, switches = 0, 0.0, 0
    for k in range(1, len(t)):   # the law in force over (t[k-1], t[k]] is chosen at t[k-1]
        law = choose(policy, z[k - 1], goal, current, t[k - 1] - since)
        if law != current:
            switches += current != 0
            current, since = law, t[k - 1]
        assert laws[k] == law, f"sample {k} (t = {t[k]:.2f})"
    assert res["switch_count"][-1] == switches >= 2   # the rule base switches, and counts like the input
    if dwell:
        changes = t[1:][np.diff(laws) != 0]
        assert np.all(np.diff(changes) >= dwell - 1e-9)


def test_the_outcome_does_not_depend_on_the_communication_step():
    policy = random_policy(5, "vote")
    finals = []
    for interval in (0.01, 0.07, 0.5, 8.0):
        res, _ = simulate(policy, interval)
        finals.append([res[n][-1] for n in [*STATE, "switch_count", "sample_count"]])
    assert all(f == finals[0] for f in finals), finals


def test_fmi3_runs_the_same_policy_bit_for_bit():
    policy = random_policy(6)
    a, _ = simulate(policy, 0.1)
    b, _ = simulate(policy, 0.1, version=3)
    for n in STATE:
        assert np.array_equal(a[n], b[n]), n


def test_a_policy_over_some_inputs_ignores_the_others():
    rules = random_policy(7).rules
    some = Policy(rules, ("e_x", "e_theta"), "winner")
    wild = Policy(tuple(Rule(r.law, (r.centre[0], 1e3, r.centre[2], -1e3, 1e3, 5.0), r.width) for r in rules),
                  ("e_x", "e_theta"), "winner")
    a, _ = simulate(some, 0.5)
    b, _ = simulate(wild, 0.5)
    assert np.array_equal(a["theta"], b["theta"]) and np.array_equal(a["active_law"], b["active_law"])


BAD = [
    ({"policy_rules": 2, "policy_width[2,3]": 0.0}, ["policy_width[2,3]", "e_theta", "> 0"]),
    ({"policy_rules": 1, **{f"policy_use[{i}]": False for i in range(1, 7)}}, ["uses no input"]),
    ({"policy_rules": 1, "policy_centre[1,1]": math.nan}, ["policy_centre"]),
    ({"policy_rules": 13}, ["'policy_rules' = 13 is outside its range"]),
    ({"policy_rules": 1, "policy_law[1]": 4}, ["'policy_law[1]' = 4 is outside its range"]),
    ({"policy_rules": 1, "twin_eps": 1e-6}, ["twin_eps", "not supported"]),
    ({"policy_rules": 1, "sample_period": 0.0}, ["needs sample_period > 0"]),
]


@pytest.mark.parametrize("change, words", BAD, ids=[w[0] for _, w in BAD])
def test_a_rule_base_that_cannot_be_evaluated_is_refused_by_name(sctm, change, words):
    with sctm.instantiate() as inst:
        assert inst.setup({"policy_rules": 1}) == fmi2OK, inst.take_log()
    with sctm.instantiate() as inst:
        assert inst.setup(change) == fmi2Error
        log = inst.take_log()
        for w in words:
            assert w in log, log


def test_the_native_episode_is_the_fmu_s_run_bit_for_bit(native):
    """The training's native episode (libsctm_native) against PPRSCTM driven like any candidate:
    the same eq. (30), penalised samples and final state, on Case 1 with its obstacle."""
    from sctm_cosim.evaluation import Evaluator

    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    for seed, inference in ((8, "winner"), (9, "vote")):
        policy = random_policy(seed, inference, dwell=0.03, hysteresis=0.1)
        fitness, collisions, switches, final = native.NativeEvaluator(s).policy_episode(policy)
        with Evaluator(s.without_robustness(), prefix_reuse=False) as ev:   # the FMU refuses a twin
            ev.start_values = ev.start_values | policy.fmu_parameters()
            e = ev.evaluate(np.ones(s.gene_count, dtype=np.int64))   # the input is not read
        assert (fitness, collisions, tuple(final)) == (e.total, e.collisions, tuple(e.final_state))
        assert switches > 2


def test_a_policy_runs_without_the_scenario_s_twin():
    """The shipped Case 1 ranks the GA's schedules with the twin, which replays the input's law
    and which PPRSCTM refuses beside a policy: an Evaluator given a policy leaves it out (and the
    guards), and runs exactly as on the scenario without them."""
    from sctm_cosim.evaluation import Evaluator

    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    assert s.penalty.twin_eps > 0
    policy, genes = random_policy(5), np.ones(s.gene_count, dtype=np.int64)
    with Evaluator(s, policy=policy) as ev:
        mine = ev.evaluate(genes)
        assert ev.scenario.penalty.twin_eps == 0.0 and ev.start_values["twin_eps"] == 0.0
    with Evaluator(s.without_robustness(), policy=policy) as ev:
        plain = ev.evaluate(genes)
    assert mine.ok and mine == plain and mine.sensitivity is None and mine.switches >= 1
