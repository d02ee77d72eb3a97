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

__all__ = ["DaskMapper", "Mapper", "PoolMapper", "SerialMapper", "WorkerCrashed", "as_batch", "check_backend",
           "chunk_edges", "make_mapper"]


MAX_WORKERS_PER_CPU = 4
"""More worker processes than this many per CPU only share the CPUs and multiply the memory."""


def check_backend(workers: int = 1, dask_scheduler: str | None = None,
                  dask_local_workers: int | None = None) -> int:
    """``make_mapper``'s arguments checked (ValueError naming the argument and the fix), so a
    caller can refuse them before it creates anything; returns the worker count (0 resolved)."""
    cpus = os.cpu_count() or 1
    if dask_scheduler is not None and dask_local_workers is not None:
        raise ValueError("give either dask_scheduler (connect to a cluster) or dask_local_workers "
                         "(start a local one), not both")
    for name, n in (("workers", workers), ("dask_local_workers", dask_local_workers)):
        if n is None:
            continue
        if isinstance(n, bool) or not isinstance(n, int) or n < (0 if name == "workers" else 1):
            raise ValueError(f"{name} must be {'>= 0 (0 = one per CPU)' if name == 'workers' else '>= 1'}, "
                             f"got {n!r}")
        if n > MAX_WORKERS_PER_CPU * cpus:
            raise ValueError(f"{name} = {n} is more than {MAX_WORKERS_PER_CPU} per CPU ({cpus} CPUs here): "
                             f"use at most {MAX_WORKERS_PER_CPU * cpus}"
                             f"{' (0 = one per CPU)' if name == 'workers' else ''}, or a Dask cluster with "
                             "more machines")
    return workers or cpus


@contextmanager
def make_mapper(scenario: Scenario, workers: int = 1, dask_scheduler: str | None = None,
                dask_local_workers: int | None = None, energy: bool = False,
                prefix_reuse: bool = True) -> Iterator[Mapper]:
    """Yield a Mapper for ``scenario``; its processes or cluster are shut down on exit.
    ``energy``: the evaluations carry the FMU's energy sums (``Evaluator(energy=True)``);
    ``prefix_reuse``: every Evaluator starts candidates from kept prefixes (``Evaluator``).

    Dask is used if ``dask_scheduler`` (an address such as ``"tcp://host:8786"``) or
    ``dask_local_workers`` (start a LocalCluster of that many single-threaded worker processes)
    is given, and ``workers`` is then ignored; otherwise ``workers > 1`` gives a process pool,
    ``workers == 1`` serial evaluation and ``workers == 0`` one process per CPU (serial on a
    one-CPU machine).  A script using workers > 1 needs the ``if __name__ == "__main__":`` guard.
    """
    workers = check_backend(workers, dask_scheduler, dask_local_workers)
    mapper: Mapper
    if dask_scheduler is not None or dask_local_workers is not None:
        mapper = DaskMapper(scenario, dask_scheduler, dask_local_workers, energy=energy,
                            prefix_reuse=prefix_reuse)
    elif workers > 1:
        mapper = PoolMapper(scenario, workers, energy=energy, prefix_reuse=prefix_reuse)
    else:
        mapper = SerialMapper(scenario, energy=energy, prefix_reuse=prefix_reuse)
    try:
        yield mapper
    finally:
        mapper.close()
