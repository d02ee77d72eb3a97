"""Dask: on single-threaded workers, one actor (an Evaluator) per worker, each submit shared out
among them, client to worker directly; else, and as the fallback for an actor lost with its
worker, ``client.submit`` tasks carrying the scenario, each worker thread keeping one
Evaluator per scenario.  Actors, not tasks only: 0.90 of the pool against 0.71 on the paper GA
with 2 workers (docs/BENCHMARKS.md)."""

from __future__ import annotations

import logging
import pickle
from typing import Any, Callable

import numpy as np

from ..evaluation import Evaluation
from ..scenario import Scenario
from .base import GenesBatch, ScenarioSpec, as_batch, cached_evaluator, chunk_edges, scenario_spec

TASKS_PER_THREAD = 1   # tasks per worker thread a submit is split into, without actors
STREAM_PARTS_PER_THREAD = 2   # parts per worker thread of a batch made progressively ("sctm")
ACTOR_TIMEOUT = 600.0   # seconds an actor call may take before its share is run as a task
USE_ACTORS = True   # False: tasks only (for measurements)


def local_cluster(workers: int) -> Any:
    """A LocalCluster of ``workers`` single-threaded worker processes, without the statistical
    profiler (it samples each worker's stack every 10 ms, taking the GIL from the evaluation)
    and with the event-loop watchdog ticking every second instead of every 20 ms."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s"}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                            silence_logs=logging.ERROR)


def _dask_eval(spec: ScenarioSpec, batch: np.ndarray) -> bytes:
    """The batch's evaluations as one pickled list: Dask then moves one bytes object instead of
    serialising the list's items one by one."""
    evaluator = cached_evaluator(spec)
    return pickle.dumps([evaluator.evaluate(g) for g in batch], protocol=pickle.HIGHEST_PROTOCOL)


class EvaluatorActor:
    """A Dask actor: one Evaluator on one worker, called from the client directly."""

    def __init__(self, spec: ScenarioSpec) -> None:
        self._spec = spec

    def evaluate(self, batch: np.ndarray) -> bytes:
        return _dask_eval(self._spec, batch)


class DaskMapper:
    """Evaluates on a Dask distributed cluster: a remote scheduler, or a LocalCluster of
    ``local_workers`` single-threaded worker processes started here (module docstring).  A
    share whose actor is lost runs as a task, which Dask re-runs if its worker dies too, and the
    actors are rebuilt at the next submit.  Results come back in submission order.  A remote
    cluster's workers need sctm_cosim (with its FMUs) installed."""

    kind = "dask"
    batch_parts = 1   # submit splits a batch itself

    def __init__(self, scenario: Scenario, scheduler: str | None = None,
                 local_workers: int | None = None, energy: bool = False, prefix_reuse: bool = True) -> None:
        from distributed import Client

        self._cluster: Any = None
        if scheduler is not None:
            self.client = Client(scheduler)
        else:
            self._cluster = local_cluster(local_workers or 1)
            self.client = Client(self._cluster, direct_to_workers=True)
        # the scenario goes with each task, by value (a few kB): a scattered copy could be lost
        # with a killed worker, and the task with it ("lost dependencies")
        self._spec = scenario_spec(scenario, energy, prefix_reuse)
        threads = self.client.nthreads()
        self.workers = max(1, sum(threads.values()))
        self.stream_parts = STREAM_PARTS_PER_THREAD * self.workers
        self._actors: list[Any] = []
        self._actor_futures: list[Any] = []
        self._stale = USE_ACTORS and all(n == 1 for n in threads.values())
        self.rebuilds = 0
        self._submits = 0

    def _build_actors(self) -> None:
        """One actor on each worker (none if one does not start: tasks then)."""
        for f in self._actor_futures:
            f.release()
        self._stale = False
        self.rebuilds += 1
        addresses = sorted(self.client.nthreads())
        self._actor_futures = [self.client.submit(EvaluatorActor, self._spec, actor=True, workers=[a],
                                                  allow_other_workers=False, pure=False) for a in addresses]
        try:
            self._actors = [f.result(timeout=60) for f in self._actor_futures]
        except Exception:   # noqa: BLE001 - a worker gone or stuck while starting
            self._actors = []

    def _share(self, batch: np.ndarray) -> Callable[[], list[Evaluation]]:
        """The batch in equal shares, one call to each actor."""
        edges = chunk_edges(len(batch), len(self._actors)) if len(batch) else []
        calls = [(batch[lo:hi], actor.evaluate(batch[lo:hi])) for (lo, hi), actor in zip(edges, self._actors)]

        def one(part: np.ndarray, fut: Any) -> bytes:
            try:
                payload: bytes = fut.result(timeout=ACTOR_TIMEOUT)
                return payload
            except Exception:   # noqa: BLE001 - the actor's worker is gone: as a task
                self._stale = True
                task = self.client.submit(_dask_eval, self._spec, part, pure=False, retries=2)
                return task.result()
        return lambda: [e for part, fut in calls for e in pickle.loads(one(part, fut))]

    def submit(self, genes_list: GenesBatch) -> Callable[[], list[Evaluation]]:
        batch = as_batch(genes_list)
        self._submits += 1
        if self._actors and self._submits % 10 == 0 and len(self.client.nthreads()) != len(self._actors):
            self._stale = True   # a worker joined, or came back after a loss
        if self._stale:
            self._build_actors()
        if self._actors:
            return self._share(batch)
        edges = chunk_edges(len(batch), TASKS_PER_THREAD * self.workers) if len(batch) else []
        tasks = [self.client.submit(_dask_eval, self._spec, batch[lo:hi], pure=False, retries=2)
                 for lo, hi in edges]

        def collect() -> list[Evaluation]:
            try:
                return [e for payload in self.client.gather(tasks) for e in pickle.loads(payload)]
            finally:
                for task in tasks:
                    task.release()
        return collect

    def __call__(self, genes_list: GenesBatch) -> list[Evaluation]:
        return self.submit(genes_list)()

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()
