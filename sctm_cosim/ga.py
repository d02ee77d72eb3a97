"""The genetic algorithm of the SCTM (Table 2): DEAP, elitist "best 10", resumable.

A chromosome is ``gene_count`` law numbers in ``LAWS`` = (1, 2, 3); its fitness is
``Evaluation.total`` of eq. (30), minimised.  One generation (profile "paper"):

1. the ``elite`` best individuals (``tools.selBest``) survive unchanged; they are not
   evaluated again (their fitness stays valid);
2. ``population - elite`` parents are drawn uniformly from the elite
   (``tools.selRandom``; the paper's "selection criteria: best 10");
3. ``algorithms.varAnd`` pairs them: each pair is crossed with probability
   ``crossover_rate`` by ``operators.cx_uniform`` (DEAP's ``cxUniform`` draw for draw, in
   bulk: each gene swapped with probability ``swap_probability``), then every child goes through ``operators.mut_uniform_int(low=1,
   up=3)`` with per-gene probability ``mutation_rate`` (DEAP's ``mutUniformInt`` in
   distribution, drawn by geometric skipping: a few draws a child instead of 1000, which
   took the master a third of the time it spent per generation);
4. the children are evaluated; the population is elite + children.

With ``elite = 0`` there is nothing to parent from, so parents are picked by
2-tournaments over the whole population instead.  A candidate whose simulation failed
(``Evaluation.error`` set, or a non-finite total) gets ``FAILED_FITNESS`` (inf, the worst)
and is counted in the logbook's ``failed`` column and ``GAResult.failed``.

Random numbers
--------------
Every draw of a run comes from ONE ``random.Random(seed)`` owned by the run: gene
initialisation calls its ``choice``, ``mut_uniform_int`` and ``cx_uniform`` take it as an
argument, and DEAP's operators (``selRandom``, ``selTournament``, ``varAnd``) are used as *rebound
copies*: the same code objects with a globals dictionary in which the name ``random``
is the run's generator instead of the ``random`` module (``_bind_rng``).  The global
``random`` module is never read nor reseeded.  This was preferred over swapping the
global generator's state in and out (``random.setstate``) under a lock: a lock only
excludes code that takes it, and Dask's client threads draw from the global generator
at any time, so a swapped-in state could be consumed by them (breaking reproducibility)
and theirs by us.  The rebound copies touch no shared state and need no lock.
``_bind_rng`` checks that each operator really names ``random`` as a global, so a
future DEAP that imports its functions differently fails loudly instead of silently
using the global generator.  Evaluation order cannot matter either: a mapper returns
results in submission order and evaluations are independent (fmi2Reset each time), so
serial, pool and Dask runs with the same seed give identical results.  In profile "paper"
the draws of steps 2-3 depend on the population's size only, not on its individuals, so
those of generation g + 1 are made while generation g is evaluated (``_Plan``), in the
order selRandom and varAnd make them; the children are the same.

Checkpoints and signals
-----------------------
With ``checkpoint=path`` the state after every ``checkpoint_every``-th generation
(generation 0 included), after the last one, and when an error stops the run, is
written atomically (see ``checkpoint.py``).  While ``run_ga`` runs in the main thread it handles SIGINT and
SIGTERM (the previous handlers are restored on return): the first signal lets the
current generation finish, then the checkpoint of that (last complete) generation is
written and ``GAInterrupted`` (a ``KeyboardInterrupt``) is raised carrying its path; a
second signal abandons the current generation at once and writes the checkpoint of the
generation before it.  ``resume=True`` continues from the checkpoint to exactly the
result an uninterrupted run would have given.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import random
import signal
import sys
import threading
import time
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np
from deap import algorithms, base, creator, tools

from .checkpoint import (CheckpointData, CheckpointError, check_checkpoint, read_checkpoint, save_checkpoint,
                         scenario_fingerprint)
from .evaluation import FAILED_FITNESS, LAWS, Evaluation
from . import operators as ops
from .backends import Mapper, make_mapper
from .refine import refine
from .scenario import GASettings, Scenario

__all__ = ["GAResult", "GAInterrupted", "GAProfile", "PROFILES", "DEFAULT_PROFILE", "HALL_OF_FAME_SIZE", "LOGBOOK_HEADER",
           "run_ga", "make_toolbox", "fitness_of"]

if not hasattr(creator, "SCTMFitness"):
    creator.create("SCTMFitness", base.Fitness, weights=(-1.0,))


def _deepcopy_individual(self: Any, memo: dict) -> Any:
    """Deep copy of an individual: genes are ints and ``evaluation`` is immutable, so only the
    fitness needs copying (``copy.deepcopy`` of a 1000-gene list costs 100 times more, and
    creator's ``__init__``, which builds a fresh fitness first, 10 times more)."""
    new = list.__new__(self.__class__)
    list.__init__(new, self)
    new.__dict__.update(self.__dict__)
    new.fitness = self.fitness.__deepcopy__(memo)
    return new


if not hasattr(creator, "SCTMIndividual"):
    creator.create("SCTMIndividual", list, fitness=creator.SCTMFitness, __deepcopy__=_deepcopy_individual)

HALL_OF_FAME_SIZE = 10
ELITE_ZERO_TOURNAMENT = 2   # tournament size of the parent selection when elite = 0
LOGBOOK_HEADER = ("gen", "nevals", "min", "avg", "max", "failed", "best_collisions", "wall")
"""Logbook columns: ``min`` over the population (inf if all failed), ``avg`` and ``max`` over
its finite fitnesses (nan if none), ``failed`` = failed evaluations in that generation,
``best_collisions`` = penalised samples of the generation's best, ``wall`` = seconds the
generation took (variation + evaluation; the only column that differs between identical runs)."""


# --------------------------------------------------------------------------- profiles


@dataclass(frozen=True)
class GAProfile:
    """A named set of GA settings applied over the scenario's ``[ga]`` table (None = keep)."""

    name: str
    description: str
    population: int | None = None
    elite: int | None = None
    generations: int | None = None
    algorithm: str = "elitist"
    """"elitist": the paper's generation (module docstring); "sctm": see ``SCTM_ALGORITHM``."""

    def __str__(self) -> str:
        return self.description

    def apply(self, ga: GASettings) -> GASettings:
        """The scenario's settings with this profile's values put in."""
        changes = {k: v for k in ("population", "elite", "generations")
                   if (v := getattr(self, k)) is not None}
        return dataclasses.replace(ga, **changes)


PROFILES: dict[str, GAProfile] = {
    "paper": GAProfile("paper", "the scenario's [ga] table as it is: Table 2 of the paper in the "
                                "shipped scenarios (population 100, uniform crossover 0.6, mutation "
                                "1/1000, best 10)"),
    "quick": GAProfile("quick", "population 20, elite 4, 20 generations, other settings from the "
                                "scenario: for trying a scenario out", population=20, elite=4, generations=20),
    "sctm": GAProfile("sctm", "(mu + lambda) GA ranked by eq. 30 + 1e7 per penalised sample: 3-tournaments, uniform "
                              "crossover, gene-wise + run-level mutation (switch shift/flip/insert/delete; after 20 % "
                              "of the generations also: hold one law to the end), duplicates not re-evaluated, a fresh "
                              "population when the best's collisions stall;\n"
                              "      for 6/7 of the population x generations budget, then a compass search on the "
                              "best one's switch times that also steers the final state to within 5e-4",
                      algorithm="sctm"),
}


DEFAULT_PROFILE = "sctm"
"""The profile of ``run_ga`` and ``sctm-cosim run`` when none is named: it met the issue's
targets (collision-free, final state within 1e-3, lower eq. 30 than "paper") on the 10
runs of docs/REPRODUCTION.md; "paper" is the reference reproduction of the publication."""


def _profile(name: str) -> GAProfile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown GA profile {name!r}: choose one of {', '.join(PROFILES)}") from None


# --------------------------------------------------------------------------- operators


def _global_names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _global_names(const)
    return names


def _bind_rng(func: Callable, rng: random.Random, **overrides: Any) -> Callable:
    """A copy of ``func`` whose global name ``random`` refers to ``rng`` (and ``overrides``'s
    names to their values, e.g. selTournament's ``selRandom`` to a bound selRandom).

    The copy shares ``func``'s code; only its globals dictionary differs, so the module's
    own function and the global ``random`` module are untouched.
    """
    if not _global_names(func.__code__) & {"random", *overrides}:
        raise RuntimeError(f"{func.__module__}.{func.__qualname__} does not use the random module "
                           "by name; sctm_cosim.ga cannot give it its own generator")
    namespace = dict(func.__globals__)
    namespace["random"] = rng
    namespace.update(overrides)
    bound = types.FunctionType(func.__code__, namespace, func.__name__, func.__defaults__, func.__closure__)
    bound.__kwdefaults__ = func.__kwdefaults__
    bound.__doc__ = func.__doc__
    bound.__qualname__ = func.__qualname__
    return bound


def make_toolbox(settings: GASettings, gene_count: int, rng: random.Random) -> base.Toolbox:
    """The DEAP toolbox of a run: every operator draws from ``rng`` only.

    Registered: ``individual``, ``population``, ``mate`` (operators.cx_uniform: DEAP's
    cxUniform, draw for draw), ``mutate``
    (operators.mut_uniform_int 1..3), ``select_elite`` (selBest), ``select_parents`` (selRandom, or
    2-tournaments when elite = 0) and ``vary`` (varAnd).
    """
    tb = base.Toolbox()
    tb.register("gene", rng.choice, LAWS)
    tb.register("individual", tools.initRepeat, creator.SCTMIndividual, tb.gene, gene_count)

    def population(n: int) -> list:
        """``tools.initRepeat(list, tb.individual, n)``: the same genes and draws, drawn in bulk."""
        flat = ops.choices(rng, LAWS, n * gene_count)
        return [creator.SCTMIndividual(flat[k:k + gene_count]) for k in range(0, n * gene_count, gene_count)]

    tb.register("population", population)
    tb.register("mate", ops.cx_uniform, rng=rng, indpb=settings.swap_probability)
    tb.register("mutate", ops.mut_uniform_int, rng=rng, low=LAWS[0], up=LAWS[-1],
                indpb=settings.mutation_rate)
    tb.register("select_elite", tools.selBest)
    sel_random = _bind_rng(tools.selRandom, rng)
    if settings.elite > 0:
        tb.register("select_parents", sel_random)
    else:
        tb.register("select_parents", _bind_rng(tools.selTournament, rng, selRandom=sel_random),
                    tournsize=ELITE_ZERO_TOURNAMENT)
    tb.register("vary", _bind_rng(algorithms.varAnd, rng))
    return tb


def fitness_of(evaluation: Evaluation) -> float:
    """The GA's fitness of an evaluation: its total, or FAILED_FITNESS if it failed."""
    if evaluation.error is not None or not math.isfinite(evaluation.total):
        return FAILED_FITNESS
    return float(evaluation.total)


# --------------------------------------------------------------------------- profile "sctm"


@dataclass(frozen=True)
class SCTMAlgorithm:
    """Constants of the "sctm" profile (the researcher's algorithm "G").

    Per generation ``population - elite`` children are made one at a time: two
    ``tournament_size``-tournaments over the whole population pick the parents, with
    probability ``crossover_rate`` ``cx_uniform`` (DEAP's cxUniform, ``swap_probability``) crosses copies of
    them and the first child is kept; the child then goes through ``mut_uniform_int(1, 3,
    mutation_rate)``, with probability ``run_mutation_probability`` one
    ``operators.mut_runs`` move (its default weights: shift 0.5, flip 0.1, insert 0.25,
    delete 0.15) and, in generations after ``hold_after`` of the GA's generations, with
    probability ``hold_probability`` one ``operators.mut_hold_suffix`` (one law from a
    uniform gene to the end).  The hold is what makes the profile reach the goal: near the
    goal every further switch of a random sequence kicks the uncontrolled coordinate away
    (law 2 saturates at theta = pi), so the paper's GA keeps a chattering tail; cutting it
    off at a good place lowers eq. (30) 4 to 10 times in one move.  It waits for the first
    20 % of the generations because it is so strong: used from generation 1 it lets the
    straight-to-the-goal sequences, which cross Case 1's obstacle, take the population over
    before a detour has been found (seen on 2 of 10 runs; none with the delay).  A child with the genes of an individual of the population or of an
    earlier child of the same generation takes that one's evaluation instead of being
    evaluated.  Survivors: the ``population`` best of parents + children.  Ranking
    (selection, survival, hall of fame): ``selection_score`` = eq. (30) +
    ``collision_weight`` * penalised samples.

    Restart: a population whose best still has penalised samples, their number unchanged
    for ``restart_after`` of the GA's generations (at least 2), is replaced by a fresh random
    one (logbook ``phase`` "restart"; the hall of fame is kept), in the GA's first half
    only; the hold move's delay counts from the restart.  Such a population has converged
    on a path through an obstacle and does not leave it: the penalty counts samples and
    says nothing of how far inside they are (seen on 2 of 10 runs at seeds 1-5 before this
    rule, stuck from about generation 15 to the end).

    Budget: ``population * generations`` evaluations (``generations`` = the run's target,
    ``max(1, ...)``).  The GA runs the largest number of generations G < target whose
    evaluations cannot exceed ``ga_share`` of the budget even without duplicates and
    restarts (a restart evaluates ``elite`` more than a generation's children); then
    ``refine.refine`` spends the rest (budget - evaluations used, so duplicates saved by
    the GA go to the refinement and restarts come out of it) on the hall of fame's best,
    minimising
    ``refine_objective`` = selection score + ``final_weight`` * sum over the 6 final-state
    components of max(0, |x - x_goal| - ``final_tolerance``)^2.
    """

    tournament_size: int = 3
    run_mutation_probability: float = 0.3
    hold_probability: float = 0.1
    hold_after: float = 0.2
    restart_after: float = 0.05
    collision_weight: float = 1e7
    ga_share: tuple[int, int] = (6, 7)
    final_tolerance: float = 5e-4
    final_weight: float = 1e10


SCTM_ALGORITHM = SCTMAlgorithm()


def selection_score(evaluation: Evaluation) -> float:
    """The "sctm" ranking: eq. (30) + 1e7 per penalised sample (FAILED_FITNESS if failed)."""
    f = fitness_of(evaluation)
    if not math.isfinite(f):
        return FAILED_FITNESS
    return f + SCTM_ALGORITHM.collision_weight * int(evaluation.collisions)


def refine_objective(evaluation: Evaluation, goal: tuple[float, ...]) -> float:
    """The "sctm" refinement's objective: selection score + 1e10 * sum of the squared
    final-state errors beyond 5e-4 (``goal`` = the scenario's goal q and q')."""
    f = selection_score(evaluation)
    state = evaluation.final_state
    if not math.isfinite(f) or len(state) != len(goal) or not all(math.isfinite(x) for x in state):
        return FAILED_FITNESS
    a = SCTM_ALGORITHM
    excess = sum(max(0.0, abs(x - g) - a.final_tolerance) ** 2 for x, g in zip(state, goal))
    return f + a.final_weight * excess


def _sctm_plan(settings: GASettings, target: int) -> tuple[int, int]:
    """(budget, last GA generation G) of an "sctm" run to ``target`` generations."""
    budget = settings.population * max(target, 1)
    share_num, share_den = SCTM_ALGORITHM.ga_share
    ga_budget = budget * share_num // share_den
    lam = settings.population - settings.elite
    ga_last = max(0, (ga_budget - settings.population) // lam)
    return budget, min(ga_last, max(target - 1, 0))


def _fitness(ind: Any) -> float:
    return ind.fitness.values[0]


def _min(values: list[float]) -> float:
    return float(min(values))


def _finite_mean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def _finite_max(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(max(finite)) if finite else math.nan


def _statistics() -> tools.Statistics:
    stats = tools.Statistics(key=_fitness)
    stats.register("min", _min)
    stats.register("avg", _finite_mean)
    stats.register("max", _finite_max)
    return stats


# --------------------------------------------------------------------------- results


@dataclass
class GAResult:
    """Outcome of ``run_ga``.

    ``best_genes`` (int8) and ``best`` are the hall of fame's first entry, the best
    candidate ever evaluated.  ``evaluations`` and ``failed`` count every evaluation of
    the run (before a resume too); ``wall_time`` is the sum of the logbook's ``wall``
    column (generations only, no pool or cluster start-up); ``generations`` is the
    number of the last completed generation (0 = only the initial population).

    Profile "sctm": ``best_genes``/``best`` are the refinement's result (the hall of
    fame's first entry if the refinement found nothing better by ``refine_objective``);
    the hall of fame is ranked by ``selection_score`` (its entries' ``fitness.values``)
    and holds the refined sequence only if it ranks there; ``ga_generations`` is the
    GA's last generation G (``phase`` "ga", or "restart" where the population was
    replaced), the logbook rows G+1..``generations`` (``phase`` "refine")
    are the refinement's ``refine_evaluations`` evaluations; ``evaluations`` and
    ``wall_time`` include them.  For the other profiles ``ga_generations`` =
    ``generations`` and ``refine_evaluations`` = 0.
    """

    best_genes: np.ndarray
    best: Evaluation
    logbook: tools.Logbook
    hall_of_fame: tools.HallOfFame
    evaluations: int
    failed: int
    wall_time: float
    generations: int
    seed: int
    profile: str = DEFAULT_PROFILE
    ga_generations: int | None = None
    refine_evaluations: int = 0


class GAInterrupted(KeyboardInterrupt):
    """``run_ga`` stopped on SIGINT/SIGTERM; ``checkpoint`` holds the last complete generation."""

    def __init__(self, signal_name: str, generation: int | None, checkpoint: Path | None):
        self.signal_name = signal_name
        self.generation = generation
        self.checkpoint = checkpoint
        if generation is None:
            msg = f"GA interrupted by {signal_name} before generation 0 was complete; nothing to resume"
        elif checkpoint is None:
            msg = (f"GA interrupted by {signal_name} after generation {generation}; no checkpoint "
                   "path was given, so the run cannot be resumed")
        else:
            msg = (f"GA interrupted by {signal_name} after generation {generation}; checkpoint written "
                   f"to {checkpoint}; continue with run_ga(..., checkpoint={str(checkpoint)!r}, resume=True)")
        super().__init__(msg)


class _Abandon(BaseException):
    """Raised by the signal handler on a second signal: drop the current generation."""


class _SignalGuard:
    """SIGINT/SIGTERM handling while run_ga runs (main thread only); restores the old handlers."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: str | None = None
        self.count = 0
        self.critical = False     # writing a checkpoint: never raise
        self.abandonable = False  # inside the generation loop: a second signal may raise
        self._old: dict[int, Any] = {}

    def __enter__(self) -> "_SignalGuard":
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.getsignal(sig)
                signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.count += 1
        self.received = signal.Signals(signum).name
        if self.count == 1:
            print(f"sctm-cosim: {self.received} received: finishing the current generation, then writing "
                  "the checkpoint (send it again to stop sooner)", file=sys.stderr, flush=True)
        elif self.abandonable and not self.critical:
            raise _Abandon()

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()


# --------------------------------------------------------------------------- run state


@dataclass
class _State:
    rng: random.Random
    seed: int
    population: list
    hall_of_fame: tools.HallOfFame
    logbook: tools.Logbook
    generation: int | None  # last complete generation
    evaluations: int = 0
    failed: int = 0
    wall_time: float = 0.0
    # profile "sctm" only: set once the refinement is complete
    best: Any = None
    refined: bool = False
    ga_generation: int | None = None
    refine_evaluations: int = 0


def _new_logbook() -> tools.Logbook:
    logbook = tools.Logbook()
    logbook.header = list(LOGBOOK_HEADER)
    return logbook


def _individual(genes: Any, evaluation: Evaluation, score: Callable[[Evaluation], float] = fitness_of) -> Any:
    ind = creator.SCTMIndividual(int(g) for g in genes)
    ind.evaluation = evaluation
    ind.fitness.values = (score(evaluation),)
    return ind


_EVALUATION_FIELDS = tuple(f.name for f in dataclasses.fields(Evaluation))


def _pack(ind: Any) -> tuple[bytes, dict[str, Any]]:
    ev = ind.evaluation
    return np.asarray(ind, dtype=np.int8).tobytes(), {k: getattr(ev, k) for k in _EVALUATION_FIELDS}


def _unpack(item: tuple[bytes, dict[str, Any]], score: Callable[[Evaluation], float] = fitness_of) -> Any:
    genes, ev = item
    ev = dict(ev)
    ev["final_state"] = tuple(ev["final_state"])
    return _individual(np.frombuffer(genes, dtype=np.int8), Evaluation(**ev), score)


@dataclass(frozen=True)
class _Snapshot:
    """The state after a complete generation, by reference: cheap enough to take every
    generation (individuals are never changed in place, a new population list is made each
    generation, and the logbook only grows); turned into CheckpointData only to be written."""

    generation: int
    population: list
    hall_of_fame: list
    logbook_length: int
    rng_state: tuple
    evaluations: int
    failed: int
    wall_time: float
    best: Any = None  # "sctm" after the refinement: the run's best, stored first in hall_of_fame

    @classmethod
    def take(cls, state: _State, rng_state: tuple | None = None) -> "_Snapshot":
        """``rng_state``: the generator's state at the generation's end, if it has since
        drawn ahead (the elitist loop draws the next generation's plan early)."""
        return cls(int(state.generation), state.population, list(state.hall_of_fame.items),  # type: ignore[arg-type]
                   len(state.logbook), state.rng.getstate() if rng_state is None else rng_state,
                   state.evaluations, state.failed, state.wall_time)

    def data(self, state: _State, identity: dict[str, Any]) -> CheckpointData:
        return CheckpointData(
            **identity,
            seed=state.seed,
            generation=self.generation,
            rng_state=self.rng_state,
            population=[_pack(ind) for ind in self.population],
            hall_of_fame=[_pack(ind) for ind in ([self.best] if self.best is not None else [])
                          + self.hall_of_fame],
            logbook=[dict(rec) for rec in state.logbook[: self.logbook_length]],
            evaluations=self.evaluations,
            failed=self.failed,
            wall_time=self.wall_time,
        )


def _identity(scenario: Scenario, profile: str, settings: GASettings,
              target: int | None = None) -> dict[str, Any]:
    """The checkpoint fields that name the run's scenario and settings; ``target``: the
    generations an "sctm" run was started with (its budget; resuming needs the same)."""
    return dict(
        fingerprint=scenario_fingerprint(scenario),
        scenario_toml=scenario.with_overrides(
            ga=dataclasses.replace(scenario.ga, generations=1, seed=0, checkpoint_every=1)).to_toml(),
        scenario_name=scenario.name,
        profile=profile,
        settings=dataclasses.asdict(settings) | ({} if target is None else {"target_generations": target}),
    )


def _restore(data: CheckpointData, path: Path,
             score: Callable[[Evaluation], float] = fitness_of) -> _State:
    """The run state of a checkpoint.  An "sctm" checkpoint written after the refinement
    (its logbook has ``phase`` "refine" rows) stores the run's best first in hall_of_fame."""
    try:
        rng = random.Random()
        rng.setstate(data.rng_state)
        population = [_unpack(item, score) for item in data.population]
        hof_items = [_unpack(item, score) for item in data.hall_of_fame]
        refine_rows = [rec for rec in data.logbook if rec.get("phase") == "refine"]
        best = hof_items.pop(0) if refine_rows else None
        hof = tools.HallOfFame(HALL_OF_FAME_SIZE)
        hof.items = hof_items
        hof.keys = [ind.fitness for ind in reversed(hof.items)]
        logbook = _new_logbook()
        for rec in data.logbook:
            logbook.record(**rec)
        ga_rows = [rec["gen"] for rec in data.logbook if rec.get("phase") != "refine"]
    except (TypeError, ValueError, KeyError, IndexError) as exc:
        raise CheckpointError(path, f"corrupt: the saved GA state is malformed ({exc})") from None
    return _State(rng=rng, seed=data.seed, population=population, hall_of_fame=hof, logbook=logbook,
                  generation=data.generation, evaluations=data.evaluations, failed=data.failed,
                  wall_time=data.wall_time, best=best, refined=bool(refine_rows),
                  ga_generation=ga_rows[-1] if ga_rows else None,
                  refine_evaluations=sum(int(rec["nevals"]) for rec in refine_rows))


def _update_hall_of_fame(hof: tools.HallOfFame, individuals: list) -> None:
    """``hof.update(individuals)``, after dropping those it would reject at once: when it is
    full, an individual no better than its worst entry (whose fitness only rises during the
    update) is never inserted.  The same hall of fame, in a tenth of the time."""
    if len(hof) >= hof.maxsize > 0:
        worst = hof[-1].fitness.wvalues
        individuals = [ind for ind in individuals if not ind.fitness.wvalues <= worst]   # DEAP's ">"
    if individuals:
        hof.update(individuals)


def _collect(pending: list[tuple[list, Callable[[], list[Evaluation]]]],
             score: Callable[[Evaluation], float]) -> tuple[int, int]:
    """Wait for each (individuals, collect) in order and give the individuals their
    evaluations and ``score`` fitness; returns (evaluations, failed)."""
    failed = nevals = 0
    for inds, collect in pending:
        evaluations = collect()
        failed += _give_fitness(inds, evaluations, [score(ev) for ev in evaluations])
        nevals += len(inds)
    return nevals, failed


def _chunk_edges(n: int, parts: int) -> list[tuple[int, int]]:
    """(lo, hi) index ranges splitting n candidates into ``parts`` submit chunks (fewer if n is smaller)."""
    parts = max(1, min(n, parts))
    edges = [round(k * n / parts) for k in range(parts + 1)]
    return list(zip(edges[:-1], edges[1:]))


@dataclass(frozen=True)
class _Plan:
    """The random draws of one elitist generation, in the order DEAP makes them: the parent
    selection (``selRandom`` over the elite, or ``selTournament`` over the population when
    elite = 0), then ``varAnd``'s crossover pass over the pairs and its mutation pass with
    mutpb = 1.  None of them depends on the individuals, only on the sizes, so the next
    generation's plan is drawn, as index arrays, while this generation is evaluated
    (``_draw_plan``) and applied once the elite is known (``_apply_plan``): the master's
    serial work between two generations shrinks to a few numpy operations."""

    aspirants: np.ndarray   # (children, 1 or tournament size): pool indices
    second: np.ndarray      # crossed pairs: children second - 1 and second swap genes where
    swap: np.ndarray        # (pairs, genes) int8: -1 (all bits set) where they swap, else 0
    mutated: tuple[np.ndarray, np.ndarray]   # (children, genes) positions that mutate
    laws: np.ndarray        # their new laws


def _draw_plan(settings: GASettings, gene_count: int, rng: random.Random) -> _Plan:
    """``_Plan`` of one generation of ``make_toolbox``'s operators, drawn from ``rng`` exactly
    as ``select_parents`` + ``vary(parents, toolbox, crossover_rate, 1.0)`` would draw."""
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
    return _Plan(np.array(aspirants, dtype=np.intp).reshape(n, k),
                 np.array([2 * pair + 1 for pair, _ in crossed], dtype=np.intp),
                 -np.stack([mask for _, mask in crossed]).view(np.int8) if crossed
                 else np.zeros((0, gene_count), np.int8),
                 (np.array(rows, dtype=np.intp), np.array(cols, dtype=np.intp)), np.array(laws, dtype=np.int8))


def _apply_plan(plan: _Plan, genes: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The children's genes, one (children, genes) int8 row each, of ``plan`` applied to the
    parents' pool (the elite in selBest order, or the population): its ``genes`` and fitness
    ``values``, lower is better."""
    aspirants = plan.aspirants
    if aspirants.shape[1] == 1:
        parents = aspirants[:, 0]
    else:   # a tournament's winner: the best, the first on ties, as selTournament's max() picks it
        parents = aspirants[np.arange(len(aspirants)), np.argmin(values[aspirants], axis=1)]
    children = genes[parents]
    if len(plan.second):   # all pairs at once: the rows of each pair are disjoint from the others'
        a, b = children[plan.second - 1], children[plan.second]
        swap = (a ^ b) & plan.swap   # the XOR swap where masked: 15 times faster than np.where on int8
        children[plan.second - 1], children[plan.second] = a ^ swap, b ^ swap
    children[plan.mutated] = plan.laws
    return children


@dataclass(frozen=True)
class _Generation:
    """A population as the elitist loop selects from it: its individuals, their genes (one
    int8 row each) and fitness values, in the same order."""

    individuals: list
    genes: np.ndarray
    values: np.ndarray

    @classmethod
    def of(cls, population: list) -> _Generation:
        """From evaluated individuals (the start of a run or of a resume)."""
        return cls(list(population), np.stack([ops.as_genes(ind) for ind in population]),
                   np.array([ind.fitness.values[0] for ind in population], dtype=float))

    def best(self, k: int) -> _Generation:
        """The ``k`` best, as ``tools.selBest`` orders them: by fitness, ties in population order
        (a stable sort ascending in the value is its stable sort descending in the weighted one)."""
        order = np.argsort(self.values, kind="stable")[:k]
        return _Generation([self.individuals[i] for i in order], self.genes[order], self.values[order])


def _submit(mapper: Mapper, genes: np.ndarray) -> tuple[list, list[tuple[list, Callable[[], list[Evaluation]]]]]:
    """Send ``genes`` (a row a candidate) to the mapper in its submit chunks, then make their
    individuals while they are evaluated; returns (individuals, pending): the individuals of each
    chunk and its collect."""
    edges = _chunk_edges(len(genes), mapper.batch_parts)
    collects = [mapper.submit(genes[lo:hi]) for lo, hi in edges]
    n = genes.shape[1]
    flat = np.ascontiguousarray(genes, dtype=np.int8).tobytes()   # laws are >= 0: bytes read as the ints
    individuals = [creator.SCTMIndividual(flat[k:k + n]) for k in range(0, len(flat), n)]
    return individuals, [(individuals[lo:hi], c) for (lo, hi), c in zip(edges, collects)]


@dataclass
class _Sent:
    """One elitist generation on its way through the mapper."""

    gen: int
    elite: _Generation
    offspring: list
    genes: np.ndarray   # the offspring's
    pending: list
    rng_state: tuple   # the generator's state at this generation's end: what its checkpoint stores
    plan: _Plan | None  # the next generation's draws, made while this one is evaluated


def _send_elitist(state: _State, toolbox: base.Toolbox, settings: GASettings, gene_count: int,
                  mapper: Mapper, plan: _Plan | None, gen: int, last: int,
                  parents: _Generation | None) -> _Sent:
    """Send generation ``gen`` of the paper's GA (module docstring; 0: the random population)
    to the mapper; ``parents`` is generation gen - 1 (None: made from ``state.population``),
    ``plan`` the draws of ``gen`` if already made.  Once it is sent the draws of gen + 1 are
    made (up to ``last``)."""
    if gen == 0:
        genes = np.stack([ops.as_genes(ind) for ind in toolbox.population(n=settings.population)])
        elite = _Generation([], genes[:0], np.zeros(0))
    else:
        population = parents if parents is not None else _Generation.of(state.population)
        elite = population.best(settings.elite)   # selBest
        if plan is None:   # the first generation of a run or of a resume
            plan = _draw_plan(settings, gene_count, state.rng)
        pool = elite if settings.elite > 0 else population
        genes = _apply_plan(plan, pool.genes, pool.values)
    offspring, pending = _submit(mapper, genes)
    rng_state = state.rng.getstate()
    return _Sent(gen, elite, offspring, genes, pending, rng_state,
                 _draw_plan(settings, gene_count, state.rng) if gen < last else None)


def _receive_elitist(sent: _Sent) -> tuple[list[Evaluation], list[float], _Generation]:
    """Wait for a sent generation's evaluations; returns them, their fitness and the new
    population, whose offspring get their fitness later (``_give_fitness``), once the next
    generation is sent."""
    evaluations = [ev for _, collect in sent.pending for ev in collect()]
    values = [fitness_of(ev) for ev in evaluations]
    population = _Generation(sent.elite.individuals + sent.offspring, np.concatenate([sent.elite.genes, sent.genes]),
                             np.concatenate([sent.elite.values, values]))
    return evaluations, values, population


def _give_fitness(individuals: list, evaluations: list[Evaluation], values: list[float]) -> int:
    """Give each individual its evaluation and fitness; returns how many failed."""
    for ind, ev, value in zip(individuals, evaluations, values, strict=True):
        ind.evaluation = ev
        ind.fitness.values = (value,)
    return sum(not math.isfinite(v) for v in values)


def _record(state: _State, stats: tools.Statistics, gen: int, nevals: int, failed: int, wall: float) -> None:
    best = tools.selBest(state.population, 1)[0]
    state.logbook.record(gen=gen, nevals=nevals, **stats.compile(state.population), failed=failed,
                         best_collisions=int(best.evaluation.collisions), wall=wall)
    state.generation = gen
    state.evaluations += nevals
    state.failed += failed
    state.wall_time += wall


# --------------------------------------------------------------------------- profile "sctm": run parts


class _StopRefinement(Exception):
    """A signal arrived during the refinement: stop before its next batch."""


def _sctm_toolbox(settings: GASettings, gene_count: int, rng: random.Random) -> base.Toolbox:
    """``make_toolbox``'s operators, with parents picked by 3-tournaments over the population
    and ``mate_first``: the first child of ``mate``, all a child needs."""
    tb = make_toolbox(settings, gene_count, rng)
    tb.register("mate_first", ops.cx_uniform_first, rng=rng, indpb=settings.swap_probability)
    tb.register("select_parents", _bind_rng(tools.selTournament, rng, selRandom=_bind_rng(tools.selRandom, rng)),
                tournsize=SCTM_ALGORITHM.tournament_size)
    return tb


def _sctm_child(population: list, tb: base.Toolbox, settings: GASettings, rng: random.Random,
                hold: bool) -> Any:
    """One unevaluated child (see ``SCTMAlgorithm``); ``hold``: whether the hold-suffix move
    is used in this generation."""
    p1, p2 = tb.select_parents(population, 2)
    child = tb.clone(p1)
    if rng.random() < settings.crossover_rate:
        child = tb.mate_first(child, p2)
    tb.mutate(child)
    if rng.random() < SCTM_ALGORITHM.run_mutation_probability:
        ops.mut_runs(child, rng)
    if hold and rng.random() < SCTM_ALGORITHM.hold_probability:
        ops.mut_hold_suffix(child, rng)
    del child.fitness.values
    return child


def _sctm_offspring(population: list, tb: base.Toolbox, settings: GASettings, n_children: int,
                    rng: random.Random, hold: bool, mapper: Mapper) -> Iterator[Iterator[Any]]:
    """``n_children`` children of ``population`` as the mapper's submit chunks, each made
    lazily when ``_evaluate_unique`` reaches it (making the next overlaps evaluating the last;
    the draws are the same as making them all first)."""
    for lo, hi in _chunk_edges(n_children, mapper.stream_parts):
        yield (_sctm_child(population, tb, settings, rng, hold) for _ in range(lo, hi))


def _evaluate_unique(mapper: Mapper, evaluated: list, chunks: Iterable[Iterable[Any]]) -> tuple[list, int, int]:
    """Evaluate the candidates of ``chunks`` (ranked by ``selection_score``; each chunk is
    submitted once consumed), except those with the genes of an individual of ``evaluated``
    or of an earlier candidate: they take its evaluation.  Returns (candidates, evaluations,
    failed)."""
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
    nevals, failed = _collect(pending, selection_score)
    for ind, source in copies:
        ind.evaluation = source.evaluation
        ind.fitness.values = source.fitness.values
    return candidates, nevals, failed


def _sctm_epoch_start(logbook: tools.Logbook) -> int:
    """The generation the current "sctm" population started from: 0, or the last restart."""
    return max((int(rec["gen"]) for rec in logbook if rec.get("phase") == "restart"), default=0)


def _sctm_stuck(logbook: tools.Logbook, gen: int, start: int, ga_target: int) -> bool:
    """Whether generation ``gen`` restarts the "sctm" population that started at generation
    ``start`` (``SCTMAlgorithm``): its best still has penalised samples, their number has not
    fallen for ``restart_after`` of the GA's generations, and ``gen`` is in the GA's first
    half.  The GA's logbook rows are its generations 0, 1, ... in order."""
    window = max(2, round(SCTM_ALGORITHM.restart_after * ga_target))
    if 2 * gen > ga_target or gen - 1 - window < start:
        return False
    last, before = (int(logbook[g]["best_collisions"]) for g in (gen - 1, gen - 1 - window))
    return last > 0 and last >= before


def _sctm_generation(state: _State, toolbox: base.Toolbox, settings: GASettings, n_children: int,
                     mapper: Mapper, ga_target: int) -> tuple[int, int, int, str]:
    """The next generation of the "sctm" GA (``SCTMAlgorithm``; generation 0 or a restart: a
    random population).  Sets the population; returns (generation, evaluations, failed,
    logbook phase: "ga", or "restart")."""
    gen = 0 if state.generation is None else state.generation + 1
    start = _sctm_epoch_start(state.logbook)
    restart = gen > 0 and _sctm_stuck(state.logbook, gen, start, ga_target)
    if gen == 0 or restart:
        state.population = toolbox.population(n=settings.population)
        _, nevals, failed = _evaluate_unique(mapper, [], [state.population])
        return gen, nevals, failed, "restart" if restart else "ga"
    hold = gen - start > SCTM_ALGORITHM.hold_after * ga_target
    offspring, nevals, failed = _evaluate_unique(mapper, state.population, _sctm_offspring(
        state.population, toolbox, settings, n_children, state.rng, hold, mapper))
    # (mu + lambda); selBest's stable sort keeps parents first on ties
    state.population = tools.selBest(state.population + offspring, settings.population)
    return gen, nevals, failed, "ga"


def _record_sctm(state: _State, gen: int, nevals: int, failed: int, wall: float, best: Any,
                 totals: list[float], phase: str) -> None:
    """A logbook row of an "sctm" run: ``min`` is the eq. (30) fitness of the best by the
    profile's ranking, ``avg``/``max`` over ``totals`` (finite ones)."""
    state.logbook.record(gen=gen, nevals=nevals, min=fitness_of(best.evaluation), avg=_finite_mean(totals),
                         max=_finite_max(totals), failed=failed,
                         best_collisions=int(best.evaluation.collisions), wall=wall, phase=phase)
    state.generation = gen
    state.evaluations += nevals
    state.failed += failed
    state.wall_time += wall


def _sctm_refine(state: _State, mapper: Mapper, scenario: Scenario, settings: GASettings, target: int,
                 ga_last: int, guard: "_SignalGuard",
                 progress: Callable[[int, float], None] | None) -> None:
    """The "sctm" refinement of the hall of fame's best: logbook rows ga_last+1..target,
    each about an equal share of the remaining budget.  Raises _StopRefinement on a signal."""
    goal = tuple(float(v) for v in (*scenario.goal_q, *scenario.goal_qd))
    budget_total, _ = _sctm_plan(settings, target)
    budget = max(0, budget_total - state.evaluations)
    start = state.hall_of_fame[0]
    incumbent, incumbent_f = start, refine_objective(start.evaluation, goal)
    rows = target - ga_last
    thresholds = [math.ceil(k * budget / rows) for k in range(1, rows)]
    used = 0
    row: dict[str, Any] = dict(nevals=0, failed=0, totals=[], t0=time.perf_counter())

    def emit(gen: int) -> None:
        _record_sctm(state, gen, row["nevals"], row["failed"], time.perf_counter() - row["t0"],
                     incumbent, row["totals"], "refine")
        state.refine_evaluations += row["nevals"]
        row.update(nevals=0, failed=0, totals=[], t0=time.perf_counter())
        if progress is not None:
            progress(gen, fitness_of(incumbent.evaluation))

    def evaluate_many(genes_list: list[np.ndarray]) -> list[float]:
        nonlocal incumbent, incumbent_f, used
        if guard.received is not None:
            raise _StopRefinement()
        evaluations = mapper(genes_list)
        values = []
        for genes, ev in zip(genes_list, evaluations, strict=True):
            f = refine_objective(ev, goal)
            values.append(f)
            if f < incumbent_f:  # the first minimum of a batch, as refine takes it
                incumbent, incumbent_f = _individual(genes, ev, selection_score), f
            total = fitness_of(ev)
            row["totals"].append(total)
            row["failed"] += not math.isfinite(total)
        used += len(genes_list)
        row["nevals"] += len(genes_list)
        crossed = [k for k, th in enumerate(thresholds, 1) if ga_last + k > state.generation and used >= th]
        if crossed:
            emit(ga_last + crossed[-1])
        return values

    genes, value, n = refine(list(start), evaluate_many, budget, state.rng, fitness=incumbent_f)
    emit(target)
    if n != state.refine_evaluations or list(genes) != list(incumbent) or value != incumbent_f:
        raise RuntimeError("sctm_cosim.ga: the refinement's result does not match its evaluations")
    if incumbent is not start:
        state.hall_of_fame.update([incumbent])
    state.best = incumbent
    state.refined = True


# --------------------------------------------------------------------------- run_ga


def run_ga(scenario: Scenario, *, generations: int | None = None, seed: int | None = None,
           workers: int = 1, dask_scheduler: str | None = None, dask_local_workers: int | None = None,
           checkpoint: Path | None = None, resume: bool = False,
           progress: Callable[[int, float], None] | None = None,
           profile: str | None = None) -> GAResult:
    """Evolve switching sequences for ``scenario``; returns the best one and the run's records.

    ``generations`` (default: the profile's/scenario's) is the last generation to reach;
    generation 0 is the random initial population (genes uniform in {1, 2, 3}).
    ``seed`` defaults to ``scenario.ga.seed``; the same seed gives the same logbook (except
    ``wall``) and the same best sequence whatever the evaluation backend.  Evaluation:
    ``workers`` processes (1 = in this process, 0 = one per CPU), or Dask when
    ``dask_scheduler`` or ``dask_local_workers`` is given (see ``parallel.make_mapper``).
    ``checkpoint``: file written every ``checkpoint_every`` generations (generation 0
    included), at the end, on SIGINT/SIGTERM and when an error stops the run (a fresh run
    overwrites it); ``resume=True`` continues from it (``CheckpointError`` if it is missing,
    damaged, of another scenario, profile or seed, or beyond ``generations``).
    ``progress(gen, best_fitness)`` is called after every generation.  ``profile`` (see
    ``PROFILES``): by default ``DEFAULT_PROFILE`` for a fresh run and the checkpoint's own
    profile when resuming.

    Profile "sctm" (``SCTMAlgorithm``): ``generations`` sets the budget, population *
    generations evaluations; the GA's generations are 0..G and the refinement's logbook
    rows G+1..generations.  The budget is fixed when the run starts (it sets G, when the
    hold move starts and the refinement): its checkpoints store it, a resume without
    ``generations`` uses it and a resume with other ``generations`` is refused.  Its
    checkpoints are written as for the other profiles during the GA, always at generation
    G (before the refinement), and after the refinement (generation = ``generations``;
    resuming it returns the finished run).  A run stopped during the refinement is resumed from
    generation G's checkpoint: the refinement starts again from there, exactly as the
    uninterrupted run did it.

    Raises ``GAInterrupted`` (a KeyboardInterrupt) on SIGINT/SIGTERM after writing the
    checkpoint of the last complete generation.
    """
    path = Path(checkpoint) if checkpoint is not None else None
    if resume and path is None:
        raise ValueError("resume=True needs the checkpoint path to resume from")
    stored = read_checkpoint(path) if resume else None  # type: ignore[arg-type]
    if profile is None:
        profile = stored.profile if stored is not None else DEFAULT_PROFILE
    prof = _profile(profile)
    settings = prof.apply(scenario.ga)
    sctm = prof.algorithm == "sctm"
    stored_target = stored.settings.get("target_generations") if stored is not None and sctm else None
    if generations is not None:
        target = int(generations)
    else:
        target = stored_target if stored_target is not None else settings.generations
    if target < 0:
        raise ValueError(f"generations must be >= 0, got {generations}")
    if settings.elite >= settings.population:
        raise ValueError(f"elite = {settings.elite} must be < population = {settings.population}")
    if stored_target is not None and stored_target != target:
        raise CheckpointError(path, f"holds an '{profile}' run of {stored_target} generations, not {target}",  # type: ignore[arg-type]
                              f"resume with generations={stored_target} (or without generations): an "
                              f"'{profile}' run's budget, hold schedule and refinement are fixed when it starts")
    score = selection_score if sctm else fitness_of
    # the last GA generation (sctm: G, followed by the refinement if target >= 1)
    ga_target = _sctm_plan(settings, target)[1] if sctm else target
    with_refinement = sctm and target >= 1

    if resume:
        assert path is not None
        state = _restore(check_checkpoint(stored, path, scenario, profile=profile, seed=seed), path, score)  # type: ignore[arg-type]
        if state.refined:
            if state.generation != target:
                raise CheckpointError(path, f"holds a finished '{profile}' run of {state.generation} "
                                            f"generations (refinement included), not {target}",
                                      "a refined run cannot be continued: start a fresh run without resume")
        elif state.generation is not None and state.generation > ga_target:
            what = f"the GA's last generation of a {target}-generation '{profile}' run, {ga_target}" if sctm \
                else f"the requested generations = {target}"
            raise CheckpointError(path, f"is at generation {state.generation}, beyond {what}",
                                  f"ask for generations >= {state.generation}" if not sctm
                                  else "ask for more generations")
    else:
        run_seed = settings.seed if seed is None else int(seed)
        state = _State(rng=random.Random(run_seed), seed=run_seed, population=[],
                       hall_of_fame=tools.HallOfFame(HALL_OF_FAME_SIZE), logbook=_new_logbook(),
                       generation=None)

    toolbox = (_sctm_toolbox if sctm else make_toolbox)(settings, scenario.gene_count, state.rng)
    stats = _statistics()
    n_children = settings.population - settings.elite
    identity = _identity(scenario, profile, settings, target if sctm else None) if path is not None else {}
    snapshot = _Snapshot.take(state) if state.generation is not None else None
    if state.refined:
        snapshot = dataclasses.replace(snapshot, best=state.best)  # type: ignore[arg-type]
    written = state.generation if resume else None
    guard = _SignalGuard()
    ahead: _Sent | None = None   # the elitist loop's next generation, sent while one is recorded
    plan: _Plan | None = None    # the draws of the next generation, made ahead
    parents: _Generation | None = None   # the elitist loop's last generation, as arrays

    def save(snap: _Snapshot) -> None:
        nonlocal written
        if path is None:
            return
        guard.critical = True
        try:
            save_checkpoint(path, snap.data(state, identity))
        finally:
            guard.critical = False
        written = snap.generation

    def save_last() -> None:
        if snapshot is not None and written != snapshot.generation:
            save(snapshot)

    def ga_done() -> bool:
        return state.refined or (state.generation is not None and state.generation >= ga_target)

    def complete() -> bool:
        return state.refined if with_refinement else ga_done()

    abandoned = False
    with guard:
        try:
            backend = (contextlib.nullcontext() if complete()  # nothing left to evaluate
                       else make_mapper(scenario, workers, dask_scheduler, dask_local_workers))
            with backend as mapper:
                guard.abandonable = True
                try:
                    t_done = time.perf_counter()   # when the last generation was in
                    # a generation in flight when a signal comes is finished and kept
                    while not ga_done() and (guard.received is None or ahead is not None):
                        if sctm:
                            gen, nevals, failed, phase = _sctm_generation(state, toolbox, settings, n_children,
                                                                          mapper, ga_target)
                            _update_hall_of_fame(state.hall_of_fame, state.population)
                            wall = time.perf_counter() - t_done
                            _record_sctm(state, gen, nevals, failed, wall, tools.selBest(state.population, 1)[0],
                                         [fitness_of(ind.evaluation) for ind in state.population], phase)
                            snapshot = _Snapshot.take(state)
                            t_done += wall
                        else:
                            # generation g + 1 is sent as soon as g is in, and g's bookkeeping
                            # is done while g + 1 is evaluated (not serially: there sending is
                            # evaluating, and g would be recorded a generation late)
                            sent = ahead or _send_elitist(state, toolbox, settings, scenario.gene_count, mapper,
                                                          plan, 0 if state.generation is None
                                                          else state.generation + 1, ga_target, parents)
                            ahead, plan = None, sent.plan
                            evaluations, values, parents = _receive_elitist(sent)
                            gen, wall = sent.gen, time.perf_counter() - t_done
                            t_done += wall
                            try:
                                if gen < ga_target and guard.received is None and mapper.kind != "serial":
                                    ahead = _send_elitist(state, toolbox, settings, scenario.gene_count, mapper,
                                                          plan, gen + 1, ga_target, parents)
                            finally:   # generation g is kept even if sending g + 1 failed
                                failed = _give_fitness(sent.offspring, evaluations, values)
                                state.population = parents.individuals
                                # the elite is in the hall of fame already (or never gets in):
                                # updating with the offspring alone changes nothing
                                _update_hall_of_fame(state.hall_of_fame, sent.offspring)
                                _record(state, stats, gen, len(evaluations), failed, wall)
                                snapshot = _Snapshot.take(state, sent.rng_state)
                        if gen % settings.checkpoint_every == 0 or (with_refinement and gen == ga_target):
                            save(snapshot)
                        if progress is not None:
                            progress(gen, fitness_of(state.hall_of_fame[0].evaluation))
                    if with_refinement and ga_done() and not state.refined and guard.received is None:
                        save_last()  # generation G: where a run stopped during the refinement resumes
                        state.ga_generation = state.generation
                        try:
                            _sctm_refine(state, mapper, scenario, settings, target, ga_target, guard, progress)
                        except _StopRefinement:
                            pass
                        else:
                            snapshot = dataclasses.replace(_Snapshot.take(state), best=state.best)
                            save(snapshot)
                finally:
                    guard.abandonable = False
        except _Abandon:
            abandoned = True  # the current generation is dropped; `snapshot` is the last complete one
        except BaseException:
            # an error (a crashed worker pool, a failing progress callback, ...): keep what is
            # complete, so the run can be resumed after fixing the cause
            with contextlib.suppress(Exception):
                save_last()
            raise
        save_last()
        done = not abandoned and complete()
        if not done and guard.received is not None:
            raise GAInterrupted(guard.received, None if snapshot is None else snapshot.generation,
                                path if snapshot is not None else None)

    hof = state.hall_of_fame
    best = state.best if state.best is not None else hof[0]
    ga_generations = int(state.generation) if not sctm or not state.refined else state.ga_generation
    return GAResult(best_genes=np.asarray(best, dtype=np.int8), best=best.evaluation,
                    logbook=state.logbook, hall_of_fame=hof, evaluations=state.evaluations,
                    failed=state.failed, wall_time=state.wall_time,
                    generations=int(state.generation), seed=state.seed,  # type: ignore[arg-type]
                    profile=profile, ga_generations=ga_generations,
                    refine_evaluations=state.refine_evaluations)
