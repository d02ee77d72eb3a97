"""Issue #15, first part: PPRSCTM reports what an energy and chattering objective needs, as
running sums like eq. (30)'s (effort_sum, energy_sum, saturated_time, switch_count), checked
against the trajectory and against the independent numpy model of the laws."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import numpy_model as nm
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def scenario(case: str) -> Scenario:
    return load_scenario(ROOT / "scenarios" / f"{case}.toml")


def sequences(s: Scenario) -> list[np.ndarray]:
    n = s.gene_count
    rng = np.random.default_rng(15)
    return [rng.integers(1, 4, n), np.repeat(rng.integers(0, 4, 20), n // 20),
            np.r_[np.full(n // 2, 3), np.full(n - n // 2, 1)], np.full(n, 2), np.zeros(n, dtype=int)]


def servo(s: Scenario) -> nm.Servo:
    c = s.controller
    return nm.Servo(Kp=c.Kp, Kv=c.Kv, goal=(*s.goal_q, *s.goal_qd), f_max=c.f_max, det_min=c.det_min,
                    dls_lambda=tuple(c.dls_lambda), dls_sigma=c.dls_sigma, smooth_limit=c.smooth_limit)


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_the_sums_are_those_of_the_trajectory_s_sample_rows(case):
    """effort = sum T (fx^2 + fy^2), energy = sum T (|fx vx| + |fy vy|) over the sample rows of
    simulate's trajectory; saturated_time = T x the sample rows whose step hit the limit;
    switch_count = the law changes of the genes, as Evaluation.switches counts them."""
    s = scenario(case)
    T = s.timing.sample_period
    with Evaluator(s, energy=True) as ev:
        for genes in sequences(s):
            e, tr = ev.evaluate(genes), ev.simulate(genes)
            m = tr.sample
            fx, fy, vx, vy = tr.forces[m, 0], tr.forces[m, 1], tr.states[m, 3], tr.states[m, 4]
            assert e.effort == pytest.approx(T * np.sum(fx**2 + fy**2), rel=1e-12, abs=1e-12)
            assert e.energy == pytest.approx(T * np.sum(np.abs(fx * vx) + np.abs(fy * vy)), rel=1e-12, abs=1e-12)
            assert e.saturated_time == pytest.approx(T * np.count_nonzero(tr.saturated[m]), abs=1e-9)
            assert e.switches == int(np.count_nonzero(np.diff(genes)))
            assert ev.evaluate(genes) == e   # reset between candidates: the sums start from 0


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_the_effort_agrees_with_the_numpy_model_of_the_laws(case):
    """The forces at the sample states recomputed by tests/numpy_model.py (eq. 6-7 with the
    scenario's damping and limit, written from the paper): the same effort and energy."""
    s = scenario(case)
    robot, sv, T = nm.Robot(**dataclasses.asdict(s.robot)), servo(s), s.timing.sample_period
    genes = sequences(s)[0]
    with Evaluator(s, energy=True) as ev:
        e, tr = ev.evaluate(genes), ev.simulate(genes)
    rows = np.flatnonzero(tr.sample)
    F = np.array([nm.law_force(robot, sv, tr.states[i], int(tr.law[i])) for i in rows])
    v = tr.states[rows, 3:5]
    assert e.effort == pytest.approx(T * np.sum(F**2), rel=1e-9)
    assert e.energy == pytest.approx(T * np.sum(np.abs(F * v)), rel=1e-9)


def test_the_sums_change_nothing_else_and_are_off_by_default():
    """With the sums on, eq. (30) and the final state are bit for bit the same; off, they are
    None (the GA's evaluations do not pay for them)."""
    s = scenario("case1")
    genes = sequences(s)[0]
    with Evaluator(s) as plain, Evaluator(s, energy=True) as summed:
        a, b = plain.evaluate(genes), summed.evaluate(genes)
    assert a.effort is a.energy is a.saturated_time is None
    assert (a.total, a.tracking, a.penalty, a.final_state, a.collisions) == \
        (b.total, b.tracking, b.penalty, b.final_state, b.collisions)
    assert b.effort > 0 and b.energy > 0


def test_actuators_off_spend_nothing_and_never_switch():
    s = scenario("case2")
    with Evaluator(s, energy=True) as ev:
        e = ev.evaluate(np.zeros(s.gene_count, dtype=int))
    assert (e.effort, e.energy, e.saturated_time, e.switches) == (0.0, 0.0, 0.0, 0)


def test_summary_json_reports_them(tmp_path):
    import json

    from sctm_cosim.cli import main

    from cli_helpers import write_small_scenario

    small = write_small_scenario(tmp_path)
    out = tmp_path / "sim"
    seq = tmp_path / "seq.txt"
    genes = np.random.default_rng(4).integers(1, 4, 100)
    seq.write_text("\n".join(map(str, genes)) + "\n")
    assert main(["simulate", str(small), "--sequence", str(seq), "--out", str(out), "--quiet", "--json"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    with Evaluator(load_scenario(small), energy=True) as ev:
        e = ev.evaluate(genes)
    assert summary["effort_sum"] == e.effort and summary["energy_sum"] == e.energy
    assert summary["saturated_time"] == e.saturated_time and summary["switches"] == e.switches
