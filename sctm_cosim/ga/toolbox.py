"""The DEAP side of a run: its individual type, DEAP operators bound to the run's own
generator, and the toolbox the algorithms draw from.

Every draw of a run comes from ONE ``random.Random(seed)``: gene initialisation and
``operators``' functions take it as an argument, and DEAP's own operators (``selRandom``,
``selTournament``, ``varAnd``) are used as *rebound copies*: the same code objects with a
globals dictionary in which the name ``random`` is the run's generator (``bind_rng``).  The
global ``random`` module is never read nor reseeded.  Swapping the global generator's state in
and out under a lock was rejected: Dask's client threads draw from the global generator at any
time, and a lock only excludes code that takes it.
"""

from __future__ import annotations

import math
import random
import types
from typing import Any, Callable, Sequence

import numpy as np
from deap import algorithms, base, creator, tools

from .. import operators as ops
from ..evaluation import LAWS, Evaluation
from ..scenario import GASettings
from ..scores import fitness_of

ELITE_ZERO_TOURNAMENT = 2
"""Tournament size of the parent selection when elite = 0."""


def _deepcopy_individual(self: Any, memo: dict[int, Any]) -> Any:
    """Deep copy of an individual: genes are ints and ``evaluation`` is immutable, so only the
    fitness needs copying (``copy.deepcopy`` of the gene list would cost far more)."""
    new = list.__new__(self.__class__)
    list.__init__(new, self)
    new.__dict__.update(self.__dict__)
    new.fitness = self.fitness.__deepcopy__(memo)
    return new


if not hasattr(creator, "SCTMFitness"):
    creator.create("SCTMFitness", base.Fitness, weights=(-1.0,))
if not hasattr(creator, "SCTMIndividual"):
    creator.create("SCTMIndividual", list, fitness=creator.SCTMFitness, __deepcopy__=_deepcopy_individual)

Individual = creator.SCTMIndividual
"""A chromosome: a list of law numbers with a DEAP fitness (minimised) and its ``evaluation``."""


def individual(genes: Any, evaluation: Evaluation, score: Callable[[Evaluation], float] = fitness_of) -> Any:
    """An evaluated individual with ``score(evaluation)`` as its fitness."""
    ind = Individual(int(g) for g in genes)
    ind.evaluation = evaluation
    ind.fitness.values = (score(evaluation),)
    return ind


def give_fitness(individuals: Sequence[Any], evaluations: Sequence[Evaluation], values: Sequence[float]) -> int:
    """Give each individual its evaluation and fitness value; returns how many failed."""
    for ind, ev, value in zip(individuals, evaluations, values, strict=True):
        ind.evaluation = ev
        ind.fitness.values = (value,)
    return sum(not math.isfinite(v) for v in values)


def _global_names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _global_names(const)
    return names


def bind_rng(func: Callable[..., Any], rng: random.Random, **overrides: Any) -> Callable[..., Any]:
    """A copy of ``func`` whose global name ``random`` is ``rng`` (and ``overrides``'s names
    their values, e.g. selTournament's ``selRandom`` a bound selRandom).

    The copy shares ``func``'s code; the module's own function is untouched.  A function that
    does not name ``random`` (a future DEAP that imports differently) is refused loudly rather
    than silently drawing from the global generator."""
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
    """The DEAP toolbox of a run; every operator draws from ``rng`` only.

    Registered: ``individual``, ``population`` (``initRepeat``'s draws, made in bulk), ``mate``
    (operators.cx_uniform: DEAP's cxUniform, draw for draw), ``mutate`` (operators.mut_uniform_int
    over the laws), ``select_elite`` (selBest), ``select_parents`` (selRandom, or 2-tournaments
    when elite = 0) and ``vary`` (varAnd)."""
    tb = base.Toolbox()
    tb.register("gene", rng.choice, LAWS)
    tb.register("individual", tools.initRepeat, Individual, tb.gene, gene_count)

    def population(n: int) -> list[Any]:
        """``tools.initRepeat(list, tb.individual, n)``: the same genes and draws, drawn in bulk."""
        flat = ops.choices(rng, LAWS, n * gene_count)
        return [Individual(flat[k:k + gene_count]) for k in range(0, n * gene_count, gene_count)]

    tb.register("population", population)
    tb.register("mate", ops.cx_uniform, rng=rng, indpb=settings.swap_probability)
    tb.register("mutate", ops.mut_uniform_int, rng=rng, low=LAWS[0], up=LAWS[-1],
                indpb=settings.mutation_rate)
    tb.register("select_elite", tools.selBest)
    sel_random = bind_rng(tools.selRandom, rng)
    if settings.elite > 0:
        tb.register("select_parents", sel_random)
    else:
        tb.register("select_parents", bind_rng(tools.selTournament, rng, selRandom=sel_random),
                    tournsize=ELITE_ZERO_TOURNAMENT)
    tb.register("vary", bind_rng(algorithms.varAnd, rng))
    return tb


def individuals_of(genes: np.ndarray) -> list[Any]:
    """Unevaluated individuals of a (n, genes) int8 array (laws are >= 0: its bytes are the ints)."""
    n = genes.shape[1]
    flat = np.ascontiguousarray(genes, dtype=np.int8).tobytes()
    return [Individual(flat[k:k + n]) for k in range(0, len(flat), n)]
