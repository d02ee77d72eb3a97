"""Process pool on multiprocessing pipes, no helper thread in the master: a submit's chunks go from
the caller's thread into one pipe that idle workers read in turn; each answers on its own pipe.
Hand-written: a ProcessPoolExecutor (its threads wait for the GIL while the GA's master works) was
0.87-0.93 of the old pool on the paper GA with 2 workers, this 0.93-1.06 (docs/BENCHMARKS.md).  A death
or hang rebuilds the pool and sends the chunks out again, once; lost twice -> WorkerCrashed.  The
workers' side is pool_worker.py."""

import contextlib
import fcntl
import functools
import itertools
import logging
import multiprocessing
import os
import pickle
import shutil
import signal
import tempfile
import threading
import time
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import TYPE_CHECKING, Any, Callable, cast

import numpy as np

from ..evaluation import Evaluation
from ..scenario import Scenario
from .pool_worker import IGNORED_SIGNALS, run_worker
from .base import GenesBatch, WorkerCrashed, as_batch, guided_edges, \
    scenario_spec

if TYPE_CHECKING:
    from multiprocessing.context import ForkContext, ForkServerContext, SpawnContext

log = logging.getLogger(__name__)

START_METHOD = "forkserver"   # no fork of a parent with threads or loaded FMUs; cheaper than spawn
STREAM_PARTS_PER_WORKER = 4   # parts per worker of a batch made progressively (the "sctm" profile)
CHUNK_TIMEOUT = float(os.environ.get("SCTM_COSIM_CHUNK_TIMEOUT", "600"))   # s without an answer: hung
CLOSE_TIMEOUT = 5.0   # seconds for the workers to end their chunk and leave cleanly, on close
REBUILD_GRACE = 1.0   # the same, when the pool is rebuilt
WORKER_START_TIMEOUT = 60.0   # seconds for a worker to start and build its Evaluator


def _start_forkserver_deaf_to_stop_signals() -> None:
    """Start the forkserver with SIGTERM and SIGHUP ignored (the disposition survives its exec, and
    its workers inherit it).  A terminal or service manager signals the whole process group: the
    master then stops the run and closes the pool, while the forkserver, killed, would look like
    every worker's death (its pipe carries their exit status) and the pool could not be restarted.
    A stop signal in the few milliseconds of the start is lost (the master ignores it too)."""
    from multiprocessing import forkserver

    if threading.current_thread() is not threading.main_thread():
        forkserver.ensure_running()
        return
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in IGNORED_SIGNALS if sig != signal.SIGINT}
    try:
        forkserver.ensure_running()
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _pipe_capacity(conn: Connection) -> int:
    """Grow a pipe to 1 MiB where Linux allows it; its size in bytes."""
    with contextlib.suppress(OSError):
        fcntl.fcntl(conn.fileno(), 1031, 1 << 20)   # F_SETPIPE_SZ
        return fcntl.fcntl(conn.fileno(), 1032)     # F_GETPIPE_SZ
    return 16384


@dataclass(eq=False)
class _Call:   # one submit
    results: list[Evaluation | None]   # filled in by the chunks' answers
    left: int = 0
    error: BaseException | None = None
    lost: str | None = None   # why lost_rows of its candidates were lost twice
    lost_rows: int = 0
    over: bool = False        # collected, or dropped by an interrupted submit


@dataclass(eq=False)
class _Chunk:
    call: _Call
    lo: int
    batch: np.ndarray
    attempts: int = 0   # times out with workers that died or hung
    size: int = 0       # bytes of its message while out


class PoolMapper:
    """``workers`` processes with one Evaluator each (module docstring); not thread-safe."""

    kind = "pool"
    batch_parts = 1   # submit splits a batch itself

    def __init__(self, scenario: Scenario, workers: int, start_method: str = START_METHOD,
                 energy: bool = False, prefix_reuse: bool = True) -> None:
        if workers < 1:
            raise ValueError(f"a process pool needs workers >= 1, got {workers}")
        self.workers = workers
        self.stream_parts = STREAM_PARTS_PER_WORKER * workers
        self.spec = scenario_spec(scenario, energy, prefix_reuse)
        # the workers unpack their FMUs under this folder, which the master removes: a worker
        # killed outright (SIGKILL, the OOM killer) cannot remove its own
        self._scratch = tempfile.mkdtemp(prefix="sctm_pool_")
        # a POSIX start method's context (fork, spawn or forkserver): typeshed's get_context(str)
        # gives BaseContext, which does not declare Process
        self._context = cast("ForkContext | ForkServerContext | SpawnContext",
                             multiprocessing.get_context(start_method))
        if start_method == "forkserver":
            # not __main__ (the default): up to Python 3.12 the server imports it with the working
            # directory first on sys.path, so a checkout's sctm_cosim would shadow the parent's
            self._context.set_forkserver_preload(["numpy", "fmpy"])
            _start_forkserver_deaf_to_stop_signals()
        self.restarts = 0
        self.worker_packages: dict[int, str] = {}   # pid -> the sctm_cosim each worker runs
        self._keys = itertools.count()
        self._out: dict[int, _Chunk] = {}       # sent, not answered, by key
        self._backlog: deque[_Chunk] = deque()  # not sent (the task pipe would be full); _inflight: bytes out
        self._inflight, self._dirty = 0, False  # dirty: a message to or from a worker was cut short
        self._procs: list[tuple[Any, Connection]] = []
        try:
            self._start()
        except BaseException:   # no mapper to close: remove the scratch folder here
            shutil.rmtree(self._scratch, ignore_errors=True)
            raise

    def _start(self) -> None:
        """Start the workers and wait until each has built its Evaluator."""
        reader, self._tasks = self._context.Pipe(duplex=False)
        self._capacity = _pipe_capacity(self._tasks)
        lock = self._context.Lock()
        try:
            for _ in range(self.workers):
                answers, child = self._context.Pipe(duplex=False)
                p = self._context.Process(target=run_worker, args=(reader, lock, child, self.spec, self._scratch),
                                          name="sctm-cosim-worker", daemon=True)
                try:
                    p.start()
                except (EOFError, OSError) as exc:   # the forkserver was killed, or no process can start
                    raise WorkerCrashed(f"cannot start a pool worker ({type(exc).__name__}: {exc}): the process "
                                        "that starts them is gone or the system refuses new processes") from None
                self._procs.append((p, answers))
                child.close()   # the worker holds the other end: its death reads as EOF here
            reader.close()
            self._await_ready()
        except BaseException:
            self._shut(0.0)
            raise

    def _await_ready(self) -> None:
        deadline = time.monotonic() + WORKER_START_TIMEOUT
        self.worker_packages = {}
        for p, conn in self._procs:
            ready = wait([conn], timeout=max(0.0, deadline - time.monotonic()))
            msg = None
            with contextlib.suppress(EOFError, OSError):
                msg = conn.recv() if ready else None
            if msg is not None and msg[0] == "ready":
                self.worker_packages[msg[1]] = msg[2]
                continue
            if msg is not None and msg[0] == "raise":
                raise msg[1]   # the worker's Evaluator could not be built: the scenario's error
            raise WorkerCrashed(self._start_failure(p, bool(ready)))

    def _start_failure(self, p: Any, answered: bool) -> str:
        """Why a worker did not start, saying only what is known: killed from outside (a
        signal), exited on an error of its own (then the script or the install is the likely
        cause), or silent past WORKER_START_TIMEOUT."""
        p.join(1.0)
        code = p.exitcode
        head = f"an evaluation worker process ({self._context.get_start_method()})"
        if code is not None and code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            return (f"{head} was killed by {name} while starting: something outside this process stopped "
                    "it (a kill, the out-of-memory killer); nothing says the script is at fault. Start the run "
                    "again (or resume it).")
        what = f"exited with status {code} while starting" if answered or code is not None else \
            f"did not start within WORKER_START_TIMEOUT = {WORKER_START_TIMEOUT:g} s"
        return (f"{head} {what}; its error, if any, is printed above. A script that uses workers > 1 must "
                "guard its top-level code with `if __name__ == \"__main__\":`, and sctm_cosim (with its FMUs) "
                "must be importable in a fresh interpreter.")

    def _shut(self, timeout: float) -> None:
        """Close the pipes (each worker leaves after the chunk it is on) and stop the workers."""
        procs, self._procs = self._procs, []
        for conn in [self._tasks] + [c for _, c in procs]:
            conn.close()
        deadline = time.monotonic() + timeout
        for p, _ in procs:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(5.0)
        for p, _ in procs:   # each stopped worker's folder: empty if it left cleanly, else what it left
            shutil.rmtree(os.path.join(self._scratch, str(p.pid)), ignore_errors=True)

    def processes(self) -> list[Any]:   # the current workers' multiprocessing.Process objects
        return [p for p, _ in self._procs]

    def pids(self) -> list[int]:
        return [p.pid for p in self.processes()]

    def _check_open(self) -> None:
        if not self._procs:
            raise RuntimeError("the PoolMapper is closed (or could not restart its workers): use it in its `with`")
        if self._dirty:
            self._rebuild("was interrupted", counted=False)
        elif wait([p.sentinel for p, _ in self._procs], timeout=0):
            self._rebuild("died")

    def _rebuild(self, why: str, counted: bool = True) -> None:
        """Replace all workers; the chunks out go first in line again (a chunk lost twice loses its call)."""
        out, self._out, self._inflight, self._dirty = list(self._out.values()), {}, 0, False
        log.warning("a pool worker %s: restarting the %d workers and sending their %d chunks again", why,
                    self.workers, len(out))
        self._shut(REBUILD_GRACE)
        self.restarts += 1
        again = []
        for chunk in out:
            chunk.attempts += counted
            if chunk.attempts >= 2:
                chunk.call.lost = chunk.call.lost or why
                chunk.call.lost_rows += len(chunk.batch)
            elif not chunk.call.over and chunk.call.lost is None:
                again.append(chunk)
        self._backlog.extendleft(reversed(again))
        self._start()

    def write(self, data: bytes) -> None:   # every write to the task pipe (a seam for fault injection)
        self._tasks.send_bytes(data)

    def _flush(self) -> None:
        """Send waiting chunks while the task pipe has room for them (so sending never blocks)."""
        while self._backlog:
            chunk = self._backlog[0]
            key = next(self._keys)
            data = pickle.dumps((key, chunk.batch), protocol=pickle.HIGHEST_PROTOCOL)
            if self._out and self._inflight + len(data) > self._capacity:
                return
            try:
                self.write(data)
            except OSError:   # broken pipe: every worker is gone
                self._rebuild("died")
                continue
            except BaseException:
                self._dirty = True   # perhaps half a message in the pipe
                raise
            self._backlog.popleft()
            chunk.size = len(data)
            self._inflight += chunk.size
            self._out[key] = chunk

    def _pump(self) -> None:
        """Take the answers that come; rebuild the pool if a worker died or none came in CHUNK_TIMEOUT."""
        self._flush()
        ready = wait([c for _, c in self._procs] + [p.sentinel for p, _ in self._procs], timeout=CHUNK_TIMEOUT)
        if not ready:
            return self._rebuild(f"took more than CHUNK_TIMEOUT = {CHUNK_TIMEOUT:g} s")
        for p, conn in self._procs:
            if conn in ready:   # a dead worker's last answers are still in its pipe, before the EOF
                try:
                    while conn.poll():
                        for key, evaluations, error in conn.recv():
                            chunk = self._out.pop(key)
                            self._inflight -= chunk.size
                            chunk.call.left -= 1
                            chunk.call.error = chunk.call.error or error
                            if error is None:
                                chunk.call.results[chunk.lo:chunk.lo + len(evaluations)] = evaluations
                except (EOFError, OSError, pickle.UnpicklingError):
                    return self._rebuild("died")
                except BaseException:
                    self._dirty = True
                    raise
        if any(p.sentinel in ready for p, _ in self._procs):
            return self._rebuild("died")
        self._flush()

    def _collect(self, call: _Call) -> list[Evaluation]:
        if call.over:
            raise RuntimeError("this batch's results were collected already: call each submit's collect once")
        self._check_open()
        while call.left and call.lost is None:
            self._pump()
        call.over = True
        if call.lost is not None:
            raise WorkerCrashed(f"evaluation worker processes failed twice on the same {call.lost_rows} candidate(s): "
                                f"they {call.lost} (a crash or a hang in the FMU, the out-of-memory killer, or a "
                                "killed process). Run with workers=1 to see the error in this process.")
        if call.error is not None:
            raise call.error
        return cast("list[Evaluation]", call.results)   # left is 0: every row answered

    def submit(self, genes_list: GenesBatch) -> Callable[[], list[Evaluation]]:
        self._check_open()
        batch = as_batch(genes_list)
        n = len(batch)
        call = _Call([None] * n)
        most = max(1, self._capacity // (8 * max(1, batch.nbytes // max(n, 1))))   # rows that fit the pipe
        for lo, hi in guided_edges(n, self.workers, most):
            self._backlog.append(_Chunk(call, lo, batch[lo:hi]))
            call.left += 1
        try:
            self._flush()
        except BaseException:
            call.over = True   # dropped: its chunks are not sent, its answers not wanted
            self._backlog = deque(c for c in self._backlog if c.call is not call)
            raise
        return functools.partial(self._collect, call)

    def __call__(self, genes_list: GenesBatch) -> list[Evaluation]:
        return self.submit(genes_list)()

    def close(self) -> None:
        """Stop the workers: each may end its chunk and leave cleanly (removing its unpacked FMU)."""
        self._backlog.clear()
        self._out.clear()
        if self._procs:
            self._shut(CLOSE_TIMEOUT)
        shutil.rmtree(self._scratch, ignore_errors=True)
