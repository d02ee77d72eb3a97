"""The evaluation back-ends (serial, process pool, Dask): order, identical results, recovery
from killed, hung and interrupted workers, and clear errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sctm_cosim.ga import GAResult
from sctm_cosim.backends import PoolMapper, WorkerCrashed, chunk_edges, make_mapper
from sctm_cosim.backends import pool as pool_module
from sctm_cosim.backends import pool_worker
from sctm_cosim.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
from ga_helpers import same_result  # noqa: E402
from ga_helpers import run_paper as run_ga  # noqa: E402


# --------------------------------------------------------------------------- back-ends


def test_pool_and_dask_give_identical_results(small: Scenario, reference: GAResult):
    same_result(run_ga(small, seed=7, workers=2), reference)
    same_result(run_ga(small, seed=7, dask_local_workers=2), reference)


def _candidates(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(1, 4, 100).astype(np.int8) for _ in range(n)]


def test_mappers_preserve_order(small: Scenario):
    genes = _candidates(40)
    with make_mapper(small) as serial:
        expected = serial(genes)
    with make_mapper(small, workers=2) as pool:
        assert pool.kind == "pool"
        assert pool(genes) == expected
        assert pool(genes[:3]) == expected[:3]
        assert pool([]) == []
    assert len({e.total for e in expected}) > 30  # the candidates really differ


def test_pool_recovers_from_a_killed_worker(small: Scenario):
    genes = _candidates(600, seed=1)
    with make_mapper(small) as serial:
        expected = serial(genes)
    with make_mapper(small, workers=2) as pool:
        assert isinstance(pool, PoolMapper)
        # killed between calls
        os.kill(pool.pids()[0], signal.SIGKILL)
        time.sleep(0.2)
        assert pool(genes[:50]) == expected[:50]
        assert pool.restarts == 1
        # killed in the middle of a call (long enough that the kill lands inside it)
        victim = pool.pids()[1]
        timer = threading.Timer(0.05, os.kill, (victim, signal.SIGKILL))
        timer.start()
        assert pool(genes * 20) == expected * 20
        timer.join()
        assert pool.restarts == 2


def test_pool_chunks_shrink_to_a_small_tail_and_cover_the_batch():
    """The pool hands a batch out in chunks of 1/(2 workers) of what is left (guided
    self-scheduling): contiguous, in order, never growing, at most ``most`` rows, down to
    MIN_CHUNK_ROWS, so two workers end within a small chunk of each other."""
    from sctm_cosim.backends.base import MIN_CHUNK_ROWS, guided_edges

    assert guided_edges(0, 2, 100) == []
    for n in (1, 2, 3, 11, 90, 91, 720, 1000):
        for workers in (1, 2, 3, 8):
            for most in (1, 5, 10**6):
                edges = guided_edges(n, workers, most)
                assert edges[0][0] == 0 and edges[-1][1] == n
                assert all(a[1] == b[0] for a, b in zip(edges, edges[1:]))
                sizes = [hi - lo for lo, hi in edges]
                assert all(0 < s <= max(most, 1) for s in sizes)
                assert all(a >= b for a, b in zip(sizes, sizes[1:-1]))   # the last may be a remainder
                assert sizes[-1] <= max(MIN_CHUNK_ROWS, -(-n // (2 * workers)))
    sizes = [hi - lo for lo, hi in guided_edges(90, 2, 10**6)]   # a paper generation on 2 workers
    assert sizes[0] == 23 and sizes[-1] <= MIN_CHUNK_ROWS and len(sizes) <= 16


def test_chunk_edges_are_the_gas_splits():
    assert chunk_edges(10, 4) == [(0, 2), (2, 5), (5, 8), (8, 10)]   # round(k * n / parts), half to even
    assert chunk_edges(90, 8) == [(round(k * 90 / 8), round((k + 1) * 90 / 8)) for k in range(8)]
    assert chunk_edges(3, 8) == [(0, 1), (1, 2), (2, 3)]
    assert chunk_edges(0, 4) == [(0, 0)]
    for n in range(1, 60):
        for parts in range(1, 12):
            edges = chunk_edges(n, parts)
            assert edges[0][0] == 0 and edges[-1][1] == n and len(edges) == min(n, parts)
            assert all(lo < hi for lo, hi in edges) and all(a[1] == b[0] for a, b in zip(edges, edges[1:]))


def test_pool_gives_up_when_a_replacement_worker_cannot_start(small: Scenario):
    with make_mapper(small, workers=2) as pool:
        assert isinstance(pool, PoolMapper)
        pool.spec = ("not = [valid toml", "broken.toml", *pool.spec[2:])   # replacements fail to start
        os.kill(pool.pids()[0], signal.SIGKILL)
        time.sleep(0.2)
        with pytest.raises(ValueError) as err:   # the replacement's own error, from its start-up
            pool(_candidates(10))
        assert type(err.value).__name__ == "TOMLDecodeError"


def test_pool_replaces_a_hung_worker(small: Scenario, monkeypatch: pytest.MonkeyPatch):
    """A worker stopped in the middle of a chunk (SIGSTOP: it neither answers nor dies) is
    taken for hung after CHUNK_TIMEOUT, and the pool rebuilt; its chunk is evaluated again."""
    base = _candidates(300, seed=2)
    with make_mapper(small) as serial:
        expected = serial(base) * 60
    genes = base * 60   # about a second a worker: each is in its first chunk when one stops
    monkeypatch.setattr(pool_module, "CHUNK_TIMEOUT", 3.0)
    with make_mapper(small, workers=2) as pool:
        victim = pool.pids()[0]
        collect = pool.submit(genes)
        time.sleep(0.2)
        os.kill(victim, signal.SIGSTOP)
        rescue = threading.Timer(120, os.kill, (victim, signal.SIGKILL))   # should the pool block after all
        rescue.start()
        try:
            assert collect() == expected
        finally:
            rescue.cancel()
        assert pool.restarts == 1 and victim not in pool.pids()
        assert pool(base[:20]) == expected[:20]


def test_pool_gives_up_on_a_batch_lost_twice(small: Scenario, monkeypatch: pytest.MonkeyPatch):
    # every worker "hangs": 20,000 candidates take each worker about a second, far more than 1 ms
    monkeypatch.setattr(pool_module, "CHUNK_TIMEOUT", 1e-3)
    with make_mapper(small, workers=2) as pool:
        with pytest.raises(WorkerCrashed, match=r"failed twice on the same \d+ candidate.*CHUNK_TIMEOUT"):
            pool.submit(_candidates(20_000))()
        assert pool.restarts >= 2
        monkeypatch.setattr(pool_module, "CHUNK_TIMEOUT", 600.0)
        assert len(pool(_candidates(4))) == 4   # the pool still works


def test_pool_counts_chunks_lost_with_workers_whose_death_a_submit_notices(small: Scenario):
    """Both workers die in the middle of a long call, twice, and each time the next submit
    (not a collect) finds the pool broken: the chunks that were out are lost twice, and the
    call fails with WorkerCrashed instead of being evaluated again and again."""
    genes = _candidates(20_000, seed=1)   # about a second a worker
    with make_mapper(small, workers=2) as pool:
        collect = pool.submit(genes)
        for _ in range(2):
            time.sleep(0.3)
            for pid in pool.pids():
                os.kill(pid, signal.SIGKILL)
            time.sleep(0.2)
            pool.submit(genes[:1])   # finds the pool broken: rebuilds it, sends the chunks again
        with pytest.raises(WorkerCrashed, match="failed twice"):
            collect()
        assert pool.restarts == 2
        assert len(pool(genes[:4])) == 4


def test_pool_does_not_wait_for_ever_on_a_worker_stopped_while_idle(small: Scenario,
                                                                   monkeypatch: pytest.MonkeyPatch):
    """A worker stopped (SIGSTOP) while it waits for work, perhaps holding the lock of the queue
    the workers read their chunks from: submit returns at once, and the call completes, by the
    other worker or, after CHUNK_TIMEOUT, by a rebuilt pool; close does not wait for it."""
    monkeypatch.setattr(pool_module, "CHUNK_TIMEOUT", 2.0)
    genes = _candidates(6000, seed=1)   # 600 kB, more than a pipe's buffer
    with make_mapper(small) as serial:
        expected = serial(genes)
    with make_mapper(small, workers=2) as pool:
        victim = pool.pids()[0]
        os.kill(victim, signal.SIGSTOP)
        rescue = threading.Timer(120, os.kill, (victim, signal.SIGKILL))   # should the pool block after all
        rescue.start()
        try:
            collect = pool.submit(genes)
            assert collect() == expected
            assert pool.restarts <= 1
        finally:
            rescue.cancel()
    assert not _alive(victim)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[1][0] != "Z"
    except FileNotFoundError:
        return False


def _die(*args) -> None:
    os._exit(3)


def test_pool_gives_up_on_workers_that_die_on_every_chunk(small: Scenario, monkeypatch: pytest.MonkeyPatch):
    """Workers that start and then die on every chunk: the pool is rebuilt and gives up with
    WorkerCrashed, instead of rebuilding for ever."""
    monkeypatch.setattr(pool_worker, "evaluate_chunk", _die)   # taken by "fork" children as it is
    pool = PoolMapper(small, 2, start_method="fork")
    try:
        with pytest.raises(WorkerCrashed, match="failed twice"):
            pool.submit(_candidates(4))()
        assert pool.restarts == 2
    finally:
        pool.close()


def test_pool_passes_on_a_workers_error_and_keeps_working(small: Scenario):
    good = _candidates(6)
    with make_mapper(small, workers=2) as pool:
        bad = [list(g) for g in good]
        bad[3][5] = 7
        with pytest.raises(ValueError, match="7"):
            pool(bad)
        with make_mapper(small) as serial:
            assert pool(good) == serial(good)
        assert pool.restarts == 0


def test_pool_refuses_a_second_collect_and_use_after_close(small: Scenario):
    genes = _candidates(4)
    with make_mapper(small, workers=2) as pool:
        collect = pool.submit(genes)
        assert len(collect()) == 4
        with pytest.raises(RuntimeError, match="collected already"):
            collect()   # an error, not a wait for results that never come
        pending = pool.submit(genes)
    with pytest.raises(RuntimeError, match="closed"):
        pending()
    with pytest.raises(RuntimeError, match="closed"):
        pool.submit(genes)


def test_pool_close_lets_running_batches_end_so_workers_leave_cleanly(small: Scenario):
    genes = _candidates(400)
    with make_mapper(small, workers=2) as pool:
        pool.submit(genes)
        pool.submit(genes)   # both workers busy when the pool closes
        processes = pool.processes()
    # exit code 0: each worker left through its finalizers (Evaluator.close removes the
    # unpacked FMU), not killed
    assert sorted(p.exitcode for p in processes) == [0, 0]


def test_pool_workers_ignore_sigint_and_the_pool_survives_an_interrupted_collect(small: Scenario):
    """Ctrl-C reaches the whole process group: the workers ignore it, and the master's
    KeyboardInterrupt, raised while it waits for results, leaves the pool working."""
    base = _candidates(300, seed=3)
    with make_mapper(small) as serial:
        expected = serial(base)
    with make_mapper(small, workers=2) as pool:
        for pid in pool.pids():
            os.kill(pid, signal.SIGINT)
        assert pool(base) == expected
        collect = pool.submit(base * 60)   # about a second a worker
        timer = threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT))
        # Python's own Ctrl-C handler, also where pytest was started with SIGINT ignored (a
        # background job of a shell without job control, nohup): then os.kill would do nothing.
        previous = signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            timer.start()
            with pytest.raises(KeyboardInterrupt):
                collect()
            timer.join()
        finally:
            signal.signal(signal.SIGINT, previous)
        assert pool(base) == expected
        assert pool(base * 3) == expected * 3
        assert pool.restarts == 0


def test_pool_recovers_from_an_interrupt_while_submitting(small: Scenario, monkeypatch: pytest.MonkeyPatch):
    """Ctrl-C between two chunks of a submit: that call is dropped; as a message may have been cut
    short, the pool is rebuilt before its next use, and the call before gets its own results."""
    genes = _candidates(30, seed=5)
    with make_mapper(small) as serial:
        expected = serial(genes)
    with make_mapper(small, workers=2) as pool:
        write = pool.write
        calls = []

        def interrupted(data):
            calls.append(1)
            if len(calls) == 2:
                raise KeyboardInterrupt
            write(data)

        collect = pool.submit(genes)
        monkeypatch.setattr(pool, "write", interrupted)
        with pytest.raises(KeyboardInterrupt):
            pool.submit(genes)
        monkeypatch.setattr(pool, "write", write)
        assert collect() == expected
        assert pool(genes[5:]) == expected[5:]
        assert pool.restarts == 1


def test_pool_without_the_main_guard_fails_with_a_clear_error(tmp_path: Path):
    script = tmp_path / "unguarded.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from ga_helpers import small_scenario
        from sctm_cosim.backends import WorkerCrashed, make_mapper

        try:
            with make_mapper(small_scenario(), workers=2) as pool:
                pool([[1] * small_scenario().gene_count])
        except WorkerCrashed as exc:
            print("CRASHED:", exc)
    """))
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert "CRASHED:" in r.stdout and "__name__" in r.stdout, (r.stdout, r.stderr[-2000:])
    assert "exited with status" in r.stdout and "killed by" not in r.stdout, r.stdout


def test_a_worker_killed_while_starting_is_not_blamed_on_the_script(small: Scenario):
    """A worker killed from outside before it is ready (SIGKILL, as the out-of-memory killer
    does): WorkerCrashed names the signal and does not send the user to the __main__ guard,
    which is only the advice when a worker exits on an error of its own."""

    class KilledWhileStarting(PoolMapper):
        def _await_ready(self) -> None:
            os.kill(self._procs[0][0].pid, signal.SIGKILL)
            super()._await_ready()

    with pytest.raises(WorkerCrashed) as err:
        KilledWhileStarting(small, workers=2)
    assert "killed by SIGKILL while starting" in str(err.value)
    assert "__name__" not in str(err.value)


def test_make_mapper_arguments(small: Scenario):
    with pytest.raises(ValueError, match="not both"):
        with make_mapper(small, dask_scheduler="tcp://127.0.0.1:1", dask_local_workers=2):
            pass
    with pytest.raises(ValueError, match="workers"):
        with make_mapper(small, workers=-1):
            pass
    with make_mapper(small, workers=1) as m:
        assert m.kind == "serial"


def test_dask_survives_a_killed_worker(small: Scenario):
    genes = _candidates(4000, seed=2)   # about 0.2 s a worker: the kill at 0.05 s lands in the call
    with make_mapper(small) as serial:
        expected = serial(genes)
    with make_mapper(small, dask_local_workers=2) as dask:
        assert dask.kind == "dask"
        assert dask(genes[:20]) == expected[:20]
        pids = list(dask.client.run(os.getpid).values())
        assert len(pids) == 2
        assert dask.workers == 2
        timer = threading.Timer(0.05, os.kill, (pids[0], signal.SIGKILL))
        timer.start()
        assert dask(genes) == expected   # Dask evaluates the lost worker's task again
        timer.join()
        assert dask(genes[:20]) == expected[:20]
        assert pids[0] not in dask.client.run(os.getpid).values()   # really killed (the nanny restarted it)


def test_dask_with_multithreaded_workers(small: Scenario):
    """A cluster of 2-thread workers: each thread keeps its own Evaluator (one FMU instance is
    not for two threads), each submit is split per thread, and results come back in order."""
    import logging

    from distributed import LocalCluster

    genes = _candidates(30, seed=4)
    with make_mapper(small) as serial:
        expected = serial(genes)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        with make_mapper(small, dask_scheduler=cluster.scheduler_address) as dask:
            assert dask.workers == 2
            assert dask(genes) == expected
            assert [e for part in (dask.submit(genes[:10]), dask.submit(genes[10:])) for e in part()] == expected


def test_pool_workers_use_the_parents_sctm_cosim_not_one_in_the_working_directory(tmp_path: Path):
    """A script run from a folder that holds another ``sctm_cosim`` (a checkout, say): the
    workers must import the package the parent imported.  Here the other one is an empty
    package, so a worker that imported it could not start."""
    shadow = tmp_path / "work" / "sctm_cosim"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("SHADOW = True\n")
    script = tmp_path / "scripts" / "run.py"
    script.parent.mkdir()
    script.write_text(textwrap.dedent(f"""
        import os
        import sys
        sys.path.insert(0, {str(ROOT / "tests")!r})
        import sctm_cosim
        from ga_helpers import small_scenario
        from sctm_cosim.backends import make_mapper

        if __name__ == "__main__":
            with make_mapper(small_scenario(), workers=2) as pool:
                assert set(pool.worker_packages.values()) == {{os.path.dirname(sctm_cosim.__file__)}}
                assert len(pool.worker_packages) == 2
                assert len(pool([[1] * small_scenario().gene_count] * 4)) == 4
            print("same package")
    """))
    r = subprocess.run([sys.executable, str(script)], cwd=shadow.parent, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "same package" in r.stdout


