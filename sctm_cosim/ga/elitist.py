"""The paper's GA (Table 2, profile "paper"): elitist "best 10", uniform crossover, gene-wise mutation.

One generation:

1. the ``elite`` best individuals (``tools.selBest``) survive unchanged and are not evaluated
   again;
2. ``population - elite`` parents are drawn uniformly from the elite (``tools.selRandom``;
   the paper's "selection criteria: best 10"), or by 2-tournaments over the whole population
   when elite = 0;
3. ``algorithms.varAnd`` pairs them: each pair is crossed with probability ``crossover_rate``
   by ``operators.cx_uniform`` (DEAP's cxUniform, each gene swapped with probability
   ``swap_probability``), then every child goes through ``operators.mut_uniform_int`` over the
   laws with per-gene probability ``mutation_rate``;
4. the children are evaluated; the population is elite + children.

The draws of steps 2-3 depend on the population's size only, not on its individuals, so those
of generation g + 1 are drawn (``draw_plan``) while generation g is evaluated and applied in
numpy once its elite is known (``apply_plan``): the same children as DEAP's operators make, in
the order they make their draws.  With a parallel back-end generation g + 1 is sent as soon as
g is in, and g is recorded while g + 1 is evaluated.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from deap import tools

from .. import operators as ops
from ..backends import Mapper, chunk_edges
from ..evaluation import LAWS, Evaluation
from ..scenario import GASettings, Scenario
from ..scores import fitness_of
from .algorithm import Algorithm, Hooks, RunConfig, Step
from .records import statistics, update_hall_of_fame
from .state import RunState, Snapshot
from .toolbox import ELITE_ZERO_TOURNAMENT, give_fitness, individuals_of


@dataclass(frozen=True)
class Plan:
    """The random draws of one generation, in the order DEAP makes them: the parent selection,
    then ``varAnd``'s crossover pass over the pairs and its mutation pass with mutpb = 1."""

    aspirants: np.ndarray   # (children, 1 or tournament size): pool indices
    second: np.ndarray      # crossed pairs: children second - 1 and second swap genes where
    swap: np.ndarray        # (pairs, genes) int8: -1 (all bits set) where they swap, else 0
    mutated: tuple[np.ndarray, np.ndarray]   # (children, genes) positions that mutate
    laws: np.ndarray        # their new laws


def draw_plan(settings: GASettings, gene_count: int, rng: random.Random) -> Plan:
    """The ``Plan`` of one generation, drawn from ``rng`` exactly as ``select_parents`` +
    ``vary(parents, toolbox, crossover_rate, 1.0)`` of ``make_toolbox`` would draw."""
    n = settings.population - settings.elite
    pool = range(settings.elite if settings.elite > 0 else settings.population)
    k = 1 if settings.elite > 0 else ELITE_ZERO_TOURNAMENT
    aspirants = [[rng.choice(pool) for _ in range(k)] for _ in range(n)]   # selRandom's draws
    crossed = ops.pair_swap_masks(n // 2, gene_count, rng, settings.crossover_rate, settings.swap_probability)
    rows: list[int] = []
    cols: list[int] = []
    laws: list[int] = []
    for child in range(n):
        rng.random()   # varAnd's "< mutpb" draw; with mutpb = 1 every child is mutated
        for gene, law in ops.uniform_int_mutations(gene_count, rng, LAWS[0], LAWS[-1], settings.mutation_rate):
            rows.append(child)   # distinct genes of a child, so the order of assignment does not matter
            cols.append(gene)
            laws.append(law)
    return Plan(np.array(aspirants, dtype=np.intp).reshape(n, k),
                np.array([2 * pair + 1 for pair, _ in crossed], dtype=np.intp),
                -np.stack([mask for _, mask in crossed]).view(np.int8) if crossed
                else np.zeros((0, gene_count), np.int8),
                (np.array(rows, dtype=np.intp), np.array(cols, dtype=np.intp)), np.array(laws, dtype=np.int8))


def apply_plan(plan: Plan, genes: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The children's genes, a (children, genes) int8 row each, of ``plan`` applied to the
    parents' pool (the elite in selBest order, or the population): its ``genes`` and fitness
    ``values``, lower is better."""
    aspirants = plan.aspirants
    if aspirants.shape[1] == 1:
        parents = aspirants[:, 0]
    else:   # a tournament's winner: the best, the first on ties, as selTournament's max() picks it
        parents = aspirants[np.arange(len(aspirants)), np.argmin(values[aspirants], axis=1)]
    children: np.ndarray = genes[parents]
    if len(plan.second):   # all pairs at once: the rows of each pair are disjoint from the others'
        a, b = children[plan.second - 1], children[plan.second]
        swap = (a ^ b) & plan.swap   # the XOR swap where masked (much faster than np.where on int8)
        children[plan.second - 1], children[plan.second] = a ^ swap, b ^ swap
    children[plan.mutated] = plan.laws
    return children


@dataclass(frozen=True)
class Generation:
    """A population as the GA selects from it: its individuals, their genes (an int8 row each)
    and fitness values, in the same order."""

    individuals: list[Any]
    genes: np.ndarray
    values: np.ndarray

    @classmethod
    def of(cls, population: list[Any]) -> Generation:
        """From evaluated individuals (the start of a run or of a resume)."""
        return cls(list(population), np.stack([ops.as_genes(ind) for ind in population]),
                   np.array([ind.fitness.values[0] for ind in population], dtype=float))

    def best(self, k: int) -> Generation:
        """The ``k`` best, as ``tools.selBest`` orders them: by fitness, ties in population order
        (a stable sort ascending in the value is its stable sort descending in the weighted one)."""
        order = np.argsort(self.values, kind="stable")[:k]
        return Generation([self.individuals[i] for i in order], self.genes[order], self.values[order])


@dataclass
class Sent:
    """One generation on its way through the back-end."""

    gen: int
    elite: Generation
    offspring: list[Any]
    genes: np.ndarray   # the offspring's
    pending: list[Callable[[], list[Evaluation]]]
    rng_state: tuple[Any, ...]   # the generator's state at this generation's end: what its checkpoint stores
    plan: Plan | None   # the next generation's draws, made while this one is evaluated


class ElitistGA(Algorithm):
    """The paper's GA (module docstring), pipelined over the back-end."""

    @classmethod
    def evaluated(cls, scenario: Scenario) -> Scenario:
        """Eq. (30) alone ranks here: no twin, no fragile-use watch."""
        return scenario.without_robustness()

    def __init__(self, config: RunConfig, scenario: Scenario, state: RunState, hooks: Hooks) -> None:
        super().__init__(config, scenario, state, hooks)
        self._stats = statistics()
        self._ahead: Sent | None = None       # the next generation, sent while one is recorded
        self._plan: Plan | None = None        # its draws, made ahead
        self._parents: Generation | None = None   # the last generation, as arrays

    @property
    def in_flight(self) -> bool:
        return self._ahead is not None

    def send(self, mapper: Mapper, gen: int) -> Sent:
        """Send generation ``gen`` (0: the random population), then draw the next one's plan."""
        state, settings, n = self.state, self.config.settings, self.scenario.gene_count
        if gen == 0:
            genes = np.stack([ops.as_genes(ind) for ind in self.initial_population()])
            elite = Generation([], genes[:0], np.zeros(0))
        else:
            population = self._parents if self._parents is not None else Generation.of(state.population)
            elite = population.best(settings.elite)   # selBest
            plan = self._plan if self._plan is not None else draw_plan(settings, n, state.rng)
            pool = elite if settings.elite > 0 else population
            genes = apply_plan(plan, pool.genes, pool.values)
        edges = chunk_edges(len(genes), mapper.batch_parts)
        pending = [mapper.submit(genes[lo:hi]) for lo, hi in edges]
        offspring = individuals_of(genes)   # made while the back-end evaluates
        rng_state = state.rng.getstate()
        return Sent(gen, elite, offspring, genes, pending, rng_state,
                    draw_plan(settings, n, state.rng) if gen < self.config.last_ga else None)

    def step(self, mapper: Mapper) -> Step:
        gen = 0 if self.state.generation is None else self.state.generation + 1
        sent = self._ahead or self.send(mapper, gen)
        self._ahead, self._plan = None, sent.plan
        evaluations = [ev for collect in sent.pending for ev in collect()]
        values = [fitness_of(ev) for ev in evaluations]
        self._parents = Generation(sent.elite.individuals + sent.offspring,
                                   np.concatenate([sent.elite.genes, sent.genes]),
                                   np.concatenate([sent.elite.values, values]))
        wall = self.hooks.lap()
        try:   # serially, sending is evaluating: there g + 1 waits until g is recorded
            if sent.gen < self.config.last_ga and not self.hooks.stop_requested() and mapper.kind != "serial":
                self._ahead = self.send(mapper, sent.gen + 1)
        finally:   # generation g is kept even if sending g + 1 failed
            self._record(sent, evaluations, values, wall)
            self.recorded(Step(sent.gen, Snapshot.take(self.state, sent.rng_state)))
        return self.last  # type: ignore[return-value]

    def _record(self, sent: Sent, evaluations: list[Evaluation], values: list[float], wall: float) -> None:
        state = self.state
        failed = give_fitness(sent.offspring, evaluations, values)
        state.population = self._parents.individuals  # type: ignore[union-attr]
        # the elite is in the hall of fame already (or never gets in): the offspring suffice
        update_hall_of_fame(state.hall_of_fame, sent.offspring)
        best = tools.selBest(state.population, 1)[0]
        state.logbook.record(gen=sent.gen, nevals=len(evaluations), **self._stats.compile(state.population),
                             failed=failed, best_collisions=int(best.evaluation.collisions),
                             wall=wall)
        state.advance(sent.gen, len(evaluations), failed, wall)
