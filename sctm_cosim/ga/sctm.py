"""Our GA (profile "sctm", the default): a (mu + lambda) GA ranked collision-free first,
with run-level mutations and restarts, followed by a refinement of its best (``refinement.py``).

Per generation ``population - elite`` children are made one at a time: two
``tournament_size``-tournaments over the whole population pick the parents, with probability
``crossover_rate`` ``cx_uniform`` crosses copies of them and the first child is kept; the child
then goes through ``mut_uniform_int(1, 3, mutation_rate)``, with probability
``run_mutation_probability`` one ``operators.mut_runs`` move and, in generations after
``hold_after`` of the GA's generations, with probability ``hold_probability`` one
``operators.mut_hold_suffix`` (one law from a uniform gene to the end).  The hold is what
reaches the goal: near it every further switch of a random sequence kicks the uncontrolled
coordinate away, and cutting the chattering tail off lowers eq. (30) several times in one move.
It waits because it is so strong: used from the start it lets the straight-to-the-goal
sequences, which cross Case 1's obstacle, take the population over before a detour is found.
A child with the genes of an individual of the population or of an earlier child takes that
one's evaluation instead of being evaluated.  Survivors: the ``population`` best of parents +
children, ranked (as are selection and the hall of fame) by ``scores.selection_score``.

Restart: a population whose best still has penalised samples, their number unchanged for
``restart_after`` of the GA's generations (at least 2), is replaced by a fresh random one
(logbook ``phase`` "restart"; the hall of fame is kept), in the GA's first half only; the
hold's delay counts from the restart.  Such a population has converged on a path through an
obstacle and does not leave it (the ranking's depth term, ``scores.DEPTH_FACTOR``, makes that
rarer; the restart still counts samples).  (Fragile
samples are not counted here: restarting on them too lost the converged results, docs/FIDELITY.md.)

The result: the refinement's, or the best of it, its earlier incumbents, the hall of fame and the
last population that passes the convergence check's final-state test (``pick.pick_converged``).

Budget: ``population * generations`` evaluations.  The GA runs the largest number of
generations G < target whose evaluations cannot exceed ``ga_share`` of the budget even without
duplicates and restarts; the refinement spends the rest.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

from deap import base, tools

from .. import operators as ops
from ..backends import Mapper, chunk_edges
from ..checkpoint import CheckpointError
from ..scenario import GASettings
from ..scores import fitness_of, selection_score
from .algorithm import Algorithm, RunConfig, Step
from .records import record_row, update_hall_of_fame
from .refinement import refine_best
from .state import RunState, Snapshot
from .toolbox import bind_rng, give_fitness, make_toolbox


@dataclass(frozen=True)
class SCTMSettings:
    """The constants of the "sctm" profile (module docstring)."""

    tournament_size: int = 3
    run_mutation_probability: float = 0.3
    hold_probability: float = 0.1
    hold_after: float = 0.2
    restart_after: float = 0.05
    ga_share: tuple[int, int] = (6, 7)


SCTM_SETTINGS = SCTMSettings()


def budget_plan(settings: GASettings, target: int) -> tuple[int, int]:
    """(budget, last GA generation G) of a run to ``target`` generations."""
    budget = settings.population * max(target, 1)
    share_num, share_den = SCTM_SETTINGS.ga_share
    ga_budget = budget * share_num // share_den
    lam = settings.population - settings.elite
    ga_last = max(0, (ga_budget - settings.population) // lam)
    return budget, min(ga_last, max(target - 1, 0))


def make_sctm_toolbox(settings: GASettings, gene_count: int, rng: random.Random) -> base.Toolbox:
    """``make_toolbox``'s operators, with parents picked by 3-tournaments over the population and
    ``mate_first``: the first child of ``mate``, all a child needs."""
    tb = make_toolbox(settings, gene_count, rng)
    tb.register("mate_first", ops.cx_uniform_first, rng=rng, indpb=settings.swap_probability)
    tb.register("select_parents", bind_rng(tools.selTournament, rng, selRandom=bind_rng(tools.selRandom, rng)),
                tournsize=SCTM_SETTINGS.tournament_size)
    return tb


def make_child(population: list[Any], tb: base.Toolbox, settings: GASettings, rng: random.Random,
               hold: bool) -> Any:
    """One unevaluated child; ``hold``: whether the hold-suffix move is used in this generation."""
    p1, p2 = tb.select_parents(population, 2)
    child = tb.clone(p1)
    if rng.random() < settings.crossover_rate:
        child = tb.mate_first(child, p2)
    tb.mutate(child)
    if rng.random() < SCTM_SETTINGS.run_mutation_probability:
        ops.mut_runs(child, rng)
    if hold and rng.random() < SCTM_SETTINGS.hold_probability:
        ops.mut_hold_suffix(child, rng)
    del child.fitness.values
    return child


def offspring_chunks(population: list[Any], tb: base.Toolbox, settings: GASettings, n_children: int,
                     rng: random.Random, hold: bool, mapper: Mapper) -> Iterator[Iterator[Any]]:
    """``n_children`` children as the back-end's submit chunks, each made lazily when
    ``evaluate_unique`` reaches it (making the next overlaps evaluating the last; the draws are
    the same as making them all first)."""
    for lo, hi in chunk_edges(n_children, mapper.stream_parts):
        yield (make_child(population, tb, settings, rng, hold) for _ in range(lo, hi))


def evaluate_unique(mapper: Mapper, evaluated: list[Any],
                    chunks: Iterable[Iterable[Any]]) -> tuple[list[Any], int, int]:
    """Evaluate the candidates of ``chunks`` (each chunk submitted once consumed), except those
    with the genes of an individual of ``evaluated`` or of an earlier candidate: they take its
    evaluation.  Returns (candidates, evaluations, failed)."""
    known = {tuple(ind): ind for ind in evaluated}
    candidates, copies, pending = [], [], []
    for chunk in chunks:
        fresh = []
        for ind in chunk:
            candidates.append(ind)
            source = known.setdefault(tuple(ind), ind)
            if source is ind:
                fresh.append(ind)
            else:
                copies.append((ind, source))
        pending.append((fresh, mapper.submit([ops.as_genes(ind) for ind in fresh])))
    nevals = failed = 0
    for inds, collect in pending:
        evaluations = collect()
        failed += give_fitness(inds, evaluations, [selection_score(ev) for ev in evaluations])
        nevals += len(inds)
    for ind, source in copies:
        ind.evaluation = source.evaluation
        ind.fitness.values = source.fitness.values
    return candidates, nevals, failed


def epoch_start(logbook: tools.Logbook) -> int:
    """The generation the current population started from: 0, or the last restart."""
    return max((int(rec["gen"]) for rec in logbook if rec.get("phase") == "restart"), default=0)


def stuck(logbook: tools.Logbook, gen: int, start: int, last_ga: int) -> bool:
    """Whether generation ``gen`` restarts the population that started at ``start``: its best
    still has penalised samples, their number has not fallen for ``restart_after`` of the GA's
    generations, and ``gen`` is in the GA's first half.  The GA's logbook rows are its
    generations 0, 1, ... in order."""
    window = max(2, round(SCTM_SETTINGS.restart_after * last_ga))
    if 2 * gen > last_ga or gen - 1 - window < start:
        return False
    last, before = (int(logbook[g]["best_collisions"]) for g in (gen - 1, gen - 1 - window))
    return last > 0 and last >= before


class SCTMGA(Algorithm):
    """The "sctm" GA (module docstring), then ``refinement.refine_best`` to the budget's end."""

    score = staticmethod(selection_score)
    fixed_budget = True

    @classmethod
    def make_toolbox(cls, settings: GASettings, gene_count: int, rng: random.Random) -> base.Toolbox:
        return make_sctm_toolbox(settings, gene_count, rng)

    @classmethod
    def last_ga_generation(cls, settings: GASettings, target: int) -> int:
        return budget_plan(settings, target)[1]

    @classmethod
    def check_resume(cls, state: RunState, config: RunConfig, path: Path) -> None:
        if state.refined and state.generation != config.target:
            raise CheckpointError(path, f"holds a finished '{config.profile}' run of {state.generation} "
                                        f"generations (refinement included), not {config.target}",
                                  "a refined run cannot be continued: start a fresh run without resume")
        if not state.refined and state.generation is not None and state.generation > config.last_ga:
            raise CheckpointError(path, f"is at generation {state.generation}, beyond the GA's last generation "
                                        f"of a {config.target}-generation '{config.profile}' run, {config.last_ga}",
                                  "ask for more generations")

    def _ga_done(self) -> bool:
        return self.state.refined or super().finished()

    def finished(self) -> bool:
        return self.state.refined if self.config.target >= 1 else self._ga_done()

    def step(self, mapper: Mapper) -> Step | None:
        state, last_ga = self.state, self.config.last_ga
        if self._ga_done():   # the GA is over: the refinement, to the run's last row
            state.ga_generation = state.generation
            budget = budget_plan(self.config.settings, self.config.target)[0] - state.evaluations
            step = refine_best(state, mapper, self.scenario, self.config, max(0, budget), self.hooks)
            return None if step is None else self.recorded(step)
        gen, nevals, failed, phase = self._generation(mapper)
        update_hall_of_fame(state.hall_of_fame, state.population)
        wall = self.hooks.lap()
        record_row(state, gen, nevals, failed, wall, tools.selBest(state.population, 1)[0],
                   [fitness_of(ind.evaluation) for ind in state.population], phase)
        # generation G is always kept: a run stopped in the refinement resumes from there
        return self.recorded(Step(gen, Snapshot.take(state), save=gen == last_ga and self.config.target >= 1))

    def _generation(self, mapper: Mapper) -> tuple[int, int, int, str]:
        """The next generation (0 or a restart: a random population); sets the population and
        returns (generation, evaluations, failed, logbook phase)."""
        state, settings, last_ga = self.state, self.config.settings, self.config.last_ga
        gen = 0 if state.generation is None else state.generation + 1
        start = epoch_start(state.logbook)
        restart = gen > 0 and stuck(state.logbook, gen, start, last_ga)
        if gen == 0 or restart:   # a restart's population is random, without the seeds
            state.population = self.initial_population() if gen == 0 else \
                self.toolbox.population(n=settings.population)
            _, nevals, failed = evaluate_unique(mapper, [], [state.population])
            return gen, nevals, failed, "restart" if restart else "ga"
        hold = gen - start > SCTM_SETTINGS.hold_after * last_ga
        n_children = settings.population - settings.elite
        offspring, nevals, failed = evaluate_unique(mapper, state.population, offspring_chunks(
            state.population, self.toolbox, settings, n_children, state.rng, hold, mapper))
        # (mu + lambda); selBest's stable sort keeps parents first on ties
        state.population = tools.selBest(state.population + offspring, settings.population)
        return gen, nevals, failed, "ga"
