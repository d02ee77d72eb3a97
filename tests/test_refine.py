"""The compass search of one sequence (sctm_cosim.refine)."""

from __future__ import annotations

import random

import numpy as np
import pytest

from sctm_cosim import operators as ops

from sctm_cosim.refine import refine

from test_operators import _seq, from_runs  # noqa: E402


def _quadratic_evaluator(target: list[int], calls: list[int]):
    """A cheap fitness: distance of the switch positions to a target's (plus run-count mismatch)."""
    t = np.asarray(target)

    def evaluate_many(cands):
        calls.append(len(cands))
        return [float(np.sum(np.asarray(c) != t)) for c in cands]

    return evaluate_many


@pytest.mark.parametrize("budget", [1, 7, 50, 300])
def test_refine_never_worse_and_respects_budget(budget):
    start = from_runs([(1, 50), (3, 70), (1, 80)])
    target = from_runs([(1, 61), (3, 66), (1, 73)])
    calls: list[int] = []
    g, f, used = refine(start, _quadratic_evaluator(target, calls), budget, random.Random(1))
    f0 = float(np.sum(np.asarray(start) != np.asarray(target)))
    assert used == sum(calls) <= budget
    assert f <= f0 and len(g) == len(start) and set(g) <= set(ops.LAWS)
    assert f == float(np.sum(np.asarray(g) != np.asarray(target)))
    if budget >= 300:
        assert f == 0.0  # the compass search finds the shifted switches


def test_refine_with_known_fitness_and_zero_budget():
    start = _seq(5)
    calls: list[int] = []
    g, f, used = refine(start, _quadratic_evaluator(start, calls), 0, random.Random(0), fitness=3.0)
    assert (g, f, used) == (start, 3.0, 0) and calls == []


def test_refine_deterministic():
    start, target = _seq(1), _seq(2)
    r1 = refine(start, _quadratic_evaluator(target, []), 200, random.Random(9))
    r2 = refine(start, _quadratic_evaluator(target, []), 200, random.Random(9))
    assert r1 == r2
