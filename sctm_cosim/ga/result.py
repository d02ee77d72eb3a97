"""What ``run_ga`` returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from deap import tools

from ..dwell import hold_min_dwell
from ..evaluation import Evaluation
from .profiles import DEFAULT_PROFILE
from .seeds import Seed
from .state import RunState


@dataclass
class GAResult:
    """Outcome of ``run_ga``.

    ``best_genes`` (int8) and ``best`` are the best candidate: the hall of fame's first entry,
    or the refinement's result where the profile has one ("sctm": ranked by
    ``scores.refine_objective``; the hall of fame is ranked by ``scores.selection_score`` and
    holds the refined sequence only if it ranks there), replaced by ``pick.pick_converged``'s
    choice where the refined sequence fails the convergence check's final-state test and another
    candidate passes it (the last logbook row still describes the refined one).  ``evaluations`` and ``failed`` count
    every evaluation of the run (before a resume too); ``wall_time`` is the sum of the logbook's
    ``wall`` column (no pool or cluster start-up); ``generations`` is the last completed logbook
    row (0 = only the initial population) and ``ga_generations`` the GA's last generation (less
    where refinement rows, ``phase`` "refine", follow it: their evaluations are
    ``refine_evaluations``)."""

    best_genes: np.ndarray
    population: list[Any]
    """The last population (what the "pareto" profile's front is taken from)."""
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
    reused_share: float | None = None
    """The share of this call's evaluated horizon taken from kept FMU states (prefix reuse;
    None: nothing was evaluated)."""
    init_from: tuple[Seed, ...] = ()
    """The seed schedules of the run's initial population (``seeds.py``; after a resume: those
    its checkpoint records)."""

    @classmethod
    def of(cls, state: RunState, profile: str, min_dwell_genes: int = 1) -> GAResult:
        """The run's result; ``best_genes`` as the schedule the evaluator ran (``dwell``)."""
        best = state.best if state.best is not None else state.hall_of_fame[0]
        ga_generations = state.ga_generation if state.refined else state.generation
        return cls(best_genes=hold_min_dwell(np.asarray(best, dtype=np.int8), min_dwell_genes),
                   population=list(state.population), best=best.evaluation, logbook=state.logbook,
                   hall_of_fame=state.hall_of_fame, evaluations=state.evaluations, failed=state.failed,
                   wall_time=state.wall_time, generations=int(state.generation),  # type: ignore[arg-type]
                   seed=state.seed, profile=profile, ga_generations=ga_generations,
                   refine_evaluations=state.refine_evaluations)
