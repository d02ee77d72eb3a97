"""Process pool: a ``concurrent.futures.ProcessPoolExecutor`` whose workers keep one Evaluator
each; a submit is split into chunks that the workers take as they come free, so they end a batch
together, and a pool whose worker died or hung is rebuilt and its lost chunks sent again, once."""

from __future__ import annotations

import functools
import multiprocessing
import multiprocessing.util
import os
import signal
import threading
import time
import weakref
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..evaluation import Evaluation
from ..scenario import Scenario
from .base import ScenarioSpec, WorkerCrashed, as_batch, cached_evaluator, chunk_edges, close_cached_evaluators, \
    scenario_spec

START_METHOD = "forkserver"
"""Start method of the workers: no fork of a parent that holds threads (Dask, the executor's
own) or loaded FMUs, and cheaper than "spawn" (the server forks each worker with numpy and fmpy
imported)."""
CHUNKS_PER_WORKER = 2
"""Chunks per worker a submit is split into (at least MIN_CHUNK_ROWS candidates each)."""
MIN_CHUNK_ROWS = 4
STREAM_PARTS_PER_WORKER = 4
"""Parts per worker of a batch made progressively (the "sctm" profile's children)."""
CHUNK_TIMEOUT = float(os.environ.get("SCTM_COSIM_CHUNK_TIMEOUT", "600"))
"""Seconds a collect waits for one chunk before its worker is taken for hung and the pool rebuilt."""
CLOSE_TIMEOUT = 5.0
"""Seconds ``close`` gives the workers to end the chunks they are on and leave cleanly."""
WORKER_START_TIMEOUT = 60.0
"""Seconds a pool's workers may take to start and build their Evaluators."""

PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
"""The sctm_cosim directory this module belongs to (what a worker reports it runs)."""

_WORKER: dict[str, Any] = {}   # in a worker: its scenario and its pool's start barrier


# --------------------------------------------------------------------------- in the workers


def _init_worker(spec: ScenarioSpec, barrier: Any) -> None:
    """Executor initializer: Ctrl-C is the GA's to handle; the Evaluator is closed (its unpacked
    FMU removed) when the worker leaves, also when the executor terminates it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _leave)
    _WORKER.update(spec=spec, barrier=barrier)
    multiprocessing.util.Finalize(None, close_cached_evaluators, exitpriority=0)


def _leave(signum: int, frame: Any) -> None:
    close_cached_evaluators()
    os._exit(128 + signum)


def _hello() -> tuple[int, str]:
    """Start-up probe: build the Evaluator (a bad scenario raises here), then wait for the other
    workers, so that each worker takes exactly one probe; returns (pid, package directory)."""
    barrier = _WORKER["barrier"]
    try:
        cached_evaluator(_WORKER["spec"])
    except BaseException:
        barrier.abort()
        raise
    barrier.wait(WORKER_START_TIMEOUT)
    return os.getpid(), PACKAGE_DIR


def _evaluate_chunk(batch: np.ndarray) -> list[Evaluation]:
    evaluator = cached_evaluator(_WORKER["spec"])
    return [evaluator.evaluate(g) for g in batch]


# --------------------------------------------------------------------------- in the master


def _stop(executor: ProcessPoolExecutor, timeout: float) -> None:
    """Shut ``executor`` down: its workers get ``timeout`` seconds to end their chunks and leave,
    then are killed (a hung or stopped one would keep shutdown(wait=True) waiting for ever)."""
    processes = list((executor._processes or {}).values())   # noqa: SLF001 - there is no public way
    executor.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + timeout
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))
    for p in processes:
        if p.is_alive():
            p.kill()
            p.join(5.0)


def _ok(future: Future | None) -> bool:
    return future is not None and future.done() and not future.cancelled() and future.exception() is None


def _sent_and_lost(future: Future | None) -> bool:
    """Whether a chunk not done was with the workers when they broke (an attempt at it)."""
    if future is None or future.cancelled():
        return False
    return future.running() or (future.done() and isinstance(future.exception(), BrokenProcessPool))


@dataclass(eq=False)
class _Chunk:
    lo: int
    hi: int
    future: Future | None = None
    attempts: int = 0   # times lost with workers that died or hung


@dataclass(eq=False)
class _Call:
    """One ``submit``: its candidates and chunks."""

    batch: np.ndarray
    chunks: list[_Chunk] = field(default_factory=list)
    collected: bool = False
    lost: str | None = None   # why its candidates were lost twice


class PoolMapper:
    """``workers`` processes of a ProcessPoolExecutor, one Evaluator each (module docstring).

    A worker that dies breaks the executor (``BrokenProcessPool``); one that hangs is found when a
    chunk takes more than ``CHUNK_TIMEOUT``, and killed.  Either way the pool is rebuilt and every
    chunk that was out is sent again; a chunk lost twice raises ``WorkerCrashed``.  Not for use
    from several threads at once.
    """

    kind = "pool"
    batch_parts = 1   # submit splits a batch itself

    def __init__(self, scenario: Scenario, workers: int, start_method: str = START_METHOD) -> None:
        if workers < 1:
            raise ValueError(f"a process pool needs workers >= 1, got {workers}")
        self.workers = workers
        self.stream_parts = STREAM_PARTS_PER_WORKER * workers
        self._spec = scenario_spec(scenario)
        self._context = multiprocessing.get_context(start_method)
        if start_method == "forkserver":
            # Not sctm_cosim nor __main__ (the default): up to Python 3.12 the server imports its
            # preloads with the parent's working directory first on sys.path, so in a checkout the
            # workers would get the source tree's sctm_cosim while the parent uses the installed
            # one.  Workers import sctm_cosim once they have the parent's sys.path.
            self._context.set_forkserver_preload(["numpy", "fmpy"])
        self.restarts = 0
        self.worker_packages: dict[int, str] = {}
        """pid -> the sctm_cosim directory each worker runs (the parent's, see above)."""
        self._calls: weakref.WeakSet[_Call] = weakref.WeakSet()   # submitted, collectable
        self._executor: ProcessPoolExecutor | None = self._start_executor()

    def _start_executor(self) -> ProcessPoolExecutor:
        """A new executor with all its workers started and their Evaluators built."""
        n = self.workers
        executor = ProcessPoolExecutor(n, mp_context=self._context, initializer=_init_worker,
                                       initargs=(self._spec, self._context.Barrier(n)))
        try:
            hellos = [executor.submit(_hello) for _ in range(n)]
            done, waiting = wait_futures(hellos, timeout=WORKER_START_TIMEOUT + 5.0)
            errors = [f.exception() for f in done if f.exception() is not None]
            if not errors and not waiting:
                self.worker_packages = dict(f.result() for f in hellos)
                return executor
        except BaseException:
            _stop(executor, 0.0)
            raise
        _stop(executor, 0.0)
        for error in errors:   # the scenario's own error, from building an Evaluator
            if not isinstance(error, (BrokenProcessPool, threading.BrokenBarrierError)):
                raise error
        what = "died while starting" if errors else \
            f"did not start within WORKER_START_TIMEOUT = {WORKER_START_TIMEOUT:g} s"
        raise WorkerCrashed(
            f"an evaluation worker process ({self._context.get_start_method()}) {what}; its error, if any, "
            "is printed above. A script that uses workers > 1 must guard its top-level code with "
            "`if __name__ == \"__main__\":`, and sctm_cosim (with its FMUs) must be importable in a "
            "fresh interpreter.")

    def pids(self) -> list[int]:
        """Process ids of the current workers (for tests and diagnostics)."""
        return list(self.worker_packages)

    def _executor_or_raise(self) -> ProcessPoolExecutor:
        if self._executor is None:
            raise RuntimeError("the PoolMapper is closed (or could not restart its workers): "
                               "submit and collect inside its `with` block")
        return self._executor

    def _send(self, call: _Call, chunk: _Chunk, rebuild: bool = True) -> None:
        """Give ``chunk`` to the workers.  A pool found broken before the chunk went out is
        rebuilt, which sends it (``rebuild``), or the chunk gets a failed future: lost once."""
        try:
            chunk.future = self._executor_or_raise().submit(_evaluate_chunk, call.batch[chunk.lo:chunk.hi])
        except BrokenProcessPool as exc:
            if rebuild:
                self._rebuild("died")
            else:
                chunk.future = Future()
                chunk.future.set_exception(exc)

    def _rebuild(self, why: str, hung: _Chunk | None = None) -> None:
        """Replace a broken (or hung: ``hung`` timed out) executor and send again every chunk that
        was out; a chunk lost a second time loses its call (``WorkerCrashed`` at its collect)."""
        outstanding = [(call, chunk) for call in list(self._calls) if call.lost is None
                       for chunk in call.chunks if not _ok(chunk.future)]
        lost = {id(chunk) for call, chunk in outstanding if chunk is hung or _sent_and_lost(chunk.future)}
        old, self._executor = self._executor_or_raise(), None
        _stop(old, 0.0)
        self.restarts += 1
        self._executor = self._start_executor()
        for call, chunk in outstanding:
            chunk.attempts += id(chunk) in lost
            if chunk.attempts >= 2:
                call.lost = call.lost or why
            elif call.lost is None:
                chunk.future = None
                self._send(call, chunk, rebuild=False)

    def _chunk_result(self, call: _Call, chunk: _Chunk) -> list[Evaluation]:
        while call.lost is None:
            future = chunk.future
            try:
                return future.result(timeout=CHUNK_TIMEOUT)   # type: ignore[union-attr]
            except BrokenProcessPool:
                if future is chunk.future:   # not sent again yet (by a rebuild for another chunk)
                    self._rebuild("died")
            except TimeoutError:
                if future is chunk.future:
                    self._rebuild(f"took more than CHUNK_TIMEOUT = {CHUNK_TIMEOUT:g} s", hung=chunk)
            except CancelledError:   # by a rebuild's shutdown: sent again
                if future is chunk.future:
                    self._rebuild("died")
        n = sum(c.hi - c.lo for c in call.chunks if c.attempts >= 2)
        raise WorkerCrashed(
            f"evaluation worker processes failed twice on the same {n} candidate(s): they {call.lost} "
            "(a crash or a hang in the FMU, the out-of-memory killer, or a killed process). "
            "Run with workers=1 to see the error in this process.")

    def _collect(self, call: _Call) -> list[Evaluation]:
        if call.collected:
            raise RuntimeError("this batch's results were collected already: call each submit's collect once")
        self._executor_or_raise()
        results: list[Evaluation] = []
        try:
            for chunk in call.chunks:
                results.extend(self._chunk_result(call, chunk))
        except Exception:   # an evaluation's error or WorkerCrashed: the call is over
            call.collected = True
            self._calls.discard(call)
            raise
        call.collected = True
        self._calls.discard(call)
        return results

    def submit(self, genes_list: Sequence[Sequence[int]]) -> Callable[[], list[Evaluation]]:
        self._executor_or_raise()
        call = _Call(as_batch(genes_list))
        n = len(call.batch)
        parts = min(CHUNKS_PER_WORKER * self.workers, max(1, n // MIN_CHUNK_ROWS))
        self._calls.add(call)
        try:
            for lo, hi in chunk_edges(n, parts) if n else []:
                chunk = _Chunk(lo, hi)
                call.chunks.append(chunk)
                self._send(call, chunk)
        except BaseException:   # an interrupt, or workers that cannot restart: no half-sent call
            self._calls.discard(call)
            for chunk in call.chunks:
                if chunk.future is not None:
                    chunk.future.cancel()
            raise
        return functools.partial(self._collect, call)

    def __call__(self, genes_list: Sequence[Sequence[int]]) -> list[Evaluation]:
        return self.submit(genes_list)()

    def close(self) -> None:
        """Stop the workers: chunks being evaluated get CLOSE_TIMEOUT seconds to end, so that their
        workers leave cleanly (removing their unpacked FMU); then they are killed."""
        executor, self._executor = self._executor, None
        self._calls.clear()
        if executor is not None:
            _stop(executor, CLOSE_TIMEOUT)
