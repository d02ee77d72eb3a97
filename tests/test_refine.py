"""The compass search of one sequence (sctm_cosim.refine)."""

from __future__ import annotations

import random

import numpy as np
import pytest

from sctm_cosim import operators as ops

from sctm_cosim.refine import _apply, _compass_move_list, refine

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


def _every_compass_move(genes: list[int], step: int) -> list[list[int]]:
    """The compass neighbourhood built the plain way: every moved switch and moved inner run as a
    whole candidate, kept if it is new by its switch positions (what refine used before it
    built only the moves it samples)."""
    n = len(genes)
    sw = ops.switch_positions(genes)
    out, seen = [], set()

    def add(c: list[int]) -> None:
        key = tuple(ops.switch_positions(c))
        if c != genes and key not in seen:
            seen.add(key)
            out.append(c)

    for i, p in enumerate(sw):
        lo, hi = (sw[i - 1] + 1 if i else 1), (sw[i + 1] - 1 if i + 1 < len(sw) else n - 1)
        for d in (step, -step):
            new = min(hi, max(lo, p + d))
            if new != p:
                c = list(genes)
                c[min(p, new):max(p, new)] = [genes[p - 1] if new > p else genes[p]] * abs(new - p)
                add(c)
    bounds = [0, *sw, n]
    for j in range(1, len(bounds) - 2):
        a, b, left, right = bounds[j], bounds[j + 1], bounds[j - 1], bounds[j + 2]
        for d in (step, -step):
            if left < a + d and b + d < right:
                c = list(genes)
                c[a + d:b + d] = [genes[a]] * (b - a)
                if d > 0:
                    c[a:a + d] = [genes[a - 1]] * d
                else:
                    c[b + d:b] = [genes[b]] * (-d)
                add(c)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_compass_moves_are_every_distinct_neighbour_in_order(seed):
    """The moves refine samples from are the plain neighbourhood, in the same order (so the
    same rng draws pick the same candidates): chattering sequences, long runs, runs of one gene,
    steps longer than the runs."""
    rng = np.random.default_rng(seed)
    for _ in range(60):
        n = int(rng.integers(2, 300))
        kind = rng.integers(3)
        if kind == 0:
            genes = rng.integers(1, 4, n).tolist()
        else:
            genes = np.repeat(rng.integers(0, 4, n), rng.integers(1, 12 if kind == 1 else 80, n))[:n].tolist()
        for step in (1, 2, 4, 16, 64):
            built = [_apply(genes, m) for m in _compass_move_list(genes, step)]
            assert built == _every_compass_move(genes, step)
