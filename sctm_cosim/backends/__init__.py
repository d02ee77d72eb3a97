"""Evaluate many candidates: serially, in a process pool, or on a Dask cluster.

``make_mapper(scenario, workers, dask_scheduler, dask_local_workers)`` is a context manager that
yields a ``Mapper``: ``mapper(genes_list) -> list[Evaluation]`` and ``mapper.submit(genes_list)
-> collect``, results in the order of ``genes_list`` whatever the scheduling, so a GA's results do
not depend on how (or on how many workers) candidates were evaluated.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Iterator

from ..scenario import Scenario
from .base import Mapper, WorkerCrashed, as_batch, chunk_edges
from .dask_cluster import DaskMapper
from .pool import PoolMapper
from .serial import SerialMapper

__all__ = ["DaskMapper", "Mapper", "PoolMapper", "SerialMapper", "WorkerCrashed", "as_batch", "chunk_edges",
           "make_mapper"]


@contextmanager
def make_mapper(scenario: Scenario, workers: int = 1, dask_scheduler: str | None = None,
                dask_local_workers: int | None = None) -> Iterator[Mapper]:
    """Yield a Mapper for ``scenario``; its processes or cluster are shut down on exit.

    Dask is used if ``dask_scheduler`` (an address such as ``"tcp://host:8786"``) or
    ``dask_local_workers`` (start a LocalCluster of that many single-threaded worker processes)
    is given, and ``workers`` is then ignored; otherwise ``workers > 1`` gives a process pool,
    ``workers == 1`` serial evaluation and ``workers == 0`` one process per CPU (serial on a
    one-CPU machine).  A script using workers > 1 needs the ``if __name__ == "__main__":`` guard.
    """
    if dask_scheduler is not None and dask_local_workers is not None:
        raise ValueError("give either dask_scheduler (connect to a cluster) or dask_local_workers "
                         "(start a local one), not both")
    if dask_local_workers is not None and dask_local_workers < 1:
        raise ValueError(f"dask_local_workers must be >= 1, got {dask_local_workers}")
    if workers < 0:
        raise ValueError(f"workers must be >= 0 (0 = one per CPU), got {workers}")
    if workers == 0:
        workers = os.cpu_count() or 1
    mapper: Mapper
    if dask_scheduler is not None or dask_local_workers is not None:
        mapper = DaskMapper(scenario, dask_scheduler, dask_local_workers)
    elif workers > 1:
        mapper = PoolMapper(scenario, workers)
    else:
        mapper = SerialMapper(scenario)
    try:
        yield mapper
    finally:
        mapper.close()
