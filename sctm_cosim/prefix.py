"""Prefix reuse: FMU states kept at switch points of the sequences an Evaluator simulates, so a
new candidate starts from the end of its longest prefix already simulated (issue #14).

A state is kept only where the sequence switches law, because a switch is a communication
point in every candidate's run: a candidate that shares the genes before gene j and also
switches at j makes exactly the FMI calls the saver made up to j, so its run from the kept
state is bit for bit its run from t = 0.  States are kept at the first switch at or after
every ``every``-th gene, in a least-recently-used store of ``capacity`` states.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

DEFAULT_STATES_PER_RUN = 25
"""Kept states per simulated sequence by default (``PrefixSettings.for_genes``)."""
DEFAULT_CAPACITY = 4096
"""States kept by default, per Evaluator (each about 2 kB: the FMU's copy and the prefix as the key)."""


@dataclass(frozen=True)
class PrefixSettings:
    """Where states are kept (``every`` genes) and how many (``capacity``)."""

    every: int
    capacity: int = DEFAULT_CAPACITY

    def __post_init__(self) -> None:
        for name in ("every", "capacity"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"PrefixSettings.{name} must be a whole number >= 1, got {value!r}")

    @classmethod
    def for_genes(cls, gene_count: int) -> "PrefixSettings":
        """About DEFAULT_STATES_PER_RUN states per sequence of ``gene_count`` genes."""
        return cls(every=max(1, gene_count // DEFAULT_STATES_PER_RUN))


class KeptState(NamedTuple):
    """An FMU state (a pointer of the Evaluator's instance) after ``gene`` genes, with the cost
    reads the run had made by then (a tuple: made some twenty times a candidate)."""

    state: int
    gene: int
    reads: tuple[tuple[float, ...], ...]


class PrefixStore:
    """Kept states by prefix (the genes before the switch, as bytes), least recently used first."""

    def __init__(self, settings: PrefixSettings, gene_count: int) -> None:
        self.settings = settings
        self._kept: OrderedDict[bytes, KeptState] = OrderedDict()
        self._marks = np.arange(settings.every, gene_count, settings.every)

    def __len__(self) -> int:
        return len(self._kept)

    def save_points(self, starts: np.ndarray) -> np.ndarray:
        """Indices into ``starts`` (the genes where the runs of equal genes start) of the switches
        where a state is kept: the first at or after each multiple of ``every``.  They depend on
        the genes up to the switch only, so candidates sharing a prefix share them."""
        points = np.searchsorted(starts, self._marks, side="left")
        points = points[points < len(starts)]
        if len(points) > 1:
            points = points[np.concatenate(([True], points[1:] != points[:-1]))]
        return points

    def find(self, genes: bytes, starts: np.ndarray, points: np.ndarray) -> tuple[int, KeptState] | None:
        """The save point (an index of ``points``) of the longest kept prefix of ``genes``, and its
        state; None if no prefix is kept."""
        kept = self._kept
        for i in range(len(points) - 1, -1, -1):
            prefix = genes[:int(starts[points[i]])]
            hit = kept.get(prefix)
            if hit is not None:
                kept.move_to_end(prefix)
                return i, hit
        return None

    def add_all(self, genes: bytes, states: list[KeptState]) -> list[int]:
        """Keep each state for the prefix of its ``gene`` genes; returns the states evicted (to
        be freed by the caller)."""
        kept = self._kept
        for state in states:
            kept[genes[:state.gene]] = state
        evicted = []
        while len(kept) > self.settings.capacity:
            evicted.append(kept.popitem(last=False)[1].state)
        return evicted

    def clear(self) -> list[int]:
        """Forget every state; returns them (to be freed by the caller)."""
        states = [k.state for k in self._kept.values()]
        self._kept.clear()
        return states
