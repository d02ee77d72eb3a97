"""The run loop (sctm_cosim.ga.loop) and the run's configuration (sctm_cosim.ga.profiles):
signals, threads, progress, resolution of profile and generations, and that a new algorithm
plugs in without touching the loop."""

from __future__ import annotations

import signal
import threading

import numpy as np
import pytest

from sctm_cosim.ga import PROFILES, Algorithm, GAProfile, GAResult, Step
from sctm_cosim.ga.records import record_row, update_hall_of_fame
from sctm_cosim.ga.state import Snapshot
from sctm_cosim.ga.toolbox import give_fitness
from sctm_cosim.ga import run_ga as _run_ga
from sctm_cosim.scenario import Scenario

from ga_helpers import same_result  # noqa: E402
from ga_helpers import run_paper as run_ga  # noqa: E402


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


# --------------------------------------------------------------------------- configuration


def test_resolve_run_takes_generations_from_the_profile_the_scenario_or_the_call(small: Scenario):
    from sctm_cosim.ga import resolve_run

    assert resolve_run(small, "quick").target == 20
    assert resolve_run(small, "paper").target == small.ga.generations
    assert resolve_run(small, "paper", 7).target == 7
    sctm = resolve_run(small, "sctm", 10)
    assert (sctm.target, sctm.last_ga) == (10, 9)   # 12 + 9 * 8 <= 6/7 of 120
    from sctm_cosim.ga.state import identity
    paper = resolve_run(small, "paper", 10)   # every run's checkpoint holds its target, for the resume
    assert identity(small, "paper", paper.settings, paper.target)["settings"]["target_generations"] == 10
    with pytest.raises(ValueError, match="unknown GA profile 'fast'"):
        resolve_run(small, "fast")
    with pytest.raises(ValueError, match="generations must be >= 0"):
        resolve_run(small, "paper", -1)


def test_the_cli_counts_the_generations_the_run_makes(tmp_path, capsys):
    """``run --profile quick`` shows the quick profile's 20 generations, not the scenario's 350."""
    from sctm_cosim.cli import main

    from ga_helpers import ROOT

    assert main(["run", str(ROOT / "scenarios" / "case1.toml"), "--profile", "quick", "--workers", "1",
                 "--out", str(tmp_path / "r"), "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "generation 20/20" in err and "/350" not in err


# --------------------------------------------------------------------------- a new algorithm


class RandomSearch(Algorithm):
    """A search that is not a GA: each generation a fresh random population; the best is kept by
    the hall of fame.  It exists to show that an algorithm plugs into the loop as it is."""

    def step(self, mapper):
        state = self.state
        gen = 0 if state.generation is None else state.generation + 1
        population = self.toolbox.population(n=self.config.settings.population)
        evaluations = mapper([np.asarray(ind, dtype=np.int8) for ind in population])
        failed = give_fitness(population, evaluations, [self.score(ev) for ev in evaluations])
        state.population = population
        update_hall_of_fame(state.hall_of_fame, population)
        record_row(state, gen, len(population), failed, self.hooks.lap(), state.hall_of_fame[0],
                   [self.score(ev) for ev in evaluations], "random")
        return self.recorded(Step(gen, Snapshot.take(state)))


@pytest.fixture
def random_profile(monkeypatch):
    monkeypatch.setitem(PROFILES, "random", GAProfile("random", "random search", algorithm=RandomSearch))
    return "random"


def test_a_new_algorithm_runs_resumes_and_checkpoints_through_the_loop(small: Scenario, random_profile, tmp_path):
    ref = run_ga(small, seed=3, profile=random_profile, workers=2)
    assert ref.generations == small.ga.generations and ref.profile == "random"
    assert ref.evaluations == small.ga.population * (small.ga.generations + 1)
    assert [rec["phase"] for rec in ref.logbook] == ["random"] * (small.ga.generations + 1)
    best_ever = min(rec["min"] for rec in ref.logbook)
    assert ref.best.total == best_ever   # the hall of fame kept the best of every generation
    same_result(_run_ga(small, seed=3, profile=random_profile), ref)   # serial = pool

    path = tmp_path / "c.pkl"

    def stop_at_2(gen: int, best: float) -> None:
        if gen == 2:
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError, match="stop"):
        _run_ga(small, seed=3, profile=random_profile, checkpoint=path, progress=stop_at_2)
    same_result(_run_ga(small, checkpoint=path, resume=True), ref)   # the profile from the checkpoint
