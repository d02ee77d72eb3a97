"""The time grid of the relaxed problem: the FMU's RK4 grid with a law change at every gene.

PPRSCTM.fmu steps RK4 with steps of at most the integrator step, cut to land on every sample
instant and every communication point (the evaluator's communication points are the switches).
The relaxed law weights may change at every gene boundary, so here every gene boundary is a cut;
a schedule's own grid has fewer cuts, and its eq. (30) differs from the one on this grid by the
integration error only (docs/BOUND.md). Each gene holds the same number of RK4 sub-steps (the
shorter genes padded with steps of length 0, which RK4 leaves unchanged), so that one CasADi
function, mapped over the genes, integrates them all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scenario import Scenario

TIME_EPS = 1e-9
"""Two instants closer than this are one (PPR_TIME_EPS of the C integrator)."""


@dataclass(frozen=True)
class GeneGrid:
    """Per gene g and sub-step j: the step length, and the weights W(k) of the squared errors at
    its end if it ends on a sample instant k (zeros otherwise)."""

    steps: np.ndarray      # (genes, substeps) step lengths [s]
    weights: np.ndarray    # (genes, substeps, 6) W(k) at the step's end, or 0
    sampled: np.ndarray    # (genes, substeps) True where the step ends on a sample instant
    gene_duration: float

    @property
    def genes(self) -> int:
        return int(self.steps.shape[0])

    @property
    def substeps(self) -> int:
        return int(self.steps.shape[1])


def _cuts(t0: float, t1: float, samples: np.ndarray, h_max: float) -> list[tuple[float, int]]:
    """(step length, sample index k or 0) of the RK4 steps from t0 to t1, as the C integrator
    takes them: steps of h_max, cut at each sample instant and at t1."""
    out = []
    now = t0
    inner = samples[(samples > t0 + TIME_EPS) & (samples < t1 - TIME_EPS)]
    stops = [*inner, t1]
    for stop in stops:
        while stop - now > TIME_EPS:
            h = min(h_max, stop - now)   # the RK4 step the C integrator takes
            out.append((h, 0))
            now = stop if abs(stop - (now + h)) <= TIME_EPS else now + h
        out[-1] = (out[-1][0], 1)   # ends on `stop`: mark it, the sample index is set below
    return out


def gene_grid(s: Scenario) -> GeneGrid:
    """The grid of scenario ``s``: every gene's sub-steps, sample instants and weights."""
    t = s.timing
    n_samples = t.n_samples
    samples = t.sample_period * np.arange(1, n_samples + 1)
    T = t.t_end / s.gene_count
    rows = []
    for g in range(s.gene_count):
        t0, t1 = g * T, (g + 1) * T
        steps, k_of = [], []
        now = t0
        for h, mark in _cuts(t0, t1, samples, t.integrator_step):
            now += h
            k = int(round(now / t.sample_period))   # the sample instant the step ends on, if marked
            on_sample = mark and abs(k * t.sample_period - now) <= TIME_EPS and 1 <= k <= n_samples
            steps.append(h)
            k_of.append(k if on_sample else 0)
        rows.append((steps, k_of))
    width = max(len(r[0]) for r in rows)
    steps_a = np.zeros((s.gene_count, width))
    weights = np.zeros((s.gene_count, width, 6))
    sampled = np.zeros((s.gene_count, width), dtype=bool)
    w, w_star = np.asarray(s.weights.w, float), np.asarray(s.weights.w_star, float)
    for g, (steps, k_of) in enumerate(rows):
        steps_a[g, :len(steps)] = steps
        for j, k in enumerate(k_of):
            if k:
                sampled[g, j] = True
                weights[g, j] = w if k < s.weights.switch_sample else w_star
    if int(sampled.sum()) != n_samples:
        raise ValueError(f"{s.source}: the grid holds {int(sampled.sum())} sample instants, not {n_samples}")
    return GeneGrid(steps_a, weights, sampled, T)


def extended_obstacles_message(s: Scenario) -> str | None:
    """Why the relaxed bound cannot take the scenario's obstacles (it constrains eq. (29) at disc
    centres only), or None when every obstacle is a disc."""
    extended = [i for i, o in enumerate(s.obstacles) if o.shape != "disc"]
    if not extended:
        return None
    return (f"{s.source}: obstacles[{extended[0]}] is a {s.obstacles[extended[0]].shape}: the relaxed bound "
            "constrains disc centres only (a polygon's least ellipse level is not smooth in the state); "
            "use discs, or run the GA, which penalises every shape")
