"""Evaluate many candidates: serially, in a process pool, or on a Dask cluster.

``make_mapper(scenario, workers, dask_scheduler, dask_local_workers)`` is a context
manager that yields a ``Mapper``: ``mapper(genes_list) -> list[Evaluation]``, results
in the order of ``genes_list`` whatever the scheduling, so a GA's results do not
depend on how (or on how many workers) candidates were evaluated.

* serial (``workers == 1``): one ``Evaluator`` in this process;
* process pool (``workers > 1``): ``workers`` processes that build ONE ``Evaluator``
  each, once, and take batches from this process through a pipe each, one batch in
  flight per worker (``PoolMapper``); a call goes out in chunks (two per worker), each one
  ``(n, genes)`` int8 array.  Workers use the ``START_METHOD`` start method, "forkserver": no fork of a
  parent that holds threads (Dask, the GA's caller) or loaded FMUs, as "fork" would do, and
  cheaper than "spawn": the server (started once per process, preloading numpy and
  fmpy) forks each worker with them imported; the worker then imports sctm_cosim from
  the parent's sys.path, so it runs the same package as the parent.  Measured on 2 workers with the
  Case 1 FMU: first pool 0.15-0.40 s, later pools 0.05 s; spawn 0.53 s every time; fork 0.03 s.
  Workers ignore SIGINT, so Ctrl-C reaches only the GA, which ends the generation and
  writes its checkpoint.  A script using workers > 1 needs the usual
  ``if __name__ == "__main__":`` guard (without it the workers die while starting, and
  ``WorkerCrashed`` says so).  If a worker dies (segfault, OOM killer, SIGKILL) or hangs
  (a batch takes more than ``CHUNK_TIMEOUT``) the pool does not hang: a fresh worker takes
  its place and evaluates its batch again, once; a batch lost twice raises ``WorkerCrashed``;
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

import contextlib
import hashlib
import itertools
import math
import multiprocessing
import os
import pickle
import signal
import threading
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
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

CHUNKS_PER_WORKER = 2   # per call and worker (measured, paper GA on Case 1: 1 and 2 alike, 3 and 5 slower)
CHUNK_TIMEOUT = float(os.environ.get("SCTM_COSIM_CHUNK_TIMEOUT", "600"))
"""Seconds a pool chunk may take before its workers are taken for hung and replaced."""
CLOSE_TIMEOUT = 5.0
"""Seconds ``PoolMapper.close`` lets the batches still being evaluated run before it kills their workers."""
WORKER_START_TIMEOUT = 60.0
"""Seconds a pool worker may take to start and build its Evaluator."""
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


def _pool_worker(conn: Connection, toml_text: str, source: str) -> None:
    """A pool worker's life: build one Evaluator, report ("ready", pid, package), then
    evaluate each batch received and send back ("ok", evaluations) or ("raise", exception),
    until the pipe closes or an empty message arrives."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the GA's to handle
    import sctm_cosim

    try:
        evaluator = Evaluator(_scenario_from_toml(toml_text, source))
    except BaseException as exc:   # noqa: BLE001 - reported to the master, which raises it
        with contextlib.suppress(OSError):   # unless it is gone
            conn.send(("raise", _picklable(exc)))
        return
    try:
        conn.send(("ready", os.getpid(), sctm_cosim.__file__))
        while True:
            try:
                batch = conn.recv()
            except EOFError:   # the master is gone
                return
            if batch is None:
                return
            try:
                reply: tuple = ("ok", [evaluator.evaluate(g) for g in batch])
            except Exception as exc:   # noqa: BLE001 - e.g. invalid genes: the caller's error
                reply = ("raise", _picklable(exc))
            conn.send(reply)
    except OSError:   # broken pipe: the master is gone or closed this worker's pipe
        return
    finally:
        evaluator.close()   # removes the unpacked FMU


def _picklable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else a RuntimeError that names it."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:   # noqa: BLE001
        return RuntimeError(f"{type(exc).__name__}: {exc}")


@dataclass
class _Job:
    ticket: int
    batch: np.ndarray
    attempts: int = 0   # times lost with a worker that was evaluating it


@dataclass
class _Slot:
    """One worker process and the job it is evaluating (None: idle)."""

    process: Any
    conn: Connection
    job: _Job | None = None
    sent: float = 0.0   # time.monotonic() when the job was sent


class PoolMapper:
    """``workers`` processes with one Evaluator each, fed by this process through one pipe
    per worker, one batch in flight per worker; more batches wait here and go out when a
    worker's result is taken (in a collect or a call).  Two in flight, measured, gained
    nothing sure, and a batch larger than the pipe's buffer could then deadlock: this
    process blocked sending it while the worker is blocked sending its last result.

    No helper threads: measured against a ``ProcessPoolExecutor`` (whose manager and feeder
    threads take the GIL from the GA's master and add two thread hops per batch), a paper
    GA generation took 1.2-1.5 ms less (25.7 against 27.0 ms, 2 workers, Case 1).  Not for
    use from several threads at once.
    """

    kind = "pool"
    chunks_per_worker = CHUNKS_PER_WORKER

    def __init__(self, scenario: Scenario, workers: int, start_method: str = START_METHOD) -> None:
        if workers < 1:
            raise ValueError(f"a process pool needs workers >= 1, got {workers}")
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
        self.worker_packages: dict[int, str] = {}
        """pid -> the ``sctm_cosim/__init__.py`` each worker imported (the parent's, see above)."""
        self._queue: deque[_Job] = deque()
        self._done: dict[int, tuple] = {}
        self._tickets = itertools.count()
        self._slots: list[_Slot] = []
        try:   # each worker is in _slots from its launch on, so close() stops it whatever happens
            for _ in range(workers):
                self._slots.append(self._launch())
            self._start(self._slots)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ workers

    def _launch(self) -> _Slot:
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_pool_worker, args=(child, *self._initargs),
                                        name="sctm-cosim-worker", daemon=True)
        process.start()
        child.close()   # the worker holds the other end: its death reads as EOF here
        return _Slot(process, parent)

    def _start(self, slots: list[_Slot]) -> None:
        """Wait for each launched worker's "ready"; WorkerCrashed if one dies or fails first."""
        deadline = time.monotonic() + WORKER_START_TIMEOUT
        for slot in slots:
            ready = wait([slot.conn], timeout=max(0.0, deadline - time.monotonic()))
            try:
                msg = slot.conn.recv() if ready else None
            except (EOFError, OSError):
                msg = None
            if msg is not None and msg[0] == "ready":
                self.worker_packages[msg[1]] = msg[2]
                continue
            for s in slots:
                self._stop(s)
            if msg is not None and msg[0] == "raise":
                raise msg[1]   # the worker's Evaluator could not be built: the scenario's error
            what = f"died while starting (exit code {slot.process.exitcode})" if ready else \
                f"did not start within WORKER_START_TIMEOUT = {WORKER_START_TIMEOUT:g} s"
            raise WorkerCrashed(
                f"an evaluation worker process ({self._context.get_start_method()}) {what}; its error, "
                "if any, is printed above. A script that uses workers > 1 must guard its top-level code "
                "with `if __name__ == \"__main__\":`, and sctm_cosim (with its FMUs) must be importable "
                "in a fresh interpreter.")

    def _stop(self, slot: _Slot) -> None:
        """End a worker without waiting long on one that is dead or hung."""
        with contextlib.suppress(OSError, ValueError):
            if slot.process.is_alive() and slot.job is None:
                slot.conn.send(None)
        with contextlib.suppress(OSError):
            slot.conn.close()
        slot.process.join(timeout=5.0 if slot.job is None else 0.0)
        if slot.process.is_alive():
            slot.process.kill()
            slot.process.join(timeout=5.0)
        self.worker_packages.pop(slot.process.pid, None)

    def _replace(self, slot: _Slot, why: str) -> None:
        """A worker died or hung: put a fresh one in its place and its job back in the queue,
        first, unless that job was already lost once (then it fails with WorkerCrashed)."""
        job, slot.job = slot.job, None
        slot.process.kill()   # dead already, or hung
        self._stop(slot)
        self.restarts += 1
        if job is not None:
            job.attempts += 1
            if job.attempts >= 2:
                self._done[job.ticket] = ("lost", len(job.batch), why)
            else:
                self._queue.appendleft(job)
        fresh = self._launch()
        slot.process, slot.conn = fresh.process, fresh.conn   # held by the slot before the wait
        self._start([slot])

    def _abandon(self, slot: _Slot) -> None:
        """An exception (KeyboardInterrupt) cut a message to or from this worker short, so its
        pipe is out of step: kill it (the next use replaces it) and put its job back, not
        counted as an attempt."""
        slot.process.kill()
        job, slot.job = slot.job, None
        if job is not None:
            self._queue.appendleft(job)

    def pids(self) -> list[int]:
        """Process ids of the current workers (for tests and diagnostics)."""
        return [s.process.pid for s in self._slots]

    # ------------------------------------------------------------------ jobs

    def _dispatch(self) -> None:
        """Send waiting jobs to idle workers."""
        for slot in self._slots:
            while slot.job is None and self._queue:
                job = self._queue.popleft()
                slot.job, slot.sent = job, time.monotonic()
                try:
                    slot.conn.send(job.batch)
                except OSError:   # the worker is dead (broken pipe): not an attempt at this job
                    slot.job = None
                    self._queue.appendleft(job)
                    self._replace(slot, "died between two batches")
                except BaseException:
                    self._abandon(slot)
                    raise

    def _service(self, timeout: float | None) -> None:
        """Take the results that arrive within ``timeout`` seconds (None: until one does),
        replacing dead and hung workers, and keep the workers busy."""
        self._dispatch()
        busy = [s for s in self._slots if s.job is not None]
        if not busy:
            return
        now = time.monotonic()
        oldest = min(s.sent for s in busy)
        limit = max(0.0, oldest + CHUNK_TIMEOUT - now)
        ready = set(wait([s.conn for s in busy] + [s.process.sentinel for s in busy],
                         timeout=limit if timeout is None else min(timeout, limit)))
        for slot in busy:
            if slot.conn in ready:
                try:
                    msg = slot.conn.recv()
                except (EOFError, OSError, pickle.UnpicklingError):
                    self._replace(slot, "died while evaluating")
                    continue
                except BaseException:
                    self._abandon(slot)
                    raise
                self._done[slot.job.ticket] = msg   # type: ignore[union-attr]
                slot.job = None
            elif slot.process.sentinel in ready:
                self._replace(slot, "died while evaluating")
            elif time.monotonic() - slot.sent >= CHUNK_TIMEOUT:
                self._replace(slot, f"took more than CHUNK_TIMEOUT = {CHUNK_TIMEOUT:g} s")
        self._dispatch()

    def _result(self, ticket: int) -> list[Evaluation]:
        while ticket not in self._done:
            if not any(s.job is not None and s.job.ticket == ticket for s in self._slots) and \
                    not any(j.ticket == ticket for j in self._queue):
                raise RuntimeError("this batch's results were collected already or its PoolMapper was "
                                   "closed: call each submit's collect once, inside the mapper's `with`")
            self._service(None)
        msg = self._done.pop(ticket)
        if msg[0] == "ok":
            return msg[1]
        if msg[0] == "raise":
            raise msg[1]
        raise WorkerCrashed(
            f"evaluation worker processes failed twice on the same {msg[1]} candidate(s): the second "
            f"one {msg[2]} (a crash or a hang in the FMU, the out-of-memory killer, or a killed "
            "process). Run with workers=1 to see the error in this process.")

    def submit(self, genes_list: Sequence[Sequence[int]]) -> Callable[[], list[Evaluation]]:
        if not self._slots:
            raise RuntimeError("the PoolMapper is closed: submit inside its `with` block")
        ticket = next(self._tickets)
        self._queue.append(_Job(ticket, _as_batch(genes_list)))
        self._dispatch()   # results are taken when collected: no poll here
        return lambda: self._result(ticket)

    def __call__(self, genes_list: Sequence[Sequence[int]]) -> list[Evaluation]:
        batch = _as_batch(genes_list)
        collects = [self.submit(batch[s]) for s in _chunks(len(batch), self.workers * self.chunks_per_worker)]
        results: list[Evaluation] = []
        error: Exception | None = None
        for collect in collects:   # all of them, so no chunk's results are left behind on an error
            try:
                results.extend(collect())
            except Exception as exc:   # noqa: BLE001 - the first is raised once all are in
                error = error or exc
        if error is not None:
            raise error
        return results

    def close(self) -> None:
        """Stop the workers.  Batches still being evaluated get CLOSE_TIMEOUT seconds to end, so
        that their workers leave cleanly (removing their unpacked FMU); then they are killed."""
        self._queue.clear()
        deadline = time.monotonic() + CLOSE_TIMEOUT
        with contextlib.suppress(Exception):
            while busy := [s for s in self._slots if s.job is not None and s.process.is_alive()]:
                ready = wait([s.conn for s in busy] + [s.process.sentinel for s in busy],
                             timeout=max(0.0, deadline - time.monotonic()))
                if not ready:
                    break
                for slot in busy:
                    if slot.conn in ready or slot.process.sentinel in ready:
                        with contextlib.suppress(EOFError, OSError, pickle.UnpicklingError):
                            slot.conn.recv()   # its result, no longer wanted
                        slot.job = None
        for slot in self._slots:
            self._stop(slot)
        self._slots = []
        self._done.clear()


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

        import dask
        from distributed import Client, LocalCluster

        self._cluster: Any = None
        if scheduler is not None:
            self.client = Client(scheduler)
        else:
            # Without the statistical profiler (it samples each worker's stack every 10 ms,
            # taking the GIL from the evaluation) and with the event-loop watchdog ticking
            # every second instead of every 20 ms: measured 0.83 of the pool against 0.82.
            with dask.config.set({"distributed.worker.profile.enabled": False,
                                  "distributed.admin.tick.interval": "1s"}):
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
