"""Every score of the product in one place: eq. (30) from the FMU's running sums, the GA's
fitness, the "sctm" ranking and its refinement objective, and the failed-candidate value.

The C side has none of these: the FMU only accumulates the sums eq. (30) weights.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:   # evaluation imports this module
    from .evaluation import Evaluation

FAILED_FITNESS = math.inf
"""Fitness of a candidate whose simulation failed (the worst possible)."""
COLLISION_WEIGHT = 1e7
"""The "sctm" ranking: added per penalised sample, and DEPTH_FACTOR times per unit of their depth,
so collision-free sequences rank first."""
DEPTH_FACTOR = 10.0
"""The "sctm" ranking: a unit of ``Evaluation.depth`` (an obstacle centre at an ellipse's centre
for one sample) counts as this many penalised samples.  So among sequences that collide the
shallower pass ranks first, and the search is led out of the obstacle rather than kept in it by
a count that does not move (docs/FIDELITY.md, "Graded collisions")."""
FRAGILE_WEIGHT = 1e6
"""The "sctm" ranking: added per fragile sample (the scenario's ``[penalty]`` guards), below a
collision's weight, so robust sequences rank first among the collision-free."""
SENSITIVITY_LIMIT = 1e-4
"""The "sctm" ranking: the twin's final deviation (``Evaluation.sensitivity``) allowed before
it costs (docs/FIDELITY.md: converged schedules 2e-5, the closest of the others 5e-4)."""
SENSITIVE_WEIGHT = 1e5
"""The "sctm" ranking: added per decade of the twin's deviation above SENSITIVITY_LIMIT (chosen by
measurement, docs/FIDELITY.md "The twin on the smooth loop": ten times more made the search
trade the final state for robustness)."""
FINAL_TOLERANCE = 5e-4
"""The refinement objective: final-state error allowed per component before it costs."""
FINAL_WEIGHT = 1e10
"""The refinement objective: weight of the squared final-state error beyond FINAL_TOLERANCE."""


def weighted_sums(before: Sequence[float], end: Sequence[float], w: Sequence[float],
                  w_star: Sequence[float], zeta: float) -> tuple[float, float, float]:
    """Eq. (30)-(32) from the FMU's running sums: (total, tracking, penalty).

    ``before`` and ``end`` are (sq_err_sum[1..6], penalty_sum) read where W(k) switches from
    ``w`` to ``w_star`` (zeros if it switches at the first sample) and at t_end."""
    penalty = zeta * end[6]
    tracking = 0.0
    total = penalty
    for i in range(6):
        part = w[i] * before[i] + w_star[i] * (end[i] - before[i])
        tracking += part
        total += part
    return total, tracking, penalty


def fitness_of(evaluation: Evaluation) -> float:
    """The GA's fitness of an evaluation: eq. (30), or FAILED_FITNESS if it failed."""
    if evaluation.error is not None or not math.isfinite(evaluation.total):
        return FAILED_FITNESS
    return float(evaluation.total)


def selection_score(evaluation: Evaluation) -> float:
    """The "sctm" ranking: eq. (30) + COLLISION_WEIGHT per penalised sample and DEPTH_FACTOR times
    that per unit of their depth + FRAGILE_WEIGHT per fragile sample + the twin's
    ``sensitivity_penalty``."""
    f = fitness_of(evaluation)
    if not math.isfinite(f):
        return FAILED_FITNESS
    collided = int(evaluation.collisions) + DEPTH_FACTOR * float(evaluation.depth)
    return (f + COLLISION_WEIGHT * collided + FRAGILE_WEIGHT * int(evaluation.fragile)
            + sensitivity_penalty(evaluation.sensitivity))


def sensitivity_penalty(deviation: float | None) -> float:
    """SENSITIVE_WEIGHT per decade of the twin's final deviation above SENSITIVITY_LIMIT (a
    failed twin, NaN, counts as 40 decades); 0 without a twin."""
    if deviation is None:
        return 0.0
    if not deviation <= 1e30:
        return SENSITIVE_WEIGHT * 40.0
    return SENSITIVE_WEIGHT * max(0.0, math.log10(max(deviation, 1e-300) / SENSITIVITY_LIMIT))


def refine_objective(evaluation: Evaluation, goal: Sequence[float]) -> float:
    """The "sctm" refinement's objective: the selection score + FINAL_WEIGHT * the sum of the
    squared final-state errors beyond FINAL_TOLERANCE (``goal`` = the goal's q and q')."""
    f = selection_score(evaluation)
    state = evaluation.final_state
    if not math.isfinite(f) or len(state) != len(goal) or not all(math.isfinite(x) for x in state):
        return FAILED_FITNESS
    excess = sum(max(0.0, abs(x - g) - FINAL_TOLERANCE) ** 2 for x, g in zip(state, goal))
    return f + FINAL_WEIGHT * excess

