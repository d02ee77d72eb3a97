"""The paper's GA (sctm_cosim.ga.elitist): its generation against DEAP's operators, elites,
failed candidates, reproducibility.

All tests use a reduced Case 1 (3.2 s, 100 genes, population 12, elite 4) so a
generation takes milliseconds.
"""

from __future__ import annotations


import math
import random

import numpy as np
import pytest

from sctm_cosim.evaluation import FAILED_FITNESS, Evaluation, Evaluator
from sctm_cosim.ga import LOGBOOK_HEADER, AllCandidatesFailed, GAResult, make_toolbox

# These tests are about the paper's elitist generation (and its checkpoints and back-ends);
# the default profile, "sctm", has tests of its own in test_ga_sctm.py.
from sctm_cosim.scenario import Scenario

from ga_helpers import rows, same_result, small_scenario  # noqa: E402
from ga_helpers import run_paper as run_ga  # noqa: E402


# --------------------------------------------------------------------------- evolution


def test_short_ga_lowers_the_best_fitness():
    s = small_scenario(mutation_rate=0.05, generations=8)
    for seed in (1, 2, 3):
        result = run_ga(s, seed=seed)
        best = result.logbook.select("min")
        assert best[-1] < best[0], f"seed {seed}: {best}"
        assert all(b2 <= b1 for b1, b2 in zip(best, best[1:])), "elitism: the best never gets worse"
        assert result.best.total == best[-1]
        assert result.best.ok and math.isfinite(result.best.total)


def test_result_fields_and_logbook(small: Scenario, reference: GAResult):
    r = reference
    assert list(r.logbook.header) == list(LOGBOOK_HEADER)
    assert r.logbook.select("gen") == [0, 1, 2, 3, 4]
    assert r.generations == 4 and r.seed == 7
    assert r.best_genes.dtype == np.int8 and r.best_genes.shape == (100,)
    assert set(np.unique(r.best_genes)) <= {1, 2, 3}
    assert r.failed == 0 and r.logbook.select("failed") == [0] * 5
    assert r.wall_time == pytest.approx(sum(r.logbook.select("wall")))
    with Evaluator(small.without_robustness()) as ev:   # the paper profile ranks without the twin
        assert ev.evaluate(r.best_genes) == r.best
    assert r.hall_of_fame[0].fitness.values[0] == r.best.total
    assert r.logbook.select("best_collisions")[-1] == r.best.collisions
    for rec in r.logbook:
        assert rec["min"] <= rec["avg"] <= rec["max"]


def test_same_seed_same_result_and_different_seeds_differ(small: Scenario, reference: GAResult):
    same_result(reference, run_ga(small, seed=7))
    other = run_ga(small, seed=8)
    assert rows(other) != rows(reference)
    assert not np.array_equal(other.best_genes, reference.best_genes)


def test_default_seed_is_the_scenarios(small: Scenario):
    assert run_ga(small, generations=1).seed == small.ga.seed
    same_result(run_ga(small, generations=1), run_ga(small, generations=1, seed=small.ga.seed))


def test_global_random_is_neither_used_nor_consulted(small: Scenario, reference: GAResult):
    random.seed(12345)
    before = random.getstate()
    result = run_ga(small, seed=7)
    assert random.getstate() == before, "run_ga drew from the global random module"
    same_result(result, reference)
    random.seed(999)
    same_result(run_ga(small, seed=7), reference)


def test_elites_are_not_reevaluated(small: Scenario, reference: GAResult, monkeypatch):
    calls = []
    original = Evaluator.evaluate

    def counting(self, genes):
        calls.append(1)
        return original(self, genes)

    monkeypatch.setattr(Evaluator, "evaluate", counting)
    result = run_ga(small, seed=7)
    pop, elite = small.ga.population, small.ga.elite
    assert len(calls) == pop + 4 * (pop - elite)
    assert result.logbook.select("nevals") == [pop] + [pop - elite] * 4
    assert result.evaluations == len(calls)
    same_result(result, reference)


def test_failed_candidates_get_the_worst_fitness_and_are_counted(small: Scenario, monkeypatch):
    original = Evaluator.evaluate

    def sometimes_failing(self, genes):
        if int(genes[0]) == 3:  # a third of the candidates "crash"
            return Evaluation(FAILED_FITNESS, FAILED_FITNESS, FAILED_FITNESS, 0, (math.nan,) * 6, 0,
                              error="fmi2DoStep: simulated failure")
        return original(self, genes)

    monkeypatch.setattr(Evaluator, "evaluate", sometimes_failing)
    result = run_ga(small, seed=7)
    failed = result.logbook.select("failed")
    assert failed[0] > 0 and sum(failed) == result.failed
    assert result.best.ok and result.best_genes[0] != 3
    for rec in result.logbook:
        assert math.isfinite(rec["min"]) and math.isfinite(rec["avg"]) and math.isfinite(rec["max"])
    # failed ones are the worst: never among the elite while finite ones exist
    for ind in result.hall_of_fame:
        assert ind.evaluation.ok


def test_all_failed_generation_is_recorded(small: Scenario, monkeypatch):
    """Generation 1's children all fail: the logbook row says so (min inf, avg and max nan) and
    the elites carry the run.  All of generation 0 failing stops the run (AllCandidatesFailed)."""
    real, calls = Evaluator.evaluate, [0]

    def failing_after_generation_0(self, genes):
        calls[0] += 1
        if calls[0] <= 12:
            return real(self, genes)
        return Evaluation(FAILED_FITNESS, FAILED_FITNESS, FAILED_FITNESS, 0, (math.nan,) * 6, 0, error="boom")

    monkeypatch.setattr(Evaluator, "evaluate", failing_after_generation_0)
    result = run_ga(small, seed=1, generations=1)
    assert result.failed == 8
    row = result.logbook[1]
    assert row["failed"] == 8 and row["nevals"] == 8
    assert result.best.error is None and math.isfinite(result.best.total)
    monkeypatch.setattr(Evaluator, "evaluate", lambda self, genes: Evaluation(
        FAILED_FITNESS, FAILED_FITNESS, FAILED_FITNESS, 0, (math.nan,) * 6, 0, error="boom"))
    with pytest.raises(AllCandidatesFailed, match="every one of the 12 candidates of generation 0 failed.*boom"):
        run_ga(small, seed=1, generations=1)


def test_elite_zero_uses_tournaments(small: Scenario):
    s = small_scenario(elite=0)
    result = run_ga(s, seed=3, generations=2)
    assert result.logbook.select("nevals") == [12, 12, 12]
    same_result(result, run_ga(s, seed=3, generations=2))


@pytest.mark.parametrize("elite", [3, 0])
def test_generation_plan_is_deaps_selection_and_vararnd(small: Scenario, elite: int):
    """The elitist loop draws a generation's randomness ahead (``draw_plan``) and applies it
    once the parents' pool is known (``apply_plan``).  That must draw from the run's
    generator exactly as ``select_parents`` (selRandom over the elite, or 2-tournaments when
    elite = 0) followed by DEAP's varAnd does, and give the same children; several
    generations in a row, with fitness ties in the tournaments."""
    import dataclasses

    from deap import creator

    from sctm_cosim.ga.elitist import Generation, apply_plan, draw_plan

    settings = dataclasses.replace(small.ga, population=12, elite=elite, mutation_rate=0.02)
    rng_a, rng_b = random.Random(5), random.Random(5)
    tb_a = make_toolbox(settings, small.gene_count, rng_a)
    tb_b = make_toolbox(settings, small.gene_count, rng_b)
    pop_a, pop_b = tb_a.population(n=settings.population), tb_b.population(n=settings.population)
    for gen in range(4):
        for pop in (pop_a, pop_b):
            for k, ind in enumerate(pop):
                ind.fitness.values = (float(sum(ind) % 7 + (k % 3 == 0)),)   # ties on purpose
        pool_a = tb_a.select_elite(pop_a, elite) if elite else pop_a
        pool_b = tb_b.select_elite(pop_b, elite) if elite else pop_b
        expected = tb_a.vary(tb_a.select_parents(pool_a, settings.population - elite), tb_a,
                             settings.crossover_rate, 1.0)
        arrays = Generation.of(pool_b)
        got = apply_plan(draw_plan(settings, small.gene_count, rng_b), arrays.genes, arrays.values)
        assert got.dtype == np.int8 and got.tolist() == [list(ind) for ind in expected], gen
        assert rng_a.getstate() == rng_b.getstate(), gen
        pop_a = (pool_a if elite else []) + expected
        pop_b = (pool_b if elite else []) + [creator.SCTMIndividual(row) for row in got.tolist()]


def test_elite_is_deaps_selbest_with_ties_and_failures():
    """``Generation.best`` (a stable argsort of the fitness values) picks the same individuals
    in the same order as ``tools.selBest``, with ties, FAILED_FITNESS and k up to the size."""
    from deap import creator, tools

    from sctm_cosim.ga.elitist import Generation

    rng = random.Random(3)
    for _ in range(200):
        population = []
        for _ in range(rng.randint(1, 40)):
            ind = creator.SCTMIndividual(rng.randint(1, 3) for _ in range(5))
            ind.fitness.values = (rng.choice([FAILED_FITNESS, float(rng.randint(0, 6)), rng.random()]),)
            population.append(ind)
        k = rng.randint(0, len(population))
        best = Generation.of(population).best(k)
        assert [id(i) for i in best.individuals] == [id(i) for i in tools.selBest(population, k)]
        assert best.genes.tolist() == [list(i) for i in best.individuals]
        assert best.values.tolist() == [i.fitness.values[0] for i in best.individuals]


def test_a_generation_is_kept_when_sending_the_next_one_fails(small: Scenario, reference: GAResult, tmp_path,
                                                               monkeypatch):
    """With a parallel back-end generation g + 1 is sent before g is recorded: if that send fails,
    g is still recorded and checkpointed, and the resumed run ends as the uninterrupted one."""
    from sctm_cosim.checkpoint import read_checkpoint
    from sctm_cosim.ga.elitist import ElitistGA

    original = ElitistGA.send

    def failing(self, mapper, gen):
        if gen == 3:
            raise RuntimeError("send failed")
        return original(self, mapper, gen)

    path = tmp_path / "c.pkl"
    monkeypatch.setattr(ElitistGA, "send", failing)
    with pytest.raises(RuntimeError, match="send failed"):
        run_ga(small, seed=7, workers=2, checkpoint=path)
    assert read_checkpoint(path).generation == 2
    monkeypatch.setattr(ElitistGA, "send", original)
    same_result(run_ga(small, checkpoint=path, resume=True), reference)
