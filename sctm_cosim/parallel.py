"""Evaluate many candidates: serially, in a process pool, or on a Dask cluster.

``make_mapper(scenario, workers, dask_scheduler, dask_local_workers)`` is a context
manager that yields a ``Mapper``: ``mapper(genes_list) -> list[Evaluation]``, results
in the order of ``genes_list`` whatever the scheduling, so a GA's results do not
depend on how (or on how many workers) candidates were evaluated.

* serial (``workers == 1``): one ``Evaluator`` in this process;
* process pool (``workers > 1``): ``workers`` processes that build ONE ``Evaluator``
  each, once; each call is one job, an ``(n, genes)`` int8 array sent to every worker
  through its pipe, whose rows the workers claim one at a time from a shared counter, so
  they finish together (``PoolMapper``).  Workers use the ``START_METHOD`` start method, "forkserver": no fork of a
  parent that holds threads (Dask, the GA's caller) or loaded FMUs, as "fork" would do, and
  cheaper than "spawn": the server (started once per process, preloading numpy and
  fmpy) forks each worker with them imported; the worker then imports sctm_cosim from
  the parent's sys.path, so it runs the same package as the parent.  Measured on 2 workers with the
  Case 1 FMU: first pool 0.15-0.40 s, later pools 0.05 s; spawn 0.53 s every time; fork 0.03 s.
  Workers ignore SIGINT, so Ctrl-C reaches only the GA, which ends the generation and
  writes its checkpoint.  A script using workers > 1 needs the usual
  ``if __name__ == "__main__":`` guard (without it the workers die while starting, and
  ``WorkerCrashed`` says so).  If a worker dies (segfault, OOM killer, SIGKILL) or hangs
  (no answer within ``CHUNK_TIMEOUT``) the pool does not hang: a fresh worker takes its
  place, and the rows the lost one had claimed are evaluated again, once; rows lost twice
  raise ``WorkerCrashed``;
* Dask (``dask_scheduler`` address or ``dask_local_workers``): a ``distributed.Client``
  connected to the scheduler, or to a ``LocalCluster(n_workers, threads_per_worker=1,
  processes=True)`` started here and closed on exit.  On single-threaded workers each
  worker holds one ``DaskEvaluatorActor`` (an Evaluator) and gets an equal share of each
  call, client to worker directly on the LocalCluster; measured on 2 workers, paper GA,
  0.80-0.87 of the process pool's generations per second (the pool's workers share a job
  row by row, actors get fixed shares, and each Dask round trip costs about 3 ms), against
  0.70 with one scheduled task per batch.  A batch whose
  actor is lost with its worker is re-run as an ordinary task, which Dask re-runs itself
  if needed, and the actors are rebuilt.  On multi-threaded workers (where Dask would run
  a worker's actors in one thread) batches are tasks; each worker thread then keeps one
  ``Evaluator`` per scenario in a module-level cache (keyed by the scenario TOML's
  sha256).  Results come back in submission order.  A remote cluster's workers need
  ``sctm_cosim`` (with its FMUs) installed.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import itertools
import math
import multiprocessing
import multiprocessing.reduction
import os
import pickle
import queue
import select
import signal
import struct
import tempfile
import threading
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass, field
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

STREAM_PARTS_PER_WORKER = 4
"""Pool: parts per worker of a batch made progressively (the "sctm" profile's children)."""
CHUNK_TIMEOUT = float(os.environ.get("SCTM_COSIM_CHUNK_TIMEOUT", "600"))
"""Seconds a pool worker may go without answering its oldest job, or with a message to or from it
stuck in its pipe, before it is taken for hung and replaced."""
CLOSE_TIMEOUT = 5.0
"""Seconds ``PoolMapper.close`` gives its workers to end the candidate each is on (they claim no
more) and leave cleanly, before it kills them."""
WORKER_START_TIMEOUT = 60.0
"""Seconds a pool worker may take to start and build its Evaluator."""
ACTOR_INLINE_ROWS = 400
"""Dask: batches up to this many candidates (a fraction of a second) are evaluated in the
worker's event loop, larger ones in a thread."""
ACTOR_START_TIMEOUT = 60.0
"""Seconds a Dask worker may take to start its evaluator actor; after that, tasks are used."""


class WorkerCrashed(RuntimeError):
    """Worker processes died twice while evaluating the same candidates."""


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
    batch_parts = stream_parts = 1   # nothing to overlap with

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


class _SharedLock:
    """A POSIX record lock on an unlinked temporary file, shared by the pool's processes.  The
    kernel releases it when its holder dies: a worker killed while claiming (SIGKILL, the
    out-of-memory killer) cannot leave the others waiting forever, as a
    ``multiprocessing.Lock`` would.  About 1 us to take and release."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    @classmethod
    def create(cls) -> _SharedLock:
        fd, path = tempfile.mkstemp(prefix="sctm-cosim-claims-")
        os.unlink(path)
        return cls(fd)

    def __reduce__(self) -> tuple:
        # each worker gets its own copy of the descriptor (the same file) when it is started
        return _SharedLock._rebuild, (multiprocessing.reduction.DupFd(self.fd),)

    @staticmethod
    def _rebuild(dup: Any) -> _SharedLock:
        return _SharedLock(dup.detach())

    def claim(self, counters: Any, slot: int) -> int:
        """The next row of the job in ``slot``: its counter's value, then incremented."""
        fcntl.lockf(self.fd, fcntl.LOCK_EX)
        try:
            row = counters[slot]
            counters[slot] = row + 1
        finally:
            fcntl.lockf(self.fd, fcntl.LOCK_UN)
        return row

    def acquire(self, timeout: float) -> bool:
        """Take the lock within ``timeout`` seconds (False if a stopped process holds it, or closed)."""
        if self.fd < 0:
            return False
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.lockf(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return True
            except OSError:
                if time.monotonic() >= deadline:
                    return False
                time.sleep(0.001)

    def release(self) -> None:
        fcntl.lockf(self.fd, fcntl.LOCK_UN)

    def close(self) -> None:
        if self.fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = -1


def _pool_worker(conn: Connection, toml_text: str, source: str, counters: Any, lock: _SharedLock) -> None:
    """A pool worker's life: build one Evaluator, report ("ready", pid, package), then for
    each job received, ``(job id, slot, batch)``, evaluate the rows it claims from the slot's
    counter until none are left, and send back ``(job id, rows, evaluations, error)``; until
    the pipe closes or None arrives.  A thread reads the pipe as messages come, so the master
    never blocks sending a job while this process is blocked sending its results."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the GA's to handle
    import sctm_cosim

    try:
        evaluator = Evaluator(_scenario_from_toml(toml_text, source))
    except BaseException as exc:   # noqa: BLE001 - reported to the master, which raises it
        with contextlib.suppress(OSError):   # unless it is gone
            conn.send(("raise", _picklable(exc)))
        return
    inbox: queue.SimpleQueue = queue.SimpleQueue()

    def read() -> None:
        with contextlib.suppress(EOFError, OSError):
            while (msg := conn.recv()) is not None:
                inbox.put(msg)
        inbox.put(None)   # the master is gone, or says stop

    try:
        conn.send(("ready", os.getpid(), sctm_cosim.__file__))
        threading.Thread(target=read, name="sctm-cosim-inbox", daemon=True).start()
        while (job := inbox.get()) is not None:
            job_id, slot, batch = job
            rows: list[int] = []
            evaluations: list[Evaluation] = []
            error = None
            while (row := lock.claim(counters, slot)) < len(batch):
                try:
                    evaluations.append(evaluator.evaluate(batch[row]))
                except Exception as exc:   # noqa: BLE001 - e.g. invalid genes: the caller's error
                    error = _picklable(exc)
                    break
                rows.append(row)
            conn.send((job_id, rows, evaluations, error))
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


def _has_answer(conn: Connection) -> bool:
    """Whether an answer is waiting in ``conn`` (False if the pipe is broken)."""
    try:
        return conn.poll()
    except (OSError, EOFError):
        return False


class _TimedOut(Exception):
    """A pipe did not take or give a whole message by its deadline: its worker is stopped."""


def _wait_fd(fd: int, events: int, deadline: float) -> None:
    remaining = deadline - time.monotonic()
    if remaining <= 0:
        raise _TimedOut
    poller = select.poll()
    poller.register(fd, events)
    poller.poll(remaining * 1e3)


def _send_framed(conn: Connection, data: bytes, deadline: float) -> None:
    """``conn.send_bytes(data)`` (the same framing, so the worker reads it with ``recv``),
    but raising _TimedOut at ``deadline`` (``time.monotonic()``) instead of blocking for ever
    on a worker that has stopped reading (SIGSTOP, a frozen machine) and whose pipe is full."""
    n = len(data)
    fd = conn.fileno()
    os.set_blocking(fd, False)
    try:
        for part in (struct.pack("!i", n) if n <= 0x7FFFFFFF else struct.pack("!iQ", -1, n), data):
            view = memoryview(part)
            while view:
                try:
                    view = view[os.write(fd, view):]
                except BlockingIOError:
                    _wait_fd(fd, select.POLLOUT, deadline)
    finally:
        os.set_blocking(fd, True)


def _read_exact(fd: int, n: int, deadline: float) -> bytearray:
    buf = bytearray()
    while len(buf) < n:
        try:
            chunk = os.read(fd, n - len(buf))
        except BlockingIOError:
            _wait_fd(fd, select.POLLIN, deadline)
            continue
        if not chunk:
            raise EOFError
        buf += chunk
    return buf


def _recv_framed(conn: Connection, deadline: float) -> Any:
    """``conn.recv()``, raising _TimedOut at ``deadline`` if the message stops coming (a
    worker stopped in the middle of writing it) and EOFError if the worker died."""
    fd = conn.fileno()
    os.set_blocking(fd, False)
    try:
        (size,) = struct.unpack("!i", _read_exact(fd, 4, deadline))
        if size == -1:
            (size,) = struct.unpack("!Q", _read_exact(fd, 8, deadline))
        return pickle.loads(_read_exact(fd, size, deadline))
    finally:
        os.set_blocking(fd, True)


@dataclass(eq=False)
class _Call:
    """One ``submit``: its results, row by row, and the jobs still evaluating them."""

    ticket: int
    results: list
    jobs: int = 0   # its jobs not finished yet (the first, and reruns of lost rows)
    error: BaseException | None = None
    lost: tuple[int, str] | None = None   # (rows, why): lost twice with their workers


@dataclass(eq=False)
class _Job:
    """Rows of a call, sent to every worker, each row claimed by the first to come to it."""

    id: int
    call: _Call
    rows: np.ndarray      # the call's rows this job evaluates, in order
    batch: np.ndarray     # their genes
    attempts: int = 0     # times these rows were lost with a worker that may have claimed them
    slot: int = -1        # its counter while it is sent
    waiting: set = field(default_factory=set)   # the _Workers that have not answered it
    lost: str | None = None   # why a worker that had it went (None: none did)
    counted: bool = False     # whether that counts as an attempt (not an interrupted message)


@dataclass(eq=False)
class _Worker:
    """One worker process and the jobs sent to it and not answered yet, oldest first."""

    process: Any
    conn: Connection
    jobs: deque = field(default_factory=deque)
    since: float = 0.0   # time.monotonic() of its last answer, or of the job it is on being sent
    lost: bool = False   # killed, or not ready yet: replaced before it is sent a job


class PoolMapper:
    """``workers`` processes with one Evaluator each.  Each ``submit`` is one job, sent to
    every worker through its pipe; the workers take its rows one at a time from a counter in
    shared memory (one per job out; at least 16 jobs go out at once, more wait here), so they end a
    job together however the cores are shared, and each answers once per job with the rows
    it evaluated.  Against one batch per worker, where the master's work after a send
    delayed one worker by 1-3 ms and the other then waited for it, the two answers of a
    generation now come 0.2-0.25 ms apart (measured, paper GA, Case 1, 2 workers).

    A worker that dies (EOF, or its sentinel fires) or hangs (no answer, or a pipe that
    takes or gives nothing, for ``CHUNK_TIMEOUT``) is replaced; the answers it had sent in
    full are kept, and the rows it had claimed and not reported are evaluated again, as a
    job of their own: rows lost twice raise ``WorkerCrashed``.  As a worker answers a job
    only at its end, a lost worker's whole share of that job is evaluated again.
    No helper threads here (a ``ProcessPoolExecutor``'s manager and feeder threads take the
    GIL from the GA's master).  Not for use from several threads at once.
    """

    kind = "pool"
    batch_parts = 1    # the workers share a job out among themselves

    def __init__(self, scenario: Scenario, workers: int, start_method: str = START_METHOD) -> None:
        if workers < 1:
            raise ValueError(f"a process pool needs workers >= 1, got {workers}")
        self.workers = workers
        self.stream_parts = STREAM_PARTS_PER_WORKER * workers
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
        slots = max(16, 2 * self.stream_parts)   # jobs out at once; more wait here
        self._counters = self._context.RawArray("q", slots)
        self._lock = _SharedLock.create()
        self._free = list(range(slots - 1, -1, -1))
        self._queue: deque[_Job] = deque()   # jobs not sent yet
        self._sent: dict[int, _Job] = {}     # by id
        self._calls: dict[int, _Call] = {}   # by ticket, until collected
        self._done: dict[int, _Call] = {}
        self._tickets = itertools.count()
        self._ids = itertools.count()
        self._workers: list[_Worker] = []
        try:   # each worker is in _workers from its launch on, so close() stops it whatever happens
            for _ in range(workers):
                self._workers.append(self._launch())
            self._start(self._workers)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ workers

    def _launch(self) -> _Worker:
        parent, child = self._context.Pipe()
        process = self._context.Process(target=_pool_worker,
                                        args=(child, *self._initargs, self._counters, self._lock),
                                        name="sctm-cosim-worker", daemon=True)
        process.start()
        child.close()   # the worker holds the other end: its death reads as EOF here
        return _Worker(process, parent)

    def _start(self, workers: list[_Worker]) -> None:
        """Wait for each launched worker's "ready"; WorkerCrashed if one dies or fails first."""
        deadline = time.monotonic() + WORKER_START_TIMEOUT
        for worker in workers:
            ready = wait([worker.conn], timeout=max(0.0, deadline - time.monotonic()))
            try:
                msg = worker.conn.recv() if ready else None
            except (EOFError, OSError):
                msg = None
            if msg is not None and msg[0] == "ready":
                self.worker_packages[msg[1]] = msg[2]
                continue
            for w in workers:
                self._stop(w)
            if msg is not None and msg[0] == "raise":
                raise msg[1]   # the worker's Evaluator could not be built: the scenario's error
            what = f"died while starting (exit code {worker.process.exitcode})" if ready else \
                f"did not start within WORKER_START_TIMEOUT = {WORKER_START_TIMEOUT:g} s"
            raise WorkerCrashed(
                f"an evaluation worker process ({self._context.get_start_method()}) {what}; its error, "
                "if any, is printed above. A script that uses workers > 1 must guard its top-level code "
                "with `if __name__ == \"__main__\":`, and sctm_cosim (with its FMUs) must be importable "
                "in a fresh interpreter.")

    def _stop(self, worker: _Worker) -> None:
        """End a worker without waiting long on one that is dead or hung."""
        with contextlib.suppress(OSError, ValueError):
            if worker.process.is_alive() and not worker.jobs:
                worker.conn.send(None)
        with contextlib.suppress(OSError):
            worker.conn.close()
        worker.process.join(timeout=5.0 if not worker.jobs else 0.0)
        if worker.process.is_alive():
            worker.process.kill()
            worker.process.join(timeout=5.0)
        self.worker_packages.pop(worker.process.pid, None)

    def _lose(self, worker: _Worker, why: str, counted: bool = True, drain: bool = True) -> None:
        """A worker died, hung or was cut off in the middle of a message: kill it, take the
        answers it had sent in full (``drain``; not after a cut message, which leaves the pipe
        out of step), and put each job it still had down as answered, with ``why``.  Only the
        first can have rows it claimed and did not report (a worker takes its jobs in order):
        that one counts as an attempt at them if ``counted``."""
        worker.process.kill()   # dead already, or hung
        worker.lost = True
        if drain and worker.jobs:
            worker.process.join(timeout=5.0)   # dead, its end of the pipe closed: a cut answer reads as EOF
            with contextlib.suppress(EOFError, OSError, ValueError, pickle.UnpicklingError, _TimedOut):
                while worker.jobs and worker.conn.poll(0):
                    self._answer(worker, _recv_framed(worker.conn, time.monotonic() + 1.0))
        jobs, worker.jobs = worker.jobs, deque()
        for k, job in enumerate(jobs):
            job.waiting.discard(worker)
            job.lost = job.lost or why
            job.counted = job.counted or (counted and k == 0)
        for job in jobs:
            if not job.waiting:
                self._finish(job)

    def _replace(self, worker: _Worker, why: str, counted: bool = True, drain: bool = True) -> None:
        """Put a fresh worker in the place of one that died or hung (``_lose``)."""
        self._lose(worker, why, counted, drain)
        self._stop(worker)
        self.restarts += 1
        fresh = self._launch()
        worker.process, worker.conn, worker.jobs = fresh.process, fresh.conn, deque()
        self._start([worker])   # still `lost` if this is cut short: replaced again before use
        worker.lost = False

    def _gone(self, worker: _Worker) -> None:
        """Replace a worker found dead (or not ready) before it is sent a job."""
        busy = bool(worker.jobs)
        self._replace(worker, "died while evaluating" if busy else "died between two jobs", counted=busy)

    def pids(self) -> list[int]:
        """Process ids of the current workers (for tests and diagnostics)."""
        return [w.process.pid for w in self._workers]

    # ------------------------------------------------------------------ jobs

    def _dispatch(self) -> None:
        """Send waiting jobs to all workers, while there are free counters.  A worker holds a
        job once it has been sent all of it; a job that no worker holds goes back to the queue."""
        if self._queue:
            for worker in self._workers:
                if worker.lost or not worker.process.is_alive():
                    self._gone(worker)
        while self._queue and self._free:
            job, slot = self._queue[0], self._free[-1]
            data = pickle.dumps((job.id, slot, job.batch), protocol=pickle.HIGHEST_PROTOCOL)
            sending, trouble = None, None
            try:
                job.slot = slot
                self._free.pop()
                self._queue.popleft()
                self._sent[job.id] = job   # last: a job in _sent always has its counter
                self._counters[slot] = 0
                for worker in list(self._workers):
                    sending = worker
                    try:
                        _send_framed(worker.conn, data, time.monotonic() + CHUNK_TIMEOUT)
                    except _TimedOut:
                        sending, trouble = None, f"took no job for CHUNK_TIMEOUT = {CHUNK_TIMEOUT:g} s"
                        self._replace(worker, trouble, counted=bool(worker.jobs), drain=False)
                        continue
                    except OSError:   # dead: broken pipe
                        sending, trouble = None, "died as it was sent a job"
                        self._gone(worker)
                        continue
                    if not worker.jobs:
                        worker.since = time.monotonic()
                    worker.jobs.append(job)
                    job.waiting.add(worker)
                    sending = None
            except BaseException:
                if sending is not None:   # cut off in the middle of a message, or of holding the job
                    if sending.jobs and sending.jobs[-1] is job:
                        sending.jobs.pop()
                    job.waiting.discard(sending)
                    self._lose(sending, "was interrupted", counted=False, drain=False)
                raise
            finally:
                if not job.waiting and job.id in self._sent:
                    # no worker took it: its rows are evaluated again, first; a worker that died
                    # or was stuck as it was sent this job counts as an attempt at them
                    job.lost, job.counted = trouble, trouble is not None
                    self._finish(job)

    def _finish(self, job: _Job) -> None:
        """All workers sent ``job`` have answered (or are gone, or none took it): fill in its
        call, or rerun the rows that were lost with a worker."""
        self._sent.pop(job.id, None)
        self._free.append(job.slot)
        call = job.call
        call.jobs -= 1
        missing = [k for k, row in enumerate(job.rows) if call.results[row] is None]
        if call.error is None and call.lost is None and missing:
            why = job.lost or "did not answer"
            attempts = job.attempts + job.counted
            if attempts >= 2:
                call.lost = (len(missing), why)
            else:
                call.jobs += 1
                self._queue.appendleft(_Job(next(self._ids), call, job.rows[missing], job.batch[missing], attempts))
        if call.jobs == 0:
            self._done[call.ticket] = call

    def _answer(self, worker: _Worker, msg: tuple) -> None:
        job_id, rows, evaluations, error = msg
        job = worker.jobs.popleft()
        assert job.id == job_id, (job.id, job_id)   # a worker answers its jobs in order
        worker.since = time.monotonic()
        results, at = job.call.results, job.rows
        for row, evaluation in zip(rows, evaluations):
            results[at[row]] = evaluation
        if error is not None and job.call.error is None:
            job.call.error = error
        job.waiting.discard(worker)
        if not job.waiting:
            self._finish(job)

    def _service(self, timeout: float | None) -> None:
        """Take the answers that arrive within ``timeout`` seconds (None: until one does),
        replacing dead and hung workers, and send waiting jobs."""
        self._dispatch()
        busy = [w for w in self._workers if w.jobs]
        if not busy:
            return
        limit = max(0.0, min(w.since for w in busy) + CHUNK_TIMEOUT - time.monotonic())
        ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy],
                         timeout=limit if timeout is None else min(timeout, limit)))
        for worker in busy:
            if worker.conn in ready:
                try:
                    msg = _recv_framed(worker.conn, time.monotonic() + CHUNK_TIMEOUT)
                except (EOFError, OSError, ValueError, pickle.UnpicklingError):   # the rest of the pipe is out of step
                    self._replace(worker, "died while evaluating", drain=False)
                    continue
                except _TimedOut:
                    self._replace(worker, f"stopped in the middle of an answer for CHUNK_TIMEOUT = {CHUNK_TIMEOUT:g} s",
                                  drain=False)
                    continue
                except BaseException:
                    self._lose(worker, "was interrupted", counted=False, drain=False)
                    raise
                self._answer(worker, msg)
            elif worker.process.sentinel in ready:
                self._replace(worker, "died while evaluating")
            elif time.monotonic() - worker.since >= CHUNK_TIMEOUT and not _has_answer(worker.conn):
                self._replace(worker, f"took more than CHUNK_TIMEOUT = {CHUNK_TIMEOUT:g} s")
        self._dispatch()

    def _result(self, ticket: int) -> list[Evaluation]:
        if ticket not in self._calls:
            raise RuntimeError("this batch's results were collected already or its PoolMapper was "
                               "closed: call each submit's collect once, inside the mapper's `with`")
        while ticket not in self._done:
            if not self._queue and not any(w.jobs for w in self._workers):
                del self._calls[ticket]   # its job was dropped by an interrupt, between two steps of a send
                raise RuntimeError("this batch was lost to an interrupt while it was being sent: submit it again")
            self._service(None)
        call = self._done.pop(ticket)
        del self._calls[ticket]
        if call.error is not None:
            raise call.error
        if call.lost is not None:
            raise WorkerCrashed(
                f"evaluation worker processes failed twice on the same {call.lost[0]} candidate(s): the "
                f"second one {call.lost[1]} (a crash or a hang in the FMU, the out-of-memory killer, or a "
                "killed process). Run with workers=1 to see the error in this process.")
        return call.results

    def submit(self, genes_list: Sequence[Sequence[int]]) -> Callable[[], list[Evaluation]]:
        if not self._workers:
            raise RuntimeError("the PoolMapper is closed: submit inside its `with` block")
        batch = _as_batch(genes_list)
        call = _Call(next(self._tickets), [None] * len(batch))
        self._calls[call.ticket] = call
        if len(batch):
            call.jobs = 1
            self._queue.append(_Job(next(self._ids), call, np.arange(len(batch)), batch))
            self._dispatch()   # answers are taken when collected: no poll here
        else:
            self._done[call.ticket] = call
        return lambda: self._result(call.ticket)

    def __call__(self, genes_list: Sequence[Sequence[int]]) -> list[Evaluation]:
        return self.submit(genes_list)()

    def close(self) -> None:
        """Stop the workers.  Jobs still being evaluated get CLOSE_TIMEOUT seconds to end, so
        that their workers leave cleanly (removing their unpacked FMU); then they are killed."""
        self._queue.clear()
        deadline = time.monotonic() + CLOSE_TIMEOUT
        locked = self._lock.acquire(timeout=1.0)   # not if a stopped worker holds it: it is killed below
        try:   # no rows left to claim: each worker answers after the one it is on
            for job in self._sent.values():
                self._counters[job.slot] = 1 << 62
        finally:
            if locked:
                self._lock.release()
        with contextlib.suppress(Exception):
            while busy := [w for w in self._workers if w.jobs and w.process.is_alive()]:
                ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy],
                             timeout=max(0.0, deadline - time.monotonic()))
                if not ready:
                    break
                for worker in busy:
                    if worker.conn in ready or worker.process.sentinel in ready:
                        try:
                            _recv_framed(worker.conn, deadline)   # an answer no longer wanted
                            worker.jobs.popleft()
                        except (EOFError, OSError, ValueError, pickle.UnpicklingError, _TimedOut):
                            worker.jobs.clear()
        for worker in self._workers:
            self._stop(worker)
        self._workers = []
        self._calls.clear()
        self._done.clear()
        self._lock.close()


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


def _evaluate_pickled(evaluator: Evaluator, batch: np.ndarray) -> bytes:
    """The batch's evaluations as one pickled list: Dask then sends one bytes object instead
    of serialising the list's items one by one (measured: the client's event-loop thread
    spent 0.6-0.8 ms less a generation)."""
    return pickle.dumps([evaluator.evaluate(g) for g in batch], protocol=pickle.HIGHEST_PROTOCOL)


def _dask_eval(scenario: tuple[str, str], batch: np.ndarray) -> bytes:
    return _evaluate_pickled(_dask_evaluator(*scenario), batch)


class DaskEvaluatorActor:
    """A Dask actor: one Evaluator living on one worker.  Calling it goes from the client
    straight to that worker; a task goes through the scheduler both ways, which on a busy
    2-core machine cost a generation about a third more time than the process pool."""

    def __init__(self, toml_text: str, source: str) -> None:
        self._evaluator = Evaluator(_scenario_from_toml(toml_text, source))

    async def evaluate(self, batch: np.ndarray) -> bytes:
        """The batch's evaluations, pickled (``_evaluate_pickled``).  A coroutine, so that a
        small batch (a generation's share) runs in the worker's event loop, without the two hops to and from the actor's
        thread (measured: 0.7 ms less a round trip; in the paper GA within the noise, 0.84-0.89
        of the pool either way); a large one still goes to a thread, so that the worker's event
        loop is not held for long."""
        if len(batch) <= ACTOR_INLINE_ROWS:
            return _evaluate_pickled(self._evaluator, batch)
        import asyncio

        return await asyncio.get_running_loop().run_in_executor(None, _evaluate_pickled, self._evaluator, batch)


async def _one_loop_turn() -> None:
    import asyncio

    await asyncio.sleep(0)


class DaskMapper:
    """Evaluates on a Dask distributed cluster (a remote scheduler or a LocalCluster).

    On workers of one thread each (the LocalCluster started here; the usual layout for
    this CPU-bound work) candidates go to one ``DaskEvaluatorActor`` per worker: each
    ``submit`` in equal shares, one call per actor, straight from the client to the worker
    on the LocalCluster (relayed by the scheduler on a remote one, whose workers the client
    may not reach).  An actor does not survive its worker: a batch whose actor is lost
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
                # actor calls straight to the worker, not relayed by the scheduler (in this
                # process): measured, 0.8 ms less of this process's CPU a generation
                self.client = Client(self._cluster, direct_to_workers=True)
        self._spec = (scenario.to_toml(), scenario.source)
        # for the tasks: the scenario goes to the workers once, tasks refer to it by its future
        self._scenario = self.client.scatter(self._spec, broadcast=True)
        self._actor_futures: list[Any] = []
        self._actors: list[Any] = []
        self._stale = False
        self._pending = 0   # actor calls started and not yet collected
        self._layout: dict[str, int] = {}
        self._calls = 0
        self.rebuilds = 0
        self._build_actors()

    @property
    def batch_parts(self) -> int:
        """With actors one: ``submit`` shares a batch out among them; with tasks two per worker
        thread, to overlap their round trips."""
        return 1 if self._actors else 2 * self.workers

    @property
    def stream_parts(self) -> int:
        return 2 if self._actors else 2 * self.workers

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

    def _start(self, k: int, batch: np.ndarray) -> Callable[[], list[Evaluation]]:
        fut = None
        try:
            fut = self._actors[k].evaluate(batch)
        except Exception:   # noqa: BLE001 - the actor is unusable: evaluate as a task
            self._stale = True
        if fut is None:
            return self._start_task(batch)
        self._pending += 1
        done = False

        def collect() -> list[Evaluation]:
            nonlocal done
            try:
                payload = fut.result(timeout=CHUNK_TIMEOUT)
            except Exception:   # noqa: BLE001 - lost worker, closed comm, timeout: as a task
                self._stale = True   # rebuild the actors at the next call
                return self._start_task(batch)()
            finally:
                if not done:
                    done = True
                    self._pending -= 1
            return pickle.loads(payload)
        return collect

    def _start_task(self, batch: np.ndarray) -> Callable[[], list[Evaluation]]:
        task = self.client.submit(_dask_eval, self._scenario, batch, pure=False, retries=2)

        def collect() -> list[Evaluation]:
            try:
                return pickle.loads(self.client.gather(task))
            finally:
                task.release()
        return collect

    def __call__(self, genes_list: Sequence[Sequence[int]]) -> list[Evaluation]:
        batch = _as_batch(genes_list)
        self._check_actors()
        if self._actors:
            return self._share(batch)()
        collects = [self._start_task(batch[s]) for s in _chunks(len(batch), self.batch_parts)]
        return [e for collect in collects for e in collect()]

    def submit(self, genes_list: Sequence[Sequence[int]]) -> Callable[[], list[Evaluation]]:
        """Start evaluating: with actors, in equal shares, one call each; else as one task."""
        self._check_actors()
        batch = _as_batch(genes_list)
        return self._share(batch) if self._actors else self._start_task(batch)

    def _share(self, batch: np.ndarray) -> Callable[[], list[Evaluation]]:
        """Send the batch to the actors in equal shares, one call each."""
        pending = self._pending
        collects = [self._start(k, batch[rows]) for k, rows in enumerate(_chunks(len(batch), len(self._actors)))]
        # Wait for one turn of the client's event loop, which sends the calls: the caller's
        # next Python work (the GA's bookkeeping) would otherwise hold the core and delay them
        # (measured, paper GA: 0.85 -> 0.87 of the pool in two runs of 8 rounds, within their spread)
        try:
            if not self.client.asynchronous:
                self.client.sync(_one_loop_turn, callback_timeout=1.0)
        except Exception:   # noqa: BLE001 - a closed loop, a timeout: the calls go out anyway
            pass
        except BaseException:
            self._pending = pending   # these calls are never collected
            raise
        return lambda: [e for collect in collects for e in collect()]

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
