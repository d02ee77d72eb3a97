"""Local refinement of one switching sequence: a batch compass search on its switch times.

The GA finds the structure (which laws, roughly when); the last digits of the fitness and
of the final state come from moving switches by single genes.  ``refine`` does that:

1. *Compass search*: for every switch, and for every inner run as a whole, try moving it
   by +/- step genes (the neighbourhood, subsampled to ``max_batch`` moves when the
   sequence chatters, is one ``evaluate_many`` batch); take the best improving move and
   keep the step, else halve the step (16, 8, 4, 2, 1).
2. *Random moves* once step 1 is exhausted: batches of small run-level mutations (shift a
   switch 1..4 genes, flip one gene, a 1..6 gene pulse of another law, delete a run),
   biased towards the end of the horizon; an improvement restarts the compass search at
   step 4.

The objective is whatever ``evaluate_many`` returns: eq. (30) itself, or eq. (30) plus
constraint terms (collisions, final-state tolerance) as used in the experiments.

It never returns a candidate worse than its input and never calls ``evaluate_many`` with
more candidates than the remaining budget.
"""

from __future__ import annotations

import random
from typing import Callable

import numpy as np

from . import operators as ops
from .evaluation import Genes

EvaluateMany = Callable[[list[np.ndarray]], list[float]]


Move = tuple[tuple[int, int, int], ...]
"""A compass move as the slices it overwrites, in order: (start, stop, law) sets
genes[start:stop] to law."""


def _compass_move_list(genes: list[int], step: int) -> list[Move]:
    """Every candidate one compass move away (each switch, and each inner run, by +/- step), as
    moves, so that a caller that samples a few of a chattering sequence's hundreds builds only
    those.  Each gives a distinct sequence: a moved switch stays strictly between its
    neighbours and a moved run keeps both neighbours non-empty, so each changes the switch
    positions in its own way."""
    n = len(genes)
    sw = ops.switch_positions(genes)
    out: list[Move] = []
    for i, p in enumerate(sw):
        lo = sw[i - 1] + 1 if i > 0 else 1
        hi = sw[i + 1] - 1 if i + 1 < len(sw) else n - 1
        for d in (step, -step):
            new = min(hi, max(lo, p + d))
            if new != p:
                out.append(((p, new, genes[p - 1]),) if new > p else ((new, p, genes[p]),))
    # translate inner runs (both switches together), keeping the neighbours non-empty
    bounds = [0, *sw, n]
    for j in range(1, len(bounds) - 2):
        a, b = bounds[j], bounds[j + 1]
        left, right = bounds[j - 1], bounds[j + 2]
        for d in (step, -step):
            if a + d <= left or b + d >= right:
                continue
            grown = (a, a + d, genes[a - 1]) if d > 0 else (b + d, b, genes[b])   # a neighbour grows
            out.append((grown, (a + d, b + d, genes[a])))
    return out


def _apply(genes: list[int], move: Move) -> list[int]:
    """The candidate of one move."""
    c = list(genes)
    for start, stop, law in move:
        c[start:stop] = [law] * (stop - start)
    return c


def _random_move(genes: list[int], rng: random.Random) -> list[int]:
    """A small run-level mutation, biased towards switches and pulses late in the horizon."""
    c = list(genes)
    u = rng.random()
    if u < 0.4:
        ops.mut_shift_boundary(c, rng, max_shift=4, late_bias=2.0)
    elif u < 0.55:  # one gene anywhere
        i = rng.randrange(len(c))
        c[i] = ops.other_law(c[i], rng)
    elif u < 0.85:
        n = len(c)
        length = rng.randint(1, 6)
        a = min(n - length, int(n * (1 - rng.random() ** 2)))  # density rising towards the end
        c[a:a + length] = [ops.other_law(c[a], rng)] * length
    else:
        ops.mut_delete_run(c, rng)
    return c


def refine(genes: Genes, evaluate_many: EvaluateMany, budget: int, rng: random.Random,
           *, fitness: float | None = None, start_step: int = 16,
           batch: int = 16, max_batch: int = 64) -> tuple[list[int], float, int]:
    """Improve ``genes`` by compass search on its switch positions, then random small moves.

    ``evaluate_many`` takes a list of gene arrays and returns their fitnesses (lower is
    better); it may run them in parallel.  ``fitness`` is the input's fitness if known
    (otherwise it costs one evaluation).  ``batch`` is the number of random moves per call
    in phase 2; a compass neighbourhood larger than ``max_batch`` is subsampled to
    ``max_batch`` random moves (chattering sequences have hundreds of switches).  Returns (best genes, its fitness, evaluations used <= budget).
    """
    best = [int(g) for g in genes]
    used = 0
    if fitness is None:
        if budget < 1:
            return best, float("nan"), 0
        fitness = float(evaluate_many([np.asarray(best, dtype=np.int64)])[0])
        used = 1
    best_f = float(fitness)

    def run_batch(cands: list[list[int]]) -> bool:
        nonlocal best, best_f, used
        cands = cands[: budget - used]
        if not cands:
            return False
        fs = evaluate_many([np.asarray(c, dtype=np.int64) for c in cands])
        used += len(cands)
        i = int(np.argmin(fs))
        if fs[i] < best_f:
            best, best_f = cands[i], float(fs[i])
            return True
        return False

    step = start_step
    while used < budget:
        if step >= 1:
            moves = _compass_move_list(best, step)
            if len(moves) > max_batch:  # many switches: a random part of the neighbourhood
                moves = rng.sample(moves, max_batch)
            cands = [_apply(best, m) for m in moves]
            if not cands or not run_batch(cands):
                step //= 2
        else:
            if run_batch([_random_move(best, rng) for _ in range(batch)]):
                step = 4
    return best, best_f, used
