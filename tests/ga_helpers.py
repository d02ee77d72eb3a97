"""Shared pieces of the GA tests: a reduced scenario, the paper's GA, result comparison (the
fixtures ``small`` and ``reference`` built from them are in conftest.py)."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np

from sctm_cosim.ga import GAResult, run_ga
from sctm_cosim.scenario import Scenario, Timing, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def small_scenario(**ga_changes) -> Scenario:
    """Case 1 cut to 3.2 s and 100 genes; GA population 12, elite 4, 4 generations by default."""
    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    settings = dict(population=12, elite=4, generations=4, checkpoint_every=1) | ga_changes
    return s.with_overrides(timing=Timing(3.2, 0.01, 0.01), gene_count=100,
                            weights=dataclasses.replace(s.weights, switch_sample=160),
                            ga=dataclasses.replace(s.ga, **settings))


def rows(result: GAResult) -> list[dict]:
    """Logbook rows without the wall-time column (the only one that differs between equal runs)."""
    return [{k: v for k, v in rec.items() if k != "wall"} for rec in result.logbook]


def same_result(a: GAResult, b: GAResult) -> None:
    """Two runs gave the same result: logbook, best, hall of fame and counters."""
    assert rows(a) == rows(b)
    assert np.array_equal(a.best_genes, b.best_genes)
    assert a.best == b.best
    assert [list(i) for i in a.hall_of_fame] == [list(i) for i in b.hall_of_fame]
    assert [i.fitness.values for i in a.hall_of_fame] == [i.fitness.values for i in b.hall_of_fame]
    assert (a.evaluations, a.failed, a.generations, a.seed, a.ga_generations, a.refine_evaluations) == \
        (b.evaluations, b.failed, b.generations, b.seed, b.ga_generations, b.refine_evaluations)


run_paper = functools.partial(run_ga, profile="paper")
"""``run_ga`` with the paper's GA (tests of the elitist generation, the loop, the back-ends)."""

