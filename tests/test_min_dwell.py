"""Issue #15: a minimum dwell time between switches (`[genes] min_dwell`), a hardware limit on
chattering: PPRSCTM refuses a switch that comes sooner, and every profile returns schedules that
honour it (the evaluator runs the held schedule)."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sctm_cosim.dwell import hold_min_dwell
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.ga import run_ga
from sctm_cosim.scenario import ScenarioError, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]


def runs(genes: np.ndarray) -> list[int]:
    """The lengths of the runs of equal genes."""
    edges = np.flatnonzero(np.diff(genes)) + 1
    return np.diff(np.r_[0, edges, len(genes)]).tolist()


@settings(max_examples=300, deadline=None)
@given(st.lists(st.integers(0, 3), min_size=1, max_size=200), st.integers(0, 12))
def test_held_schedules_keep_every_law_long_enough(genes, m):
    g = np.array(genes)
    held = hold_min_dwell(g, m)
    assert held.shape == g.shape and set(held.tolist()) <= set(g.tolist())
    assert all(length >= m for length in runs(held)[:-1])      # the last run ends with the horizon
    np.testing.assert_array_equal(hold_min_dwell(held, m), held)   # idempotent
    if all(length >= m for length in runs(g)[:-1]):
        np.testing.assert_array_equal(held, g)                   # nothing to hold: unchanged


def _switch_after(sctm, first: float, min_dwell: float):
    """Law 1 for ``first`` s, then law 2 for a step: the doStep's status and the FMU's log."""
    with sctm.instantiate() as inst:
        inst.ok_setup({"min_dwell": min_dwell, "controller": 1})
        inst.ok(inst.do_step(0.0, first), "doStep")
        inst.set({"controller": 2})
        status = inst.do_step(first, 0.01)
        return status, inst.take_log()


def test_the_fmu_refuses_a_switch_before_min_dwell(sctm):
    status, log = _switch_after(sctm, 0.05, 0.1)
    assert status == 3 and "min_dwell = 0.1 s" in log and "law 2 follows law 1" in log
    status, _ = _switch_after(sctm, 0.1, 0.1)
    assert status == 0
    status, _ = _switch_after(sctm, 0.05, 0.0)   # 0: no limit
    assert status == 0


def small(min_dwell: float):
    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    data = s.with_overrides(timing=dataclasses.replace(s.timing, t_end=3.2), gene_count=100,
                            weights=dataclasses.replace(s.weights, switch_sample=160),
                            ga=dataclasses.replace(s.ga, population=12, elite=4)).to_dict()
    data["genes"]["min_dwell"] = min_dwell
    return parse_scenario(data, "dwell.toml")


def test_the_scenario_field_is_checked_and_kept():
    s = small(0.2)
    assert s.min_dwell == 0.2 and s.min_dwell_genes == 7   # genes of 0.032 s
    assert parse_scenario(tomllib.loads(s.to_toml())) == s
    for bad, words in ((-0.1, "in [0, t_end"), (10.0, "in [0, t_end = 3.2]"), ("x", "must be a number")):
        with pytest.raises(ScenarioError, match="genes.min_dwell") as info:
            small(bad)  # type: ignore[arg-type]
        assert words in str(info.value)


def test_the_evaluator_runs_the_held_schedule():
    s = small(0.2)
    raw = np.random.default_rng(5).integers(1, 4, s.gene_count)   # switches every 1.5 genes on average
    held = hold_min_dwell(raw, s.min_dwell_genes)
    with Evaluator(s, energy=True) as ev:
        a, b = ev.evaluate(raw), ev.evaluate(held)
    assert a.ok and a == b   # the FMU (min_dwell set) accepted it
    assert a.switches == len(runs(held)) - 1 < len(runs(raw)) - 1


@pytest.mark.parametrize("profile", ["quick", "paper", "sctm", "pareto"])
def test_every_profile_returns_a_schedule_that_honours_it(profile):
    s = small(0.2)
    result = run_ga(s, generations=2, seed=3, profile=profile)
    assert all(length >= 7 for length in runs(result.best_genes)[:-1])
    with Evaluator(s) as ev:
        e = ev.evaluate(result.best_genes)
    assert e.ok and e.total == result.best.total
