"""The DEAP GA (sctm_cosim.ga); the evaluation back-ends are tested in test_backends.py.

All tests use a reduced Case 1 (3.2 s, 100 genes, population 12, elite 4) so a
generation takes milliseconds.
"""

from __future__ import annotations

import functools

import math
import random
import signal
import threading
from pathlib import Path

import numpy as np
import pytest

from sctm_cosim import ga as ga_module
from sctm_cosim.evaluation import FAILED_FITNESS, Evaluation, Evaluator
from sctm_cosim.ga import LOGBOOK_HEADER, PROFILES, GAResult, make_toolbox
from sctm_cosim.ga import run_ga as _run_ga

# These tests are about the paper's elitist generation (and its checkpoints and back-ends);
# the default profile, "sctm", has tests of its own in test_profiles.py.
run_ga = functools.partial(_run_ga, profile="paper")
from sctm_cosim.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
from ga_helpers import rows, same_result, small_scenario  # noqa: E402



@pytest.fixture(scope="module")
def small() -> Scenario:
    return small_scenario()


@pytest.fixture(scope="module")
def reference(small: Scenario) -> GAResult:
    return run_ga(small, seed=7)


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
    with Evaluator(small) as ev:
        assert ev.evaluate(r.best_genes) == r.best
    assert r.hall_of_fame[0].fitness.values[0] == r.best.total
    assert r.logbook.select("best_collisions")[-1] == r.best.collisions
    for rec in r.logbook:
        assert rec["min"] <= rec["avg"] <= rec["max"]


def test_initial_population_uses_all_three_laws(small: Scenario):
    tb = make_toolbox(small.ga, small.gene_count, random.Random(3))
    pop = tb.population(n=12)
    genes = np.array(pop)
    assert genes.shape == (12, 100)
    counts = np.bincount(genes.ravel(), minlength=4)
    assert counts[0] == 0 and all(300 < c < 500 for c in counts[1:])  # about 400 each



def test_population_is_deaps_initrepeat_draw_for_draw(small: Scenario):
    """The bulk population against the plain DEAP composition it replaces."""
    from deap import creator, tools

    ours, ref = random.Random(4), random.Random(4)
    tb = make_toolbox(small.ga, small.gene_count, ours)
    gene = functools.partial(ref.choice, (1, 2, 3))
    expected = tools.initRepeat(list, functools.partial(tools.initRepeat, creator.SCTMIndividual, gene,
                                                        small.gene_count), 12)
    pop = tb.population(n=12)
    assert pop == expected and all(type(ind) is creator.SCTMIndividual for ind in pop)
    assert ours.getstate() == ref.getstate()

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
    def failing(self, genes):
        return Evaluation(FAILED_FITNESS, FAILED_FITNESS, FAILED_FITNESS, 0, (math.nan,) * 6, 0, error="boom")

    monkeypatch.setattr(Evaluator, "evaluate", failing)
    result = run_ga(small, seed=1, generations=1)
    assert result.failed == 12 + 8
    rec = result.logbook[0]
    assert rec["min"] == math.inf and math.isnan(rec["avg"]) and math.isnan(rec["max"])
    assert result.best.error == "boom"


def test_elite_zero_uses_tournaments(small: Scenario):
    s = small_scenario(elite=0)
    result = run_ga(s, seed=3, generations=2)
    assert result.logbook.select("nevals") == [12, 12, 12]
    same_result(result, run_ga(s, seed=3, generations=2))


def test_progress_callback_and_profiles(small: Scenario):
    seen = []
    run_ga(small, seed=1, generations=2, progress=lambda g, b: seen.append((g, b)))
    assert [g for g, _ in seen] == [0, 1, 2]
    assert all(b2 <= b1 for (_, b1), (_, b2) in zip(seen, seen[1:]))
    assert "paper" in PROFILES and str(PROFILES["paper"])
    quick = run_ga(small, seed=1, generations=1, profile="quick")
    assert quick.logbook.select("nevals") == [20, 16]
    with pytest.raises(ValueError, match="unknown GA profile 'nope'"):
        run_ga(small, profile="nope")


def test_signal_handlers_are_restored(small: Scenario):
    def mine(signum, frame):  # pragma: no cover - never called
        pass

    old = signal.signal(signal.SIGTERM, mine)
    try:
        before_int = signal.getsignal(signal.SIGINT)
        run_ga(small, seed=1, generations=1)
        assert signal.getsignal(signal.SIGTERM) is mine
        assert signal.getsignal(signal.SIGINT) is before_int
    finally:
        signal.signal(signal.SIGTERM, old)


def test_run_ga_in_a_thread(small: Scenario, reference: GAResult):
    """Outside the main thread no signal handlers can be installed; the GA still runs."""
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("r", run_ga(small, seed=7)))
    t.start()
    t.join(60)
    same_result(out["r"], reference)


def test_operators_are_deap_functions_bound_to_the_run_generator():
    bound = ga_module._bind_rng(ga_module.tools.cxUniform, random.Random(1))  # noqa: SLF001
    assert bound.__code__ is ga_module.tools.cxUniform.__code__
    assert bound.__globals__["random"] is not random
    with pytest.raises(RuntimeError, match="does not use the random module"):
        ga_module._bind_rng(lambda x: x, random.Random(1))  # noqa: SLF001


@pytest.mark.parametrize("elite", [3, 0])
def test_generation_plan_is_deaps_selection_and_vararnd(small: Scenario, elite: int):
    """The elitist loop draws a generation's randomness ahead (``_draw_plan``) and applies it
    once the parents' pool is known (``_apply_plan``).  That must draw from the run's
    generator exactly as ``select_parents`` (selRandom over the elite, or 2-tournaments when
    elite = 0) followed by DEAP's varAnd does, and give the same children; several
    generations in a row, with fitness ties in the tournaments."""
    import dataclasses

    from deap import creator

    from sctm_cosim.ga import _apply_plan, _draw_plan, _Generation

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
        arrays = _Generation.of(pool_b)
        got = _apply_plan(_draw_plan(settings, small.gene_count, rng_b), arrays.genes, arrays.values)
        assert got.dtype == np.int8 and got.tolist() == [list(ind) for ind in expected], gen
        assert rng_a.getstate() == rng_b.getstate(), gen
        pop_a = (pool_a if elite else []) + expected
        pop_b = (pool_b if elite else []) + [creator.SCTMIndividual(row) for row in got.tolist()]


def test_elite_is_deaps_selbest_with_ties_and_failures():
    """``_Generation.best`` (a stable argsort of the fitness values) picks the same individuals
    in the same order as ``tools.selBest``, with ties, FAILED_FITNESS and k up to the size."""
    from deap import creator, tools

    from sctm_cosim.ga import _Generation

    rng = random.Random(3)
    for _ in range(200):
        population = []
        for _ in range(rng.randint(1, 40)):
            ind = creator.SCTMIndividual(rng.randint(1, 3) for _ in range(5))
            ind.fitness.values = (rng.choice([FAILED_FITNESS, float(rng.randint(0, 6)), rng.random()]),)
            population.append(ind)
        k = rng.randint(0, len(population))
        best = _Generation.of(population).best(k)
        assert [id(i) for i in best.individuals] == [id(i) for i in tools.selBest(population, k)]
        assert best.genes.tolist() == [list(i) for i in best.individuals]
        assert best.values.tolist() == [i.fitness.values[0] for i in best.individuals]


def test_hall_of_fame_prefilter_changes_nothing():
    """``_update_hall_of_fame`` against DEAP's own ``HallOfFame.update`` on batches with
    ties, duplicates of entries and failed (FAILED_FITNESS) candidates."""
    from deap import creator, tools

    rng = random.Random(5)
    ours, deaps = tools.HallOfFame(10), tools.HallOfFame(10)
    for _ in range(40):
        batch = []
        for _ in range(rng.randint(0, 30)):
            ind = creator.SCTMIndividual(rng.randint(1, 3) for _ in range(6))
            ind.fitness.values = (rng.choice([FAILED_FITNESS, float(rng.randint(0, 50))]),)
            batch.append(ind)
        ga_module._update_hall_of_fame(ours, batch)  # noqa: SLF001
        deaps.update(batch)
        assert [list(i) for i in ours] == [list(i) for i in deaps]
        assert [i.fitness.values for i in ours] == [i.fitness.values for i in deaps]
