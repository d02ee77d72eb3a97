"""A Mapper wrapper that counts how much of the evaluated horizon came from kept prefixes
(``Evaluation.reused``), for a run's summary."""

from __future__ import annotations

from typing import Callable

from ..evaluation import Evaluation
from .base import GenesBatch, Mapper


class ReuseCounter:
    """Forwards to ``mapper`` and sums the evaluations' ``reused`` seconds."""

    def __init__(self, mapper: Mapper, t_end: float) -> None:
        self.mapper = mapper
        self.kind, self.workers = mapper.kind, mapper.workers
        self.batch_parts, self.stream_parts = mapper.batch_parts, mapper.stream_parts
        self.t_end = t_end
        self.evaluations = 0
        self.reused = 0.0

    def _count(self, evaluations: list[Evaluation]) -> list[Evaluation]:
        self.evaluations += len(evaluations)
        self.reused += sum(ev.reused for ev in evaluations)
        return evaluations

    def __call__(self, genes_list: GenesBatch) -> list[Evaluation]:
        return self._count(self.mapper(genes_list))

    def submit(self, genes_list: GenesBatch) -> Callable[[], list[Evaluation]]:
        collect = self.mapper.submit(genes_list)
        return lambda: self._count(collect())

    def close(self) -> None:
        self.mapper.close()

    @property
    def share(self) -> float | None:
        """The share of the evaluated horizon taken from kept states (None: nothing evaluated)."""
        return self.reused / (self.evaluations * self.t_end) if self.evaluations else None
