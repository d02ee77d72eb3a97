"""Where a study's runs execute: serially here, in a process pool, or on a Dask cluster (a
LocalCluster started here, or a running scheduler with `dask worker` processes).  Whole runs are
the unit of work; each yields its (task, status, message) as it finishes, in any order.  A run
whose Dask worker is lost is run again by Dask on another worker, from its checkpoint."""

from __future__ import annotations

import multiprocessing
import os
import signal
import uuid
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Iterator, Sequence

from .point_run import FAILED, PointTask, run_point

Outcome = tuple[PointTask, str, str]


def _outcome(task: PointTask, fut: Any) -> Outcome:
    """The finished future's outcome; a run lost with its process (a killed pool worker, a task
    Dask gave up on) is a failed run, which the study's --resume runs again."""
    try:
        status, message = fut.result()
    except Exception as exc:   # noqa: BLE001 - the worker, not the run, failed
        return task, FAILED, f"{type(exc).__name__}: {exc}"
    return task, status, message


def run_serial(tasks: Sequence[PointTask]) -> Iterator[Outcome]:
    for task in tasks:
        yield (task, *run_point(task))


def run_pool(tasks: Sequence[PointTask], workers: int) -> Iterator[Outcome]:
    """At most ``workers`` runs at a time, each in its own process (forkserver: no inherited
    threads or FMU instances).  On an interruption of this process the waiting runs are dropped
    and the running ones are interrupted too: they keep their checkpoints for --resume."""
    ctx = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        pending: dict[Future[tuple[str, str]], PointTask] = {pool.submit(run_point, t): t for t in tasks}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield _outcome(pending.pop(fut), fut)
        except BaseException:
            for fut in pending:
                fut.cancel()
            _interrupt(pool)
            raise


def _interrupt(pool: ProcessPoolExecutor) -> None:
    """SIGINT to the pool's processes: their runs save a checkpoint and stop, so leaving the pool
    does not wait for whole runs (a Ctrl-C on a terminal has reached them already)."""
    for proc in list(getattr(pool, "_processes", {}).values()):   # the executor keeps no public list
        try:
            os.kill(proc.pid, signal.SIGINT)
        except (OSError, AttributeError):
            pass


def _client(scheduler: str | None, local_workers: int | None) -> tuple[Any, Any]:
    """(client, cluster or None): a client of the running scheduler, or of a LocalCluster of
    single-threaded worker processes started here (the evaluation back-end's)."""
    from distributed import Client

    from ..backends.dask_cluster import local_cluster

    if scheduler is not None:
        return Client(scheduler, timeout="30s"), None
    cluster = local_cluster(local_workers or 1)
    return Client(cluster), cluster


def run_dask(tasks: Sequence[PointTask], scheduler: str | None = None,
             local_workers: int | None = None) -> Iterator[Outcome]:
    """Every run as one Dask task; a task whose worker dies is rescheduled by Dask (up to its
    ``distributed.scheduler.allowed-failures``) and resumes from the run's checkpoint.  The
    workers need sctm_cosim installed and the study folder at the same path (a shared disk)."""
    from distributed import as_completed

    client, cluster = _client(scheduler, local_workers)
    try:
        futures = {client.submit(run_point, t, key=f"sctm-study-{t.key}-{uuid.uuid4().hex[:8]}", pure=False): t for t in tasks}
        try:
            for fut in as_completed(futures):
                yield _outcome(futures[fut], fut)
        except BaseException:
            client.cancel(list(futures))
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
