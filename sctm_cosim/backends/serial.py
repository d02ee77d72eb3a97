"""Serial evaluation: one Evaluator in this process."""

from __future__ import annotations

from typing import Callable

from ..evaluation import Evaluation, Evaluator
from ..scenario import Scenario
from .base import GenesBatch, as_batch


class SerialMapper:
    """One Evaluator in this process; ``submit`` evaluates at once (nothing to overlap with)."""

    kind = "serial"
    workers = 1
    batch_parts = stream_parts = 1

    def __init__(self, scenario: Scenario, energy: bool = False, prefix_reuse: bool = True) -> None:
        self.evaluator = Evaluator(scenario, energy=energy, prefix_reuse=prefix_reuse)

    def __call__(self, genes_list: GenesBatch) -> list[Evaluation]:
        ev = self.evaluator
        return [ev.evaluate(g) for g in as_batch(genes_list)]

    def submit(self, genes_list: GenesBatch) -> Callable[[], list[Evaluation]]:
        results = self(genes_list)
        return lambda: results

    def close(self) -> None:
        self.evaluator.close()
