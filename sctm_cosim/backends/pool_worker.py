"""The process pool's worker (the master is pool.py): one Evaluator, chunks from the shared task
pipe, answers on its own pipe, gathered so that a generation costs the master one message a worker."""

import contextlib
import os
import pickle
import signal
import tempfile
import time
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from ..evaluation import Evaluation, Evaluator
from .base import ScenarioSpec, cached_evaluator, close_cached_evaluators

IGNORED_SIGNALS = (signal.SIGINT, signal.SIGTERM) + ((signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ())
ANSWER_EVERY = 1.0   # a worker with chunks still waiting answers at least this often (s)
PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))   # the sctm_cosim a worker runs


def _picklable(exc: BaseException) -> BaseException:
    with contextlib.suppress(Exception):
        pickle.loads(pickle.dumps(exc))
        return exc
    return RuntimeError(f"{type(exc).__name__}: {exc}")


def evaluate_chunk(evaluator: Evaluator, batch: np.ndarray) -> list[Evaluation]:
    return [evaluator.evaluate(g) for g in batch]


def run_worker(tasks: Connection, lock: Any, answers: Connection, spec: ScenarioSpec, scratch: str | None = None) -> None:
    """Build the Evaluator, say ("ready", pid, package), then evaluate the chunks ``(key, batch)`` of
    the shared pipe and answer a list of ``(key, evaluations, error)`` whenever none is waiting
    (one message a generation, not one a chunk), until the pipes close.  Ctrl-C, SIGTERM and
    SIGHUP are the GA's: a terminal or service manager signals the whole process group, and the
    master finishes or abandons the generation, then closes the pipes, and each worker removes
    its unpacked FMU on the way out (killed at once, it could not)."""
    for sig in IGNORED_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    if scratch is not None:   # the master's folder for this worker's temporary files (its unpacked FMU)
        tempfile.tempdir = os.path.join(scratch, str(os.getpid()))
        os.makedirs(tempfile.tempdir, exist_ok=True)
    try:
        try:
            evaluator = cached_evaluator(spec)
        except BaseException as exc:   # noqa: BLE001 - the master raises it
            answers.send(("raise", _picklable(exc)))
            return
        answers.send(("ready", os.getpid(), PACKAGE_DIR))
        # answers sent together once no chunk waits (or after ANSWER_EVERY s)
        held: list[tuple[Any, list[Evaluation] | None, BaseException | None]] = []
        due = 0.0
        while True:
            if held and not lock.acquire(block=False):   # another worker waits on the pipe: answer now
                data = None
            else:
                if not held:
                    lock.acquire()
                try:
                    data = tasks.recv_bytes() if not held or (tasks.poll() and time.monotonic() < due) else None
                finally:
                    lock.release()
            if data is None:
                answers.send(held)
                held = []
                continue
            key, batch = pickle.loads(data)
            due = due if held else time.monotonic() + ANSWER_EVERY
            try:
                held.append((key, evaluate_chunk(evaluator, batch), None))
            except Exception as exc:   # noqa: BLE001 - e.g. invalid genes: the caller's error
                held.append((key, None, _picklable(exc)))
    except (EOFError, OSError):   # the master closed the pipes, or is gone
        return
    finally:
        close_cached_evaluators()   # removes the unpacked FMU
