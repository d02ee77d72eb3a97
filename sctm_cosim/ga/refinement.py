"""The "sctm" profile's last phase: ``refine.refine`` (a compass search on the switch times)
on the hall of fame's best, minimising ``scores.refine_objective``, with the rest of the
budget (budget - evaluations so far, so duplicates the GA saved go here and restarts come out
of it).  Its logbook rows G+1..target (``phase`` "refine") each stand for about an equal share
of that budget."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..backends import Mapper
from ..refine import refine
from ..scenario import Scenario
from ..scores import fitness_of, refine_objective, selection_score
from .algorithm import Hooks, RunConfig, Step
from .pick import pick_converged, trail_sample
from .records import record_row
from .state import RunState, Snapshot
from .toolbox import individual


class _Stop(Exception):
    """A signal came: stop before the next batch."""


@dataclass
class _Refinement:
    """The incumbent and the logbook row being filled while ``refine`` calls ``evaluate_many``."""

    state: RunState
    mapper: Mapper
    hooks: Hooks
    goal: tuple[float, ...]
    incumbent: Any
    incumbent_f: float
    first_row: int
    thresholds: list[int]
    used: int = 0
    nevals: int = 0
    failed: int = 0
    totals: list[float] = field(default_factory=list)
    trail: list[Any] = field(default_factory=list)   # each incumbent the search replaced, oldest first

    def emit(self, gen: int) -> None:
        """Record the row of generation ``gen`` (the evaluations since the last row)."""
        record_row(self.state, gen, self.nevals, self.failed, self.hooks.lap(), self.incumbent,
                   self.totals, "refine")
        self.state.refine_evaluations += self.nevals
        self.nevals, self.failed, self.totals = 0, 0, []

    def evaluate_many(self, genes_list: list[np.ndarray]) -> list[float]:
        if self.hooks.stop_requested():
            raise _Stop()
        values = []
        for genes, ev in zip(genes_list, self.mapper(genes_list), strict=True):
            f = refine_objective(ev, self.goal)
            values.append(f)
            if f < self.incumbent_f:  # the first minimum of a batch, as refine takes it
                self.trail.append(self.incumbent)
                self.incumbent, self.incumbent_f = individual(genes, ev, selection_score), f
            total = fitness_of(ev)
            self.totals.append(total)
            self.failed += not math.isfinite(total)
        self.used += len(genes_list)
        self.nevals += len(genes_list)
        assert self.state.generation is not None   # the GA's rows come before the refinement's
        crossed = [k for k, th in enumerate(self.thresholds, 1)
                   if self.first_row + k > self.state.generation and self.used >= th]
        if crossed:
            self.emit(self.first_row + crossed[-1])
            if self.hooks.progress is not None:
                self.hooks.progress(self.state.generation, fitness_of(self.incumbent.evaluation))
        return values


def refine_best(state: RunState, mapper: Mapper, scenario: Scenario, config: RunConfig, budget: int,
                hooks: Hooks) -> Step | None:
    """Refine the hall of fame's best with ``budget`` evaluations, to the end of the run (rows
    last_ga+1..target); sets ``state.best`` and ``refined``.  None if a signal stopped it
    (nothing of it is kept)."""
    goal = tuple(float(v) for v in (*scenario.goal_q, *scenario.goal_qd))
    start = state.hall_of_fame[0]
    rows = config.target - config.last_ga
    hooks.lap()   # the first row's wall starts here
    run = _Refinement(state, mapper, hooks, goal, start, refine_objective(start.evaluation, goal),
                      config.last_ga, [math.ceil(k * budget / rows) for k in range(1, rows)])
    try:
        genes, value, n = refine(list(start), run.evaluate_many, budget, state.rng, fitness=run.incumbent_f)
    except _Stop:
        return None
    run.emit(config.target)
    if n != state.refine_evaluations or list(genes) != list(run.incumbent) or value != run.incumbent_f:
        raise RuntimeError("sctm_cosim.ga: the refinement's result does not match its evaluations")
    if run.incumbent is not start:
        state.hall_of_fame.update([run.incumbent])
    picked, _ = pick_converged(scenario, [run.incumbent, *trail_sample(run.trail), *state.hall_of_fame,
                                          *state.population])
    state.best = run.incumbent if picked is None else picked
    state.refined = True
    return Step(config.target, Snapshot.take(state), save=True)
