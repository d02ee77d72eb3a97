"""Evaluate many candidates: serially, in a process pool, or on a Dask cluster.

``make_mapper(scenario, workers, dask_scheduler, dask_local_workers)`` is a context
manager that yields a ``Mapper``: ``mapper(genes_list) -> list[Evaluation]``, results
in the order of ``genes_list`` whatever the scheduling, so a GA's results do not
depend on how (or on how many workers) candidates were evaluated.

* serial (``workers == 1``): one ``Evaluator`` in this process;
* process pool (``workers > 1``): a ``ProcessPoolExecutor`` whose initializer builds ONE
  ``Evaluator`` per worker process, once; candidates go out in chunks (two per
  worker per call) as one ``(n, genes)`` int8 array each, which pickles as a single
  buffer.  Workers use the ``START_METHOD`` start method, "forkserver": no fork of a
  parent that holds threads (Dask, the GA's caller) or loaded FMUs, as "fork" would do, and
  cheaper than "spawn": the server (started once per process, preloading numpy and
  fmpy) forks each worker with them imported; the worker then imports sctm_cosim from
  the parent's sys.path, so it runs the same package as the parent.  Measured on 2 workers with the
  Case 1 FMU: first pool 0.15-0.40 s, later pools 0.05 s; spawn 0.53 s every time; fork 0.03 s.
  Workers ignore SIGINT, so Ctrl-C reaches only the GA, which ends the generation and
  writes its checkpoint.  A script using workers > 1 needs the usual
  ``if __name__ == "__main__":`` guard.  If a worker dies (segfault, OOM killer,
  SIGKILL) the pool does not hang: the call's lost chunks are evaluated again in a fresh
  pool, once; if that pool breaks too, ``WorkerCrashed`` is raised;
* Dask (``dask_scheduler`` address or ``dask_local_workers``): a ``distributed.Client``
  connected to the scheduler, or to a ``LocalCluster(n_workers, threads_per_worker=1,
  processes=True)`` started here and closed on exit.  On single-threaded workers each
  worker holds one ``DaskEvaluatorActor`` (an Evaluator) and gets one batch per call,
  client to worker directly; measured on 2 workers, 0.8-0.96 of the process pool's
  generations per second, against 0.70 with one scheduled task per batch.  A batch whose
  actor is lost with its worker is re-run as an ordinary task, which Dask re-runs itself
  if needed, and the actors are rebuilt.  On multi-threaded workers (where Dask would run
  a worker's actors in one thread) batches are tasks; each worker thread then keeps one
  ``Evaluator`` per scenario in a module-level cache (keyed by the scenario TOML's
  sha256).  Results come back in submission order.  A remote cluster's workers need
  ``sctm_cosim`` (with its FMUs) installed.
"""

from __future__ import annotations

import hashlib
import math
import multiprocessing
import os
import signal
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from multiprocessing import util as _mp_util
from typing import Any, Callable, Iterator, Protocol, Sequence

import numpy as np

from .evaluation import Evaluation, Evaluator
from .scenario import Scenario, parse_scenario

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

START_METHOD = "forkserver"
"""multiprocessing start method of the pool's workers (see the module docstring)."""

CHUNKS_PER_WORKER = 2   # per call and worker: enough to overlap making and evaluating (measured: 2 beats 3 and 4)
CHUNK_TIMEOUT = float(os.environ.get("SCTM_COSIM_CHUNK_TIMEOUT", "600"))
"""Seconds a pool chunk may take before its workers are taken for hung and replaced."""
ACTOR_START_TIMEOUT = 60.0
"""Seconds a Dask worker may take to start its evaluator actor; after that, tasks are used."""


class WorkerCrashed(RuntimeError):
    """Worker processes died twice while evaluating the same candidates."""


class Mapper(Protocol):
    """Evaluates candidates in order: ``mapper(genes_list) -> list[Evaluation]``."""

    kind: str
    workers: int
    chunks_per_worker: int
    """How many ``submit`` calls per worker a caller should split a batch into: enough to
    overlap making candidates with evaluating them, few enough to keep the per-call cost small."""

    def __call__(self, genes_list: Sequence[Sequence[int]]) -> list[Evaluation]: ...

    def submit(self, genes_list: Sequence[Sequence[int]]) -> Callable[[], list[Evaluation]]:
        """Start evaluating; the returned function waits for the results, in order."""
        ...


def _as_batch(genes_list: Sequence[Sequence[int]]) -> np.ndarray:
    """Candidates as one (n, genes) int8 array: cheap to pickle."""
    if len(genes_list) == 0:
        return np.zeros((0, 0), dtype=np.int8)
    if isinstance(genes_list, np.ndarray) and genes_list.ndim == 2:
        return np.ascontiguousarray(genes_list, dtype=np.int8)
    return np.stack([np.asarray(g, dtype=np.int8) for g in genes_list])


def _chunks(n: int, parts: int) -> list[slice]:
    """Split range(n) into at most ``parts`` contiguous, nearly equal slices."""
    parts = max(1, min(parts, n))
    size = math.ceil(n / parts) if n else 0
    return [slice(i, min(i + size, n)) for i in range(0, n, size)] if n else []


def _scenario_from_toml(text: str, source: str) -> Scenario:
    return parse_scenario(tomllib.loads(text), source)


# --------------------------------------------------------------------------- serial


class SerialMapper:
    """One Evaluator in this process."""

    kind = "serial"
    workers = 1
    chunks_per_worker = 1   # nothing to overlap with

    def __init__(self, scenario: Scenario) -> None:
        self.evaluator = Evaluator(scenario)

    def __call__(self, genes_list: Sequence[Sequence[int]]) -> list[Evaluation]:
        ev = self.evaluator
        return [ev.evaluate(g) for g in _as_batch(genes_list)]

    def submit(self, genes_list: Sequence[Sequence[int]]) -> Callable[[], list[Evaluation]]:
        results = self(genes_list)   # in this process there is nothing to overlap with
        return lambda: results

    def close(self) -> None:
        self.evaluator.close()


# --------------------------------------------------------------------------- process pool

_WORKER_EVALUATOR: Evaluator | None = None


def _pool_init(toml_text: str, source: str) -> None:
    """Pool worker initializer: ignore SIGINT, build this process's one Evaluator."""
    global _WORKER_EVALUATOR
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER_EVALUATOR = Evaluator(_scenario_from_toml(toml_text, source))
    # multiprocessing children leave through os._exit (no atexit): a Finalize with an
    # exit priority runs on their way out and removes the unpacked FMU.
    _mp_util.Finalize(_WORKER_EVALUATOR, _WORKER_EVALUATOR.close, exitpriority=10)


def _pool_eval(batch: np.ndarray) -> list[Evaluation]:
    ev = _WORKER_EVALUATOR
    if ev is None:  # pragma: no cover - initializer failed
        raise RuntimeError("pool worker has no Evaluator (its initializer failed)")
    return [ev.evaluate(g) for g in batch]


def _pool_ping(_: int = 0) -> int:
    return os.getpid()


class PoolMapper:
    """A ProcessPoolExecutor of ``workers`` processes, one Evaluator each."""

    kind = "pool"
    chunks_per_worker = CHUNKS_PER_WORKER

    def __init__(self, scenario: Scenario, workers: int, start_method: str = START_METHOD) -> None:
        self.workers = workers
        self._initargs = (scenario.to_toml(), scenario.source)
        self._context = multiprocessing.get_context(start_method)
        if start_method == "forkserver":
            # The server imports numpy and fmpy once; each worker forks from it with them
            # imported.  Not sctm_cosim nor __main__: up to Python 3.12 the server imports its
            # preloads with the parent's working directory first on sys.path, so in a
            # checkout the workers got the source tree's sctm_cosim (and its stale FMU
            # builds) while the parent used the installed one.  Workers import sctm_cosim
            # after they have taken the parent's sys.path.  Takes effect when the server
            # starts (first forkserver use in this process).
            self._context.set_forkserver_preload(["numpy", "fmpy"])
        self.restarts = 0
        self._pool = self._new_pool()
        try:
            self.warm_up()
        except BrokenProcessPool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            raise WorkerCrashed(
                f"the evaluation worker processes ({start_method}) failed to start; their error is "
                "printed above. A script that uses workers > 1 must guard its top-level code with "
                "`if __name__ == \"__main__\":`, and sctm_cosim (with its FMUs) must be importable "
                "in a fresh interpreter.") from None

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=self._context,
                                   initializer=_pool_init, initargs=self._initargs)

    def warm_up(self) -> None:
        """Start every worker and build its Evaluator now, not in the first call."""
        list(self._pool.map(_pool_ping, range(self.workers)))

    def pids(self) -> list[int]:
        """Process ids of the current workers (for tests and diagnostics)."""
        return [p.pid for p in list(self._pool._processes.values())]  # noqa: SLF001

    def __call__(self, genes_list: Sequence[Sequence[int]]) -> list[Evaluation]:
        batch = _as_batch(genes_list)
        slices = _chunks(len(batch), self.workers * self.chunks_per_worker)
        results: list[list[Evaluation] | None] = [None] * len(slices)
        for attempt in range(2):
            todo = [i for i, r in enumerate(results) if r is None]
            if not todo:
                break
            if attempt:
                self._restart()
            futures = {}
            try:
                for i in todo:
                    futures[i] = self._pool.submit(_pool_eval, batch[slices[i]])
            except BrokenProcessPool:
                pass  # broken before everything was submitted: the rest is retried
            for i, fut in futures.items():
                try:
                    results[i] = fut.result(timeout=CHUNK_TIMEOUT)
                except (BrokenProcessPool, FutureTimeout):
                    pass   # a dead or hung worker: the chunk is evaluated again in a fresh pool
        missing = sum(s.stop - s.start for s, r in zip(slices, results) if r is None)
        if missing:
            raise WorkerCrashed(
                f"evaluation worker processes died twice while evaluating {missing} candidate(s) "
                "(a crash in the FMU, the out-of-memory killer, or a killed process); the pool "
                "was restarted once. Run with workers=1 to see the error in this process.")
        return [e for r in results for e in r]  # type: ignore[union-attr]

    def submit(self, genes_list: Sequence[Sequence[int]]) -> Callable[[], list[Evaluation]]:
        batch = _as_batch(genes_list)
        try:
            fut = self._pool.submit(_pool_eval, batch)
        except BrokenProcessPool:
            fut = None

        def collect() -> list[Evaluation]:
            if fut is not None:
                try:
                    return fut.result(timeout=CHUNK_TIMEOUT)
                except (BrokenProcessPool, FutureTimeout):
                    pass
            return self(batch)   # the retrying path: a fresh pool, once
        return collect

    def _stop_pool(self) -> None:
        """Shut the pool down without waiting on workers that may be dead or hung."""
        procs = list(self._pool._processes.values())  # noqa: SLF001
        self._pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=5.0)
            if p.is_alive():
                p.kill()
                p.join(timeout=5.0)

    def _restart(self) -> None:
        self.restarts += 1
        self._stop_pool()
        self._pool = self._new_pool()

    def close(self) -> None:
        self._stop_pool()


# --------------------------------------------------------------------------- Dask

_DASK_EVALUATORS: dict[tuple[str, int], Evaluator] = {}
_DASK_LOCK = threading.Lock()


def _dask_evaluator(toml_text: str, source: str) -> Evaluator:
    """This worker thread's Evaluator for the scenario (built on first use)."""
    key = (hashlib.sha256(toml_text.encode()).hexdigest(), threading.get_ident())
    with _DASK_LOCK:
        ev = _DASK_EVALUATORS.get(key)
        if ev is None:
            ev = Evaluator(_scenario_from_toml(toml_text, source))
            _DASK_EVALUATORS[key] = ev
    return ev


def _dask_eval(scenario: tuple[str, str], batch: np.ndarray) -> list[Evaluation]:
    ev = _dask_evaluator(*scenario)
    return [ev.evaluate(g) for g in batch]


class DaskEvaluatorActor:
    """A Dask actor: one Evaluator living on one worker.  Calling it goes from the client
    straight to that worker; a task goes through the scheduler both ways, which on a busy
    2-core machine cost a generation about a third more time than the process pool."""

    def __init__(self, toml_text: str, source: str) -> None:
        self._evaluator = Evaluator(_scenario_from_toml(toml_text, source))

    def evaluate(self, batch: np.ndarray) -> list[Evaluation]:
        return [self._evaluator.evaluate(g) for g in batch]


class DaskMapper:
    """Evaluates on a Dask distributed cluster (a remote scheduler or a LocalCluster).

    On workers of one thread each (the LocalCluster started here; the usual layout for
    this CPU-bound work) candidates go to one ``DaskEvaluatorActor`` per worker, one batch
    per actor and call.  An actor does not survive its worker: a batch whose actor is lost
    (worker killed, out of memory, network) is evaluated again as an ordinary task
    (``retries=2``: Dask re-runs it elsewhere if that worker dies too), and the actors are
    rebuilt on the workers there are at the next call; every 10th call also checks for
    workers that joined or left.  Dask runs all actors of a worker in one thread, so on a
    cluster with multi-threaded workers every batch is an ordinary task instead (two per
    worker thread and call), as it is on every fallback.
    """

    kind = "dask"

    def __init__(self, scenario: Scenario, scheduler: str | None = None,
                 local_workers: int | None = None) -> None:
        import logging

        from distributed import Client, LocalCluster

        self._cluster: Any = None
        if scheduler is not None:
            self.client = Client(scheduler)
        else:
            self._cluster = LocalCluster(n_workers=local_workers, threads_per_worker=1, processes=True,
                                         dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self._cluster)
        self._spec = (scenario.to_toml(), scenario.source)
        # for the tasks: the scenario goes to the workers once, tasks refer to it by its future
        self._scenario = self.client.scatter(self._spec, broadcast=True)
        self._actor_futures: list[Any] = []
        self._actors: list[Any] = []
        self._stale = False
        self._pending = 0   # actor calls started and not yet collected
        self._layout: dict[str, int] = {}
        self._turn = 0
        self._calls = 0
        self.rebuilds = 0
        self._build_actors()

    @property
    def chunks_per_worker(self) -> int:
        """One batch per actor and call; with tasks two, to overlap their round trips."""
        return 1 if self._actors else 2

    def _worker_layout(self) -> dict[str, int]:
        """Threads of each worker, by address."""
        info = self.client.scheduler_info()
        return {addr: int(w.get("nthreads", 1)) for addr, w in info.get("workers", {}).items()}

    def _build_actors(self) -> None:
        for f in self._actor_futures:
            f.release()
        self._stale = False
        self._layout = self._worker_layout()
        single = bool(self._layout) and all(n == 1 for n in self._layout.values())
        addresses = sorted(self._layout) if single else []
        self._actor_futures = [self.client.submit(DaskEvaluatorActor, *self._spec, actor=True, workers=[addr],
                                                  allow_other_workers=False, pure=False)
                               for addr in addresses]
        try:
            self._actors = [f.result(timeout=ACTOR_START_TIMEOUT) for f in self._actor_futures]
        except Exception:   # noqa: BLE001 - a worker gone or stuck while starting: use tasks for now
            for f in self._actor_futures:
                f.release()
            self._actor_futures, self._actors = [], []
        self.workers = max(1, sum(self._layout.values()))

    def _check_actors(self) -> None:
        """Rebuild the actors if one was lost or (every 10th call) the workers changed, but
        not while an actor call is pending (releasing its actor would make it fail)."""
        self._calls += 1
        if self._pending:
            return
        lost = self._stale or any(f.status != "finished" for f in self._actor_futures)
        if lost or (self._calls % 10 == 0 and self._worker_layout() != self._layout):
            self.rebuilds += 1
            self._build_actors()

    def _start(self, batch: np.ndarray) -> Callable[[], list[Evaluation]]:
        fut = None
        if self._actors:
            actor = self._actors[self._turn % len(self._actors)]
            self._turn += 1
            try:
                fut = actor.evaluate(batch)
            except Exception:   # noqa: BLE001 - the actor is unusable: evaluate as a task
                self._stale = True
        if fut is None:
            return self._start_task(batch)
        self._pending += 1
        done = False

        def collect() -> list[Evaluation]:
            nonlocal done
            try:
                return fut.result(timeout=CHUNK_TIMEOUT)
            except Exception:   # noqa: BLE001 - lost worker, closed comm, timeout: as a task
                self._stale = True   # rebuild the actors at the next call
                return self._start_task(batch)()
            finally:
                if not done:
                    done = True
                    self._pending -= 1
        return collect

    def _start_task(self, batch: np.ndarray) -> Callable[[], list[Evaluation]]:
        task = self.client.submit(_dask_eval, self._scenario, batch, pure=False, retries=2)

        def collect() -> list[Evaluation]:
            try:
                return self.client.gather(task)
            finally:
                task.release()
        return collect

    def __call__(self, genes_list: Sequence[Sequence[int]]) -> list[Evaluation]:
        batch = _as_batch(genes_list)
        self._check_actors()
        collects = [self._start(batch[s]) for s in _chunks(len(batch), self.workers * self.chunks_per_worker)]
        return [e for collect in collects for e in collect()]

    def submit(self, genes_list: Sequence[Sequence[int]]) -> Callable[[], list[Evaluation]]:
        self._check_actors()
        return self._start(_as_batch(genes_list))

    def close(self) -> None:
        try:
            for f in self._actor_futures:
                f.release()
            self.client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()


# --------------------------------------------------------------------------- factory


@contextmanager
def make_mapper(scenario: Scenario, workers: int = 1, dask_scheduler: str | None = None,
                dask_local_workers: int | None = None) -> Iterator[Mapper]:
    """Yield a Mapper for ``scenario``; its processes or cluster are shut down on exit.

    Dask is used if ``dask_scheduler`` (an address such as ``"tcp://host:8786"``) or
    ``dask_local_workers`` (start a LocalCluster of that many single-threaded worker
    processes) is given, and ``workers`` is then ignored; otherwise ``workers > 1`` gives a
    process pool, ``workers == 1`` serial evaluation and ``workers == 0`` one process per CPU
    (serial on a one-CPU machine).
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
    mapper: SerialMapper | PoolMapper | DaskMapper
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
