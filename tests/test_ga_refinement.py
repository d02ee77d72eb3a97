"""The "sctm" profile's refinement phase (sctm_cosim.ga.refinement)."""

from __future__ import annotations

import math
import os
import signal
from pathlib import Path

import pytest

from sctm_cosim.checkpoint import read_checkpoint
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.ga import GAInterrupted, refine_objective, run_ga

from ga_helpers import same_result  # noqa: E402
from sctm_cosim.ga import refinement as refinement_module  # noqa: E402

from test_ga_sctm import goal, small_scenario  # noqa: E402


def no_pick(*args, **kwargs):
    """``pick.pick_converged`` finding nothing: the result is the refined sequence."""
    return None, 0


def test_refinement_improves_on_the_ga_best(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """The refined sequence is at least as good by the refinement's objective as the GA's
    best (read from the checkpoint written at the GA's last generation); its eq. (30)
    fitness may be a little worse: the objective also steers the final state.  Without the
    final pick, which may prefer a worse sequence that converges (test_robustness.py)."""
    from sctm_cosim.checkpoint import read_checkpoint  # noqa: PLC0415
    from sctm_cosim.evaluation import Evaluation  # noqa: PLC0415

    monkeypatch.setattr(refinement_module, "pick_converged", no_pick)

    s = small_scenario(elite=2)
    path = tmp_path / "c.pkl"
    for seed in (1, 2):
        seen = {}

        def at_end_of_ga(gen: int, best: float) -> None:
            if gen == 8:  # G for population 20, elite 2, 10 generations
                ev = dict(read_checkpoint(path).hall_of_fame[0][1])
                seen["ga_best"] = Evaluation(**(ev | {"final_state": tuple(ev["final_state"])}))

        r = run_ga(s, seed=seed, profile="sctm", checkpoint=path, progress=at_end_of_ga)
        assert r.ga_generations == 8 and r.refine_evaluations > 0
        ga_best = seen["ga_best"]
        assert ga_best.total == r.logbook[8]["min"]
        assert refine_objective(r.best, goal(s)) < refine_objective(ga_best, goal(s))
        with Evaluator(s) as ev:
            assert ev.evaluate(r.best_genes) == r.best
        assert r.logbook[-1]["min"] == r.best.total
        assert r.logbook[-1]["best_collisions"] == r.best.collisions


def test_the_pick_is_offered_the_refinement_s_earlier_incumbents(monkeypatch: pytest.MonkeyPatch):
    """The candidates of the final pick: the refined sequence first, then the incumbents it
    replaced, newest (best) first, each better by the refinement's objective than the one before
    it on the trail, the oldest the GA's best (still in the hall of fame, which follows with the
    population)."""
    offered = []

    def capture(scenario, candidates, *args, **kwargs):
        offered.append(list(candidates))
        return None, 0

    monkeypatch.setattr(refinement_module, "pick_converged", capture)
    s = small_scenario(elite=2)
    r = run_ga(s, seed=1, profile="sctm")
    (candidates,) = offered
    assert list(candidates[0]) == list(r.best_genes)
    objective = [refine_objective(c.evaluation, goal(s)) for c in candidates]
    trail = 1
    while objective[trail] > objective[trail - 1]:   # the trail: strictly worse going back
        trail += 1
    assert trail > 2, "the refinement improved on the GA's best at least twice"
    start = list(candidates[trail - 1])   # the oldest: where the refinement began, the GA's best
    assert start != list(r.best_genes) and start in [list(c) for c in candidates[trail:]]


def test_interrupted_refinement_restarts_from_the_end_of_the_ga(tmp_path: Path):
    s = small_scenario(elite=2)  # 90 + 2 refinement rows: a signal can arrive between them
    uninterrupted = run_ga(s, seed=2, profile="sctm")
    g = uninterrupted.ga_generations
    assert uninterrupted.generations - g == 2
    path = tmp_path / "c.pkl"

    def interrupt(gen: int, best: float) -> None:
        if gen == g + 1:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(GAInterrupted) as info:
        run_ga(s, seed=2, profile="sctm", checkpoint=path, progress=interrupt)
    assert info.value.generation == g and read_checkpoint(path).generation == g
    same_result(run_ga(s, profile="sctm", checkpoint=path, resume=True), uninterrupted)
    assert math.isfinite(uninterrupted.best.total)
