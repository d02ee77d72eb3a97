"""The "sctm" profile's very last step: the result is the best sequence (by the refinement's
objective) among the refined one, the refinement's earlier incumbents, the hall of fame and the
last population that passes the convergence check's final-state test
(``convergence.FinalStateCheck``), so the run does not return a schedule that lives on
integration error while a converged one is at hand.  The earlier incumbents are there because
a refinement can steer a converged schedule into a sensitive one on its last moves: one of its
steps back is then nearer the goal than anything the GA left."""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np

from ..convergence import FinalStateCheck
from ..scenario import Scenario
from ..scores import refine_objective

PICK_CANDIDATES = 50
"""At most this many candidates are checked, best first (each about 20 evaluations' worth)."""
TRAIL_CANDIDATES = 16
"""At most this many of the refinement's earlier incumbents are offered to the pick."""


def trail_sample(trail: Sequence[Any], limit: int = TRAIL_CANDIDATES) -> list[Any]:
    """At most ``limit`` of the refinement's earlier incumbents (``trail``, oldest first), newest
    first and spread evenly back to the oldest: neighbours on the trail differ by one move and
    tend to pass or fail the check together."""
    if len(trail) <= limit:
        return list(reversed(trail))
    picks = np.linspace(len(trail) - 1, 0, limit).round().astype(int)
    return [trail[i] for i in dict.fromkeys(picks.tolist())]


def ranked(candidates: Iterable[Any], goal: Sequence[float]) -> list[Any]:
    """The candidates with distinct genes, best refinement objective first (stable: ties keep
    the given order)."""
    seen, unique = set(), []
    for ind in candidates:
        key = np.asarray(ind, dtype=np.int8).tobytes()
        if key not in seen:
            seen.add(key)
            unique.append(ind)
    return sorted(unique, key=lambda ind: refine_objective(ind.evaluation, goal))


def pick_converged(scenario: Scenario, candidates: Iterable[Any], limit: int = PICK_CANDIDATES) -> tuple[Any, int]:
    """(the best of ``candidates`` whose outcome converges, or None; how many were checked)."""
    goal = tuple(float(v) for v in (*scenario.goal_q, *scenario.goal_qd))
    checked = 0
    with FinalStateCheck(scenario) as check:
        for ind in ranked(candidates, goal)[:limit]:
            checked += 1
            if ind.evaluation.ok and check.passes(np.asarray(ind, dtype=np.int64)):
                return ind, checked
    return None, checked
