"""Tracking rounding: a schedule that follows the relaxed optimum's trajectory, gene by gene.

Sum-up rounding and CIA match the integrals of alpha, open loop; on the PPR robot a small
difference in when a law acts grows fast (its laws are only partly stable), and every schedule
they give on Case 1 diverges (docs/BOUND.md). This rounding closes the loop on the relaxed
trajectory instead: from the state the schedule so far has reached, each gene takes the law
whose gene (simulated exactly on the relaxed problem's grid) ends nearest the relaxed state at
the gene's end, in a weighted norm. It is a heuristic with no approximation bound; its schedules
are evaluated through the FMU like any other.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .problem import RelaxedProblem

PRESETS: dict[str, tuple[float, ...]] = {
    "track-uniform": (1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
    "track-arm": (1.0, 1.0, 3.0, 0.3, 0.3, 1.0),
    "track-positions": (1.0, 1.0, 1.0, 0.2, 0.2, 0.2),
    "track-carriages": (3.0, 3.0, 1.0, 1.0, 1.0, 0.3),
}
"""Error weights of (x, y, theta, vx, vy, omega) that `bound` tries, one schedule each."""


def tracking_rounding(problem: RelaxedProblem, states: np.ndarray, weights: Sequence[float]) -> np.ndarray:
    """The greedy schedule (laws 1..3, one per gene) that tracks ``states`` (genes + 1 rows, the
    relaxed trajectory at the gene boundaries) with error weights ``weights``; ties go to the
    lower law."""
    w = np.asarray(weights, dtype=float)
    if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"tracking weights {list(weights)}: give 6 finite values >= 0")
    G, J = problem.grid.genes, problem.grid.substeps
    if states.shape != (G + 1, 6):
        raise ValueError(f"relaxed states of shape {states.shape}; expected ({G + 1}, 6)")
    steps, grid_w, on = (np.asarray(a) for a in problem.gene_args())
    one_hot = np.eye(3)
    z = states[0].copy()
    genes = np.empty(G, dtype=np.int64)
    for g in range(G):
        args = (steps[:, g], grid_w[:, g * J:(g + 1) * J], on[:, g])
        ends = [np.asarray(problem.gene(z, one_hot[k], *args)[0]).ravel() for k in range(3)]
        errors = [float(np.sum(((e - states[g + 1]) * w) ** 2)) for e in ends]
        k = int(np.argmin(errors))
        genes[g], z = k + 1, ends[k]
    return genes
