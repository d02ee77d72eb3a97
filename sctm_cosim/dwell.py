"""The minimum dwell time (scenario ``[genes] min_dwell``): the schedule a gene sequence gives
when each law must hold at least ``m`` genes before the next switch, a hardware limit on
chattering that PPRSCTM checks too (its ``min_dwell``). Every profile honours it because the
evaluator runs the held schedule, and the GA's result is written as that schedule."""

from __future__ import annotations

import numpy as np


def hold_min_dwell(genes: np.ndarray, min_genes: int) -> np.ndarray:
    """``genes`` with every run of equal laws but the last at least ``min_genes`` long: a shorter
    run is held on over the genes after it. Idempotent, and the identity where every run is long
    enough (or ``min_genes`` <= 1)."""
    g = np.asarray(genes)
    if min_genes <= 1 or g.size == 0:
        return g
    out = g.copy()
    start, n = 0, out.size
    while start < n:
        end = start + 1
        while end < n and out[end] == out[start]:
            end += 1
        if end < n and end - start < min_genes:   # a switch too soon: hold this law longer
            end = min(start + min_genes, n)
            out[start:end] = out[start]
            while end < n and out[end] == out[start]:
                end += 1
        start = end
    return out
