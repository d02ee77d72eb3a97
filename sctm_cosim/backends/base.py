"""What every back-end shares: the ``Mapper`` protocol, ``WorkerCrashed``, candidates as one
int8 array, the split of a batch into parts, and the per-process Evaluator cache of workers."""

from __future__ import annotations

import hashlib
import threading
import tomllib
from typing import Any, Callable, Protocol, Sequence

import numpy as np
import numpy.typing as npt

from ..evaluation import Evaluation, Evaluator, Genes
from ..scenario import Scenario, parse_scenario

ScenarioSpec = tuple[str, str, bool, bool]
"""A scenario as workers receive it: (its TOML text, its source, energy, prefix reuse)."""
GenesBatch = Sequence[Genes] | npt.NDArray[np.integer[Any]]
"""Candidates to evaluate: a sequence of genes, or one (n, genes) int array (``as_batch``)."""


class WorkerCrashed(RuntimeError):
    """Worker processes died (or hung) twice while evaluating the same candidates."""


class Mapper(Protocol):
    """Evaluates candidates in order: ``mapper(genes_list) -> list[Evaluation]``."""

    kind: str
    workers: int
    batch_parts: int
    """How many ``submit`` calls a caller should split a batch of ready candidates into."""
    stream_parts: int
    """How many parts a caller that makes candidates one after another should make and submit a
    batch in: enough to overlap making them with evaluating them, few enough to keep the
    per-call cost small."""

    def __call__(self, genes_list: GenesBatch) -> list[Evaluation]: ...

    def submit(self, genes_list: GenesBatch) -> Callable[[], list[Evaluation]]:
        """Start evaluating; the returned function waits for the results, in order."""
        ...

    def close(self) -> None: ...


def as_batch(genes_list: GenesBatch) -> np.ndarray:
    """Candidates as one (n, genes) int8 array: cheap to pickle."""
    if len(genes_list) == 0:
        return np.zeros((0, 0), dtype=np.int8)
    if isinstance(genes_list, np.ndarray) and genes_list.ndim == 2:
        return np.ascontiguousarray(genes_list, dtype=np.int8)
    return np.stack([np.asarray(g, dtype=np.int8) for g in genes_list])


def chunk_edges(n: int, parts: int) -> list[tuple[int, int]]:
    """(lo, hi) index ranges splitting n candidates into ``parts`` nearly equal, contiguous
    parts (fewer if n is smaller; one empty part if n is 0).  The GA splits its batches with
    it, so these exact edges (round(k * n / parts)) are part of its results' reproducibility."""
    parts = max(1, min(n, parts))
    edges = [round(k * n / parts) for k in range(parts + 1)]
    return list(zip(edges[:-1], edges[1:]))


MIN_CHUNK_ROWS = 2   # the pool's last chunks of a submit: its workers end within about that many rows


def guided_edges(n: int, workers: int, most: int) -> list[tuple[int, int]]:
    """A batch's chunks, each 1/(2 workers) of the rows left (guided self-scheduling), from ``most``
    down to MIN_CHUNK_ROWS: few messages, and the workers, taking them as they come free, end
    within a small chunk of each other however the cores are shared."""
    edges, lo = [], 0
    while lo < n:
        hi = min(n, lo + min(most, max(MIN_CHUNK_ROWS, -(-(n - lo) // (2 * workers)))))
        edges.append((lo, hi))
        lo = hi
    return edges


def scenario_spec(scenario: Scenario, energy: bool = False, prefix_reuse: bool = True) -> ScenarioSpec:
    """What a worker needs to build its Evaluator: the scenario as TOML, its source, and whether
    the FMU's energy sums and prefix reuse are on (``Evaluator(energy=..., prefix_reuse=...)``)."""
    return scenario.to_toml(), scenario.source, bool(energy), bool(prefix_reuse)


def scenario_from_spec(spec: ScenarioSpec) -> Scenario:
    toml_text, source = spec[0], spec[1]
    return parse_scenario(tomllib.loads(toml_text), source)


_EVALUATORS: dict[tuple[str, bool, bool, int], Evaluator] = {}
_EVALUATORS_LOCK = threading.Lock()


def cached_evaluator(spec: ScenarioSpec) -> Evaluator:
    """This worker thread's Evaluator for the scenario, built on first use (one FMU instance
    is not for several threads); keyed by the TOML's sha256, so a new scenario gets its own."""
    key = (hashlib.sha256(spec[0].encode()).hexdigest(), spec[2], spec[3], threading.get_ident())
    with _EVALUATORS_LOCK:
        evaluator = _EVALUATORS.get(key)
        if evaluator is None:
            evaluator = _EVALUATORS[key] = Evaluator(scenario_from_spec(spec), energy=spec[2],
                                                                 prefix_reuse=spec[3])
    return evaluator


def close_cached_evaluators() -> None:
    """Close the cached Evaluators (each removes its unpacked FMU)."""
    with _EVALUATORS_LOCK:
        evaluators = list(_EVALUATORS.values())
        _EVALUATORS.clear()
    for evaluator in evaluators:
        evaluator.close()

