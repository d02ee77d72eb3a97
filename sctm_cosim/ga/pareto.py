"""NSGA-II over three objectives (profile "pareto", issue #15): eq. (30) (tracking plus penalty),
the number of law switches (chattering) and the mechanical energy the actuators spend
(PPRSCTM's energy_sum), all minimised.

A candidate is feasible when it evaluates and is collision-free (no penalised sample). Constrained
domination (Deb) decides between candidates: a feasible one dominates an infeasible one, and of
two infeasible ones the one with less violation (penalised samples; a failure counts as
FAILED_VIOLATION) dominates. It is expressed through the objective vectors DEAP's ``selNSGA2``
compares: an infeasible candidate's are all ``INFEASIBLE * (1 + violation)``, above any
feasible value. One generation: ``selTournamentDCD`` picks the parents, ``varAnd`` (uniform
crossover, gene-wise mutation) makes as many children, each then takes one of "sctm"'s
run-level moves (``operators.mut_runs``) with its probability, and ``selNSGA2`` keeps the best
``population`` of parents and children. Every draw comes from the run's generator. Without the
run-level moves no Case 1 child went round the obstacle (docs/PARETO.md).

The individuals' DEAP fitness stays a scalar (the "sctm" ranking), so the hall of fame, the
logbook (plus a ``front`` column: the first front's size) and the checkpoints are those of every
profile; the NSGA-II ranking is recomputed from ``ind.evaluation`` each generation, so a resumed
run continues exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from deap import base, creator, tools

from ..backends import Mapper
from .. import operators as ops
from ..evaluation import Evaluation
from ..scenario import Scenario
from ..scores import selection_score
from .algorithm import Algorithm, Hooks, RunConfig, Step
from .records import statistics, update_hall_of_fame
from .sctm import SCTM_SETTINGS
from .state import RunState, Snapshot
from .toolbox import bind_rng, give_fitness

INFEASIBLE = 1e300
FAILED_VIOLATION = 1e6
"""A failed evaluation's violation: more than any count of penalised samples."""

if not hasattr(creator, "SCTMParetoFitness"):
    creator.create("SCTMParetoFitness", base.Fitness, weights=(-1.0, -1.0, -1.0))


def objectives(ev: Evaluation) -> tuple[float, float, float]:
    """(eq. 30, switches, energy) of a feasible candidate; INFEASIBLE * (1 + violation) thrice
    for one that collides or fails (constrained domination, module docstring)."""
    if ev.ok and math.isfinite(ev.total) and ev.energy is not None and ev.collisions == 0:
        return float(ev.total), float(ev.switches), float(ev.energy)
    violation = float(ev.collisions) if ev.ok and math.isfinite(ev.total) else FAILED_VIOLATION
    worst = INFEASIBLE * (1.0 + violation)
    return worst, worst, worst


@dataclass
class _Ranked:
    """An individual as NSGA-II sees it: its objective vector as a three-valued DEAP fitness."""

    ref: Any
    fitness: Any


def _ranked(individuals: list[Any]) -> list[_Ranked]:
    out = []
    for ind in individuals:
        fit = creator.SCTMParetoFitness()
        fit.values = objectives(ind.evaluation)
        out.append(_Ranked(ind, fit))
    return out


def select(individuals: list[Any], k: int) -> list[Any]:
    """``tools.selNSGA2``'s k survivors (by front, then crowding), in its order."""
    return [r.ref for r in tools.selNSGA2(_ranked(individuals), k)]


def front(individuals: list[Any]) -> list[Any]:
    """The first non-dominated front of feasible individuals, each sequence once, by eq. (30)."""
    if not individuals:
        return []
    first = tools.sortNondominated(_ranked(individuals), len(individuals), first_front_only=True)[0]
    members: dict[tuple[int, ...], Any] = {}
    for r in first:
        if objectives(r.ref.evaluation)[0] < INFEASIBLE:
            members.setdefault(tuple(int(g) for g in r.ref), r.ref)
    return sorted(members.values(), key=lambda ind: objectives(ind.evaluation))


class ParetoGA(Algorithm):
    """NSGA-II (module docstring). The individuals' scalar fitness is the "sctm" ranking (eq. 30
    + 1e7 per penalised sample and 1e8 per unit of their depth), so the hall of fame's best is the
    best collision-free one."""

    energy = True
    score = staticmethod(selection_score)

    @classmethod
    def evaluated(cls, scenario: Scenario) -> Scenario:
        """Its objectives ignore the robustness measures: no twin, no fragile-use watch."""
        return scenario.without_robustness()

    def __init__(self, config: RunConfig, scenario: Scenario, state: RunState, hooks: Hooks) -> None:
        super().__init__(config, scenario, state, hooks)
        if config.settings.population % 4:
            raise ValueError(f"the pareto profile needs a population divisible by 4 (NSGA-II's tournaments "
                             f"pair them), got {config.settings.population}: set [ga] population")
        self._dcd = bind_rng(tools.selTournamentDCD, state.rng)
        self._stats = statistics()

    def _parents(self) -> list[Any]:
        ranked = _ranked(self.state.population)
        for members in tools.sortNondominated(ranked, len(ranked)):   # selTournamentDCD breaks ties by
            tools.emo.assignCrowdingDist(members)                      # crowding within each front
        return [r.ref for r in self._dcd(ranked, len(ranked))]

    def step(self, mapper: Mapper) -> Step:
        state, settings = self.state, self.config.settings
        gen = 0 if state.generation is None else state.generation + 1
        if gen == 0:
            children = self.initial_population()
        else:
            children = self.toolbox.vary(self._parents(), self.toolbox, settings.crossover_rate, 1.0)
            for child in children:   # sctm's run-level moves: they change switches, not single genes
                if state.rng.random() < SCTM_SETTINGS.run_mutation_probability:
                    ops.mut_runs(child, state.rng)
        evaluations = mapper([ops.as_genes(ind) for ind in children])
        failed = give_fitness(children, evaluations, [selection_score(ev) for ev in evaluations])
        pool = children if gen == 0 else state.population + children
        state.population = select(pool, settings.population)
        update_hall_of_fame(state.hall_of_fame, children)
        wall = self.hooks.lap()
        best = tools.selBest(state.population, 1)[0]
        state.logbook.record(gen=gen, nevals=len(children), **self._stats.compile(state.population), failed=failed,
                             best_collisions=int(best.evaluation.collisions), wall=wall,
                             front=len(front(state.population)))
        state.advance(gen, len(children), failed, wall)
        return self.recorded(Step(gen, Snapshot.take(state)))

