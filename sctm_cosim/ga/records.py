"""What a run records: its logbook rows and statistics, and its hall of fame."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from deap import tools

from ..scores import fitness_of

if TYPE_CHECKING:   # state imports this module
    from .state import RunState

HALL_OF_FAME_SIZE = 10
LOGBOOK_HEADER = ("gen", "nevals", "min", "avg", "max", "failed", "best_collisions", "wall")
"""Logbook columns: ``min`` over the population (inf if all failed), ``avg`` and ``max`` over
its finite fitnesses (nan if none), ``failed`` = failed evaluations in that generation,
``best_collisions`` = penalised samples of the generation's best, ``wall`` = seconds the
generation took (variation + evaluation; the only column that differs between identical runs).
The "sctm" profile adds ``phase``: "ga", "restart" or "refine"."""


def new_logbook() -> tools.Logbook:
    logbook = tools.Logbook()
    logbook.header = list(LOGBOOK_HEADER)
    return logbook


def new_hall_of_fame() -> tools.HallOfFame:
    return tools.HallOfFame(HALL_OF_FAME_SIZE)


def _fitness(ind: Any) -> float:
    value: float = ind.fitness.values[0]
    return value


def _min(values: list[float]) -> float:
    return float(min(values))


def finite_mean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def finite_max(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(max(finite)) if finite else math.nan


def statistics() -> tools.Statistics:
    """The logbook's min, avg, max of a population's fitness values."""
    stats = tools.Statistics(key=_fitness)
    stats.register("min", _min)
    stats.register("avg", finite_mean)
    stats.register("max", finite_max)
    return stats


def update_hall_of_fame(hof: tools.HallOfFame, individuals: list[Any]) -> None:
    """``hof.update(individuals)``, after dropping those it would reject at once: when it is
    full, an individual no better than its worst entry (whose fitness only rises during the
    update) is never inserted.  The same hall of fame, with far fewer comparisons."""
    if len(hof) >= hof.maxsize > 0:
        worst = hof[-1].fitness.wvalues
        individuals = [ind for ind in individuals if not ind.fitness.wvalues <= worst]   # DEAP's ">"
    if individuals:
        hof.update(individuals)


def record_row(state: RunState, gen: int, nevals: int, failed: int, wall: float, best: Any,
               totals: list[float], phase: str) -> None:
    """A logbook row with a ``phase`` column, ``min`` the eq. (30) fitness of ``best`` (the best
    by the algorithm's own ranking) and ``avg``/``max`` over the finite ``totals``."""
    state.logbook.record(gen=gen, nevals=nevals, min=fitness_of(best.evaluation), avg=finite_mean(totals),
                         max=finite_max(totals), failed=failed,
                         best_collisions=int(best.evaluation.collisions), wall=wall, phase=phase)
    state.advance(gen, nevals, failed, wall)
