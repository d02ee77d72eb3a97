"""Our GA (sctm_cosim.ga.sctm, profile "sctm") against "paper": its budget, restarts,
reproducibility and checkpoints.

Scenario: Case 1 cut to 3.2 s and 100 genes (switch_sample 160), population 20, elite 4,
10 generations: a run takes about 0.05 s.
"""

from __future__ import annotations

import random
import statistics
from pathlib import Path

import pytest

from sctm_cosim.checkpoint import CheckpointError, read_checkpoint
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.ga import (LOGBOOK_HEADER, PROFILES, GAResult, run_ga,
                           selection_score)
from sctm_cosim.ga import refinement as refinement_module
from sctm_cosim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
from ga_helpers import rows, same_result  # noqa: E402
from ga_helpers import small_scenario as _small  # noqa: E402


def small_scenario(**ga_changes) -> Scenario:
    """The shared reduced scenario with population 20 and 10 generations."""
    return _small(**(dict(population=20, generations=10) | ga_changes))


SEEDS = (1, 2, 3, 4, 5)


def goal(s: Scenario) -> tuple[float, ...]:
    return (*s.goal_q, *s.goal_qd)


@pytest.fixture(scope="module")
def small() -> Scenario:
    return small_scenario()


@pytest.fixture(scope="module")
def reference(small: Scenario) -> GAResult:
    return run_ga(small, seed=7, profile="sctm")


# --------------------------------------------------------------------------- quality


def test_sctm_beats_paper_at_the_same_budget(small: Scenario):
    """Over 5 seeds: median and >= 3 wins on the selection score (eq. 30 + 1e7 per penalised
    sample, i.e. colliding sequences lose against collision-free ones), more collision-free
    results, and a lower median eq. (30) fitness. On the exact law (Scenario.with_exact_law), where
    these margins were measured: on Case 1's damped law neither finds a detour at this budget on
    most seeds, and "sctm" wins the selection score but not the median eq. (30).

    "paper" gets 12 generations = 212 evaluations, "sctm" 10 = at most 200.  The budget is
    tiny (a full run has 175 times more), so neither finds a detour on every seed; "paper"'s
    best sequences mostly collide (30-55 penalised samples).  Without the robustness measures,
    which "sctm" trades eq. (30) for and "paper" ignores (test_robustness.py tests them).
    """
    small = small.without_robustness().with_exact_law()
    sctm = [run_ga(small, seed=s, profile="sctm") for s in SEEDS]
    paper = [run_ga(small, seed=s, profile="paper", generations=12) for s in SEEDS]
    assert all(a.evaluations <= 200 < b.evaluations for a, b in zip(sctm, paper))
    a = [selection_score(r.best) for r in sctm]
    b = [selection_score(r.best) for r in paper]
    assert statistics.median(a) < statistics.median(b), (a, b)
    assert sum(x < y for x, y in zip(a, b)) >= 3, (a, b)
    free = [sum(r.best.collisions == 0 for r in runs) for runs in (sctm, paper)]
    assert free[0] > free[1], free
    assert statistics.median(r.best.total for r in sctm) < statistics.median(r.best.total for r in paper)


# --------------------------------------------------------------------------- budget and records


@pytest.mark.parametrize("elite, generations", [(4, 0), (4, 1), (4, 2), (4, 10), (2, 10), (0, 7), (16, 10)])
def test_budget_and_logbook(elite: int, generations: int):
    s = small_scenario(elite=elite)
    r = run_ga(s, seed=3, profile="sctm", generations=generations)
    assert r.evaluations <= 20 * max(generations, 1)
    gens = r.logbook.select("gen")
    assert gens[0] == 0 and gens[-1] == generations == r.generations
    assert all(g2 > g1 for g1, g2 in zip(gens, gens[1:]))
    assert gens[: r.ga_generations + 1] == list(range(r.ga_generations + 1))
    assert sum(r.logbook.select("nevals")) == r.evaluations
    refine_rows = [rec for rec in r.logbook if rec["phase"] == "refine"]
    assert sum(rec["nevals"] for rec in refine_rows) == r.refine_evaluations
    assert (len(refine_rows) > 0) == (generations > 0)
    for rec in r.logbook:
        assert set(LOGBOOK_HEADER) <= set(rec)
        assert 0 <= rec["nevals"] <= max(20, 20 * generations)
    assert r.wall_time == pytest.approx(sum(r.logbook.select("wall")))
    if generations >= 2:  # the refinement gets what the GA left of the budget
        assert r.evaluations == 20 * generations


def test_full_size_plan():
    """Case 1 as shipped: GA generations 0..332 (<= 29,980 evaluations), budget 35,000."""
    from sctm_cosim.ga.sctm import budget_plan

    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    assert budget_plan(s.ga, s.ga.generations) == (35_000, 332)
    assert 100 + 332 * 90 <= 30_000


def test_duplicates_are_not_reevaluated(small: Scenario, reference: GAResult, monkeypatch):
    calls = []
    original = Evaluator.evaluate

    def counting(self, genes):
        calls.append(tuple(int(g) for g in genes))
        return original(self, genes)

    monkeypatch.setattr(Evaluator, "evaluate", counting)
    # the final pick's checks evaluate too (not the search's evaluations): it finds none here
    monkeypatch.setattr(refinement_module, "pick_converged", lambda *args, **kwargs: (None, 0))
    result = run_ga(small, seed=7, profile="sctm")
    assert rows(result) == rows(reference)   # the same search (the pick may differ)
    assert len(calls) == result.evaluations
    ga_calls = calls[: result.evaluations - result.refine_evaluations]
    assert len(set(ga_calls)) == len(ga_calls), "the GA evaluated a sequence twice"
    assert any(rec["nevals"] < 16 for rec in result.logbook[1: result.ga_generations + 1])


def test_hall_of_fame_is_ranked_by_the_selection_score(reference: GAResult):
    scores = [ind.fitness.values[0] for ind in reference.hall_of_fame]
    assert scores == sorted(scores)
    assert all(ind.fitness.values[0] == selection_score(ind.evaluation) for ind in reference.hall_of_fame)


def test_profile_description():
    assert "sctm" in PROFILES
    text = str(PROFILES["sctm"])
    assert len(text.splitlines()) == 2 and "1e7" in text and "5e-4" in text


# --------------------------------------------------------------------------- reproducibility


def test_same_seed_same_result(small: Scenario, reference: GAResult):
    random.seed(4321)
    before = random.getstate()
    same_result(run_ga(small, seed=7, profile="sctm"), reference)
    assert random.getstate() == before, "the sctm profile drew from the global random module"
    assert rows(run_ga(small, seed=8, profile="sctm")) != rows(reference)


def test_serial_and_pool_give_identical_results(small: Scenario, reference: GAResult):
    same_result(run_ga(small, seed=7, profile="sctm", workers=2), reference)


# --------------------------------------------------------------------------- checkpoints


def test_resume_after_an_error_in_the_ga(small: Scenario, reference: GAResult, tmp_path: Path):
    path = tmp_path / "c.pkl"

    def fail_at_4(gen: int, best: float) -> None:
        if gen == 4:
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError, match="stop"):
        run_ga(small, seed=7, profile="sctm", checkpoint=path, progress=fail_at_4)
    data = read_checkpoint(path)
    assert data.generation == 4 and data.profile == "sctm"
    same_result(run_ga(small, profile="sctm", checkpoint=path, resume=True, workers=2), reference)
    assert read_checkpoint(path).generation == 10
    # a finished run resumes to itself, without evaluating anything
    same_result(run_ga(small, profile="sctm", checkpoint=path, resume=True), reference)
    with pytest.raises(CheckpointError, match="profile 'sctm', not 'paper'"):
        run_ga(small, profile="paper", checkpoint=path, resume=True)
    with pytest.raises(CheckpointError, match="'sctm' run of 10 generations, not 12"):
        run_ga(small, profile="sctm", generations=12, checkpoint=path, resume=True)


@pytest.mark.parametrize("workers", [1, 2])
def test_pipelined_sctm_generation_is_the_sequential_one(small: Scenario, workers: int):
    """Children made and submitted chunk by chunk get the same genes, draws, evaluations and
    duplicate sharing as children all made first and then evaluated."""
    import random as _random

    import numpy as np

    from sctm_cosim.backends import make_mapper
    from sctm_cosim.ga.sctm import evaluate_unique, make_child, make_sctm_toolbox, offspring_chunks

    settings = small.ga
    rng_a, rng_b = _random.Random(3), _random.Random(3)
    tb_a = make_sctm_toolbox(settings, small.gene_count, rng_a)
    tb_b = make_sctm_toolbox(settings, small.gene_count, rng_b)
    with make_mapper(small, workers=workers) as mapper:
        pop_a, pop_b = tb_a.population(n=8), tb_b.population(n=8)
        evaluate_unique(mapper, [], [pop_a])
        evaluate_unique(mapper, [], [pop_b])
        # a population of near-copies: many children repeat a parent or each other
        pop_a, pop_b = pop_a[:2] * 4, pop_b[:2] * 4
        expected = [make_child(pop_a, tb_a, settings, rng_a, True) for _ in range(30)]
        _, n_a, f_a = evaluate_unique(mapper, pop_a, [expected])
        chunks = offspring_chunks(pop_b, tb_b, settings, 30, rng_b, True, mapper)
        got, n_b, f_b = evaluate_unique(mapper, pop_b, chunks)
    assert [list(i) for i in got] == [list(i) for i in expected]
    assert rng_a.getstate() == rng_b.getstate()
    assert (n_b, f_b) == (n_a, f_a) and n_a < 30
    assert [i.evaluation for i in got] == [i.evaluation for i in expected]
    assert [i.fitness.values for i in got] == [i.fitness.values for i in expected]
    assert all(np.isfinite(i.fitness.values[0]) for i in got)


def test_sctm_resume_keeps_the_budget_it_started_with(small: Scenario, tmp_path: Path):
    """An "sctm" run's generations fix its budget (G, the hold's start, the refinement): a
    resume without generations uses the stored ones and ends as the uninterrupted run; a
    resume with others is refused, naming the stored number."""
    path = tmp_path / "c.pkl"

    def stop_at_3(gen: int, best: float) -> None:
        if gen == 3:
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError, match="stop"):
        run_ga(small, seed=7, profile="sctm", generations=8, checkpoint=path, progress=stop_at_3)
    with pytest.raises(CheckpointError, match="run of 8 generations, not 12"):
        run_ga(small, profile="sctm", generations=12, checkpoint=path, resume=True)
    resumed = run_ga(small, checkpoint=path, resume=True)   # profile and budget from the checkpoint
    same_result(resumed, run_ga(small, seed=7, profile="sctm", generations=8))
    assert resumed.profile == "sctm" and resumed.generations == 8


# --------------------------------------------------------------------------- restarts


def _logbook(best_collisions: list[int], restarts: tuple[int, ...] = ()):
    from deap import tools

    book = tools.Logbook()
    for gen, c in enumerate(best_collisions):
        book.record(gen=gen, best_collisions=c, phase="restart" if gen in restarts else "ga")
    return book


def test_restart_rule():
    """A population restarts when its best has had the same number of penalised samples (> 0)
    for restart_after of the GA's generations (here 100 * 0.05 = 5), counted from the last
    restart, in the GA's first half only."""
    from sctm_cosim.ga.sctm import SCTM_SETTINGS, epoch_start
    from sctm_cosim.ga.sctm import stuck as stuck_from

    def _sctm_stuck(book, gen: int, ga_target: int) -> bool:   # as SCTMGA asks it
        return stuck_from(book, gen, epoch_start(book), ga_target)

    assert SCTM_SETTINGS.restart_after == 0.05
    assert epoch_start(_logbook([9, 7, 7])) == 0 and epoch_start(_logbook([9] * 9, (3, 7))) == 7
    stuck = _logbook([9, 7, 7, 7, 7, 7, 7])
    assert _sctm_stuck(stuck, 7, 100)            # 7 at generation 6 and at generation 1
    assert not _sctm_stuck(stuck, 6, 100)        # only 4 generations unchanged
    assert not _sctm_stuck(_logbook([9, 7, 7, 7, 7, 7, 6]), 7, 100)         # still falling
    assert not _sctm_stuck(_logbook([9, 0, 0, 0, 0, 0, 0]), 7, 100)         # collision-free
    assert not _sctm_stuck(_logbook([7] * 60), 60, 100) and _sctm_stuck(_logbook([7] * 50), 50, 100)
    after = [9, 7, 7, 7, 7, 7, 7, 8, 8, 8, 8, 8]   # restarted at generation 7
    assert not _sctm_stuck(_logbook(after, restarts=(7,)), 12, 100)          # 4 generations since
    assert _sctm_stuck(_logbook(after + [8], restarts=(7,)), 13, 100)
    assert _sctm_stuck(_logbook([3, 3, 3]), 3, 10)   # at least 2 generations


def test_a_population_stuck_in_an_obstacle_restarts_and_resumes_exactly(tmp_path: Path):
    """An obstacle on the arm at its start position: every sequence collides for a few
    samples, the best's count stops falling and the population is restarted (logbook phase
    "restart", a fresh population's worth of evaluations), never in the second half; a run
    resumed from a checkpoint after a restart gives the uninterrupted result."""
    import dataclasses

    from sctm_cosim.scenario import Obstacle

    s = small_scenario(generations=40)
    s = dataclasses.replace(s, obstacles=(Obstacle(0.608, 0.668, 0.03),))
    full = run_ga(s, seed=3, profile="sctm")
    ga_rows = [r for r in full.logbook if r["phase"] != "refine"]
    restarts = [r["gen"] for r in ga_rows if r["phase"] == "restart"]
    assert restarts, [r["best_collisions"] for r in ga_rows]
    assert all(2 * g <= full.ga_generations for g in restarts)
    assert all(r["nevals"] == 20 for r in ga_rows if r["phase"] == "restart")
    assert all(r["best_collisions"] > 0 for r in ga_rows)
    path = tmp_path / "c.pkl"

    def stop_after_restart(gen: int, best: float) -> None:
        if gen == restarts[0] + 1:
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError, match="stop"):
        run_ga(s, seed=3, profile="sctm", checkpoint=path, progress=stop_after_restart)
    assert read_checkpoint(path).generation == restarts[0] + 1
    same_result(run_ga(s, profile="sctm", checkpoint=path, resume=True), full)
