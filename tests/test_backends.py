"""The evaluation back-ends (serial, process pool, Dask): order, identical results, recovery
from killed, hung and interrupted workers, and clear errors."""

from __future__ import annotations

import functools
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
from sctm_cosim.ga import run_ga as _run_ga
from sctm_cosim.parallel import PoolMapper, WorkerCrashed, make_mapper
from sctm_cosim.scenario import Scenario

run_ga = functools.partial(_run_ga, profile="paper")
ROOT = Path(__file__).resolve().parents[1]
from ga_helpers import same_result, small_scenario  # noqa: E402


@pytest.fixture(scope="module")
def small() -> Scenario:
    return small_scenario()


@pytest.fixture(scope="module")
def reference(small: Scenario) -> GAResult:
    return run_ga(small, seed=7)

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


def _hold_claim_lock(lock, ready) -> None:
    import fcntl

    fcntl.lockf(lock.fd, fcntl.LOCK_EX)
    ready.send(True)
    time.sleep(60)


def test_claim_lock_is_released_when_its_holder_is_killed():
    """The pool's workers claim rows under a POSIX record lock: one killed while holding it
    (SIGKILL, the OOM killer) must not leave the others waiting for ever."""
    import fcntl
    import multiprocessing

    from sctm_cosim.parallel import START_METHOD, _SharedLock

    lock = _SharedLock.create()
    context = multiprocessing.get_context(START_METHOD)
    ours, theirs = context.Pipe()
    holder = context.Process(target=_hold_claim_lock, args=(lock, theirs), daemon=True)
    holder.start()
    try:
        assert ours.poll(30) and ours.recv()
        with pytest.raises(OSError):   # held by the other process (EAGAIN or EACCES)
            fcntl.lockf(lock.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        holder.kill()
        holder.join(10)
        fcntl.lockf(lock.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)   # free again
        fcntl.lockf(lock.fd, fcntl.LOCK_UN)
    finally:
        holder.kill()
        lock.close()


def test_pool_gives_up_when_a_replacement_worker_cannot_start(small: Scenario):
    with make_mapper(small, workers=2) as pool:
        assert isinstance(pool, PoolMapper)
        pool._initargs = ("not = [valid toml", "broken.toml")   # noqa: SLF001 - replacements fail to start
        os.kill(pool.pids()[0], signal.SIGKILL)
        time.sleep(0.2)
        started = time.perf_counter()
        with pytest.raises(ValueError) as err:   # the replacement's own error, from its start-up
            pool(_candidates(10))
        assert type(err.value).__name__ == "TOMLDecodeError"
        assert time.perf_counter() - started < 30


def test_pool_replaces_a_hung_worker(small: Scenario, monkeypatch: pytest.MonkeyPatch):
    """A worker stopped in the middle of a batch (SIGSTOP: it neither answers nor dies) is
    killed after CHUNK_TIMEOUT and its batch evaluated again by a fresh worker."""
    import sctm_cosim.parallel as parallel

    genes = _candidates(300, seed=2)
    with make_mapper(small) as serial:
        expected = serial(genes)
    monkeypatch.setattr(parallel, "CHUNK_TIMEOUT", 3.0)
    with make_mapper(small, workers=2) as pool:
        victim = pool.pids()[0]
        collect = pool.submit(genes)   # both workers have it; one stops with a row claimed or not
        os.kill(victim, signal.SIGSTOP)
        started = time.perf_counter()
        assert collect() == expected
        assert 2.5 < time.perf_counter() - started < 60
        assert pool.restarts == 1 and victim not in pool.pids()
        assert pool(genes[:20]) == expected[:20]


def test_pool_gives_up_on_a_batch_lost_twice(small: Scenario, monkeypatch: pytest.MonkeyPatch):
    import sctm_cosim.parallel as parallel

    # every worker "hangs": 20,000 candidates (2 MB) take longer than 1 ms to send and each
    # worker about a second to evaluate, and a worker answers a job only at its end
    monkeypatch.setattr(parallel, "CHUNK_TIMEOUT", 1e-3)
    with make_mapper(small, workers=2) as pool:
        with pytest.raises(WorkerCrashed, match=r"failed twice on the same \d+ candidate"):
            pool.submit(_candidates(20_000))()
        assert pool.restarts >= 2
        monkeypatch.setattr(parallel, "CHUNK_TIMEOUT", 600.0)
        assert len(pool(_candidates(4))) == 4   # the pool still works


def test_pool_counts_rows_lost_with_workers_whose_death_a_submit_notices(small: Scenario):
    """Both workers die in the middle of a long job, twice, and each time the next submit
    (not a collect) finds them dead: the rows they had claimed are lost twice, and the call
    fails with WorkerCrashed instead of being evaluated again and again."""
    genes = _candidates(20_000, seed=1)   # about a second a worker
    with make_mapper(small, workers=2) as pool:
        collect = pool.submit(genes)
        for _ in range(2):
            time.sleep(0.3)
            for pid in pool.pids():
                os.kill(pid, signal.SIGKILL)
            time.sleep(0.2)
            pool.submit(genes[:1])   # its dispatch replaces the dead workers
        with pytest.raises(WorkerCrashed, match="failed twice"):
            collect()
        assert pool.restarts == 4


def test_pool_does_not_block_sending_to_a_stopped_worker(small: Scenario, monkeypatch: pytest.MonkeyPatch):
    """A job larger than the pipe's buffer, for a worker stopped (SIGSTOP) before it could read
    it: the send gives up after CHUNK_TIMEOUT and a fresh worker takes its place."""
    import sctm_cosim.parallel as parallel

    monkeypatch.setattr(parallel, "CHUNK_TIMEOUT", 2.0)
    genes = _candidates(6000, seed=1)   # 600 kB
    with make_mapper(small) as serial:
        expected = serial(genes)
    with make_mapper(small, workers=2) as pool:
        victim = pool.pids()[0]
        os.kill(victim, signal.SIGSTOP)
        rescue = threading.Timer(60, os.kill, (victim, signal.SIGKILL))   # should the pool block after all
        rescue.start()
        try:
            started = time.perf_counter()
            collect = pool.submit(genes)
            assert time.perf_counter() - started < 30
            assert collect() == expected
            assert pool.restarts == 1 and victim not in pool.pids()
        finally:
            rescue.cancel()


def _ready_then_die(conn, *args) -> None:
    conn.send(("ready", os.getpid(), "none"))
    conn.close()
    os._exit(3)


def test_pool_gives_up_on_workers_that_die_before_taking_a_job(small: Scenario, monkeypatch: pytest.MonkeyPatch):
    """Workers that start and die at once (before any job reaches them): the pool replaces
    them and gives up with WorkerCrashed, instead of replacing them for ever."""
    import sctm_cosim.parallel as parallel

    monkeypatch.setattr(parallel, "_pool_worker", _ready_then_die)   # taken by "fork" children as it is
    pool = parallel.PoolMapper(small, 2, start_method="fork")
    try:
        started = time.perf_counter()
        with pytest.raises(WorkerCrashed, match="failed twice"):
            pool.submit(_candidates(4))()
        assert time.perf_counter() - started < 30 and pool.restarts < 20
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
    genes = _candidates(40)
    with make_mapper(small, workers=2) as pool:
        pool.submit(genes)
        pool.submit(genes)   # both workers busy when the pool closes
        processes = [w.process for w in pool._workers]  # noqa: SLF001
    # exit code 0: each worker ran its finally (Evaluator.close removes the unpacked FMU), not SIGKILL
    assert [p.exitcode for p in processes] == [0, 0]


def test_pool_recovers_from_an_interrupt_in_the_middle_of_a_message(small: Scenario,
                                                                   monkeypatch: pytest.MonkeyPatch):
    import sctm_cosim.parallel as parallel

    genes = _candidates(8, seed=2)
    with make_mapper(small) as serial:
        expected = serial(genes)
    receive = parallel._recv_framed  # noqa: SLF001

    def interrupted(conn, deadline):   # Ctrl-C cuts the first answer short
        monkeypatch.setattr(parallel, "_recv_framed", receive)
        raise KeyboardInterrupt

    with make_mapper(small, workers=2) as pool:
        monkeypatch.setattr(parallel, "_recv_framed", interrupted)
        with pytest.raises(KeyboardInterrupt):
            pool(genes)
        # the worker whose message was cut is replaced; nothing is lost or mixed up
        assert pool(genes) == expected
        assert pool(genes * 3) == expected * 3
        assert pool.restarts == 1


def test_pool_recovers_from_an_interrupt_while_sending(small: Scenario, monkeypatch: pytest.MonkeyPatch):
    """Ctrl-C while a job goes out to the second worker: the first holds it, the second is
    replaced, and later calls match their own answers."""
    import sctm_cosim.parallel as parallel

    genes = _candidates(30, seed=5)
    with make_mapper(small) as serial:
        expected = serial(genes)
    send = parallel._send_framed  # noqa: SLF001
    calls = []

    def interrupted(conn, data, deadline):
        calls.append(1)
        if len(calls) == 4:   # the second job, to the second worker
            raise KeyboardInterrupt
        send(conn, data, deadline)

    with make_mapper(small, workers=2) as pool:
        monkeypatch.setattr(parallel, "_send_framed", interrupted)
        collect = pool.submit(genes)
        with pytest.raises(KeyboardInterrupt):
            pool.submit(genes[:5])
        monkeypatch.setattr(parallel, "_send_framed", send)
        assert collect() == expected   # evaluated by the worker that has it
        assert pool(genes[5:]) == expected[5:]
        assert pool.restarts == 1


def test_pool_without_the_main_guard_fails_with_a_clear_error(tmp_path: Path):
    script = tmp_path / "unguarded.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from ga_helpers import small_scenario
        from sctm_cosim.parallel import WorkerCrashed, make_mapper

        try:
            with make_mapper(small_scenario(), workers=2) as pool:
                pool([[1] * small_scenario().gene_count])
        except WorkerCrashed as exc:
            print("CRASHED:", exc)
    """))
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert "CRASHED:" in r.stdout and "__name__" in r.stdout, (r.stdout, r.stderr[-2000:])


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
        assert len(dask._actors) == 2 and dask.batch_parts == 1  # noqa: SLF001 - one actor a worker
        timer = threading.Timer(0.05, os.kill, (pids[0], signal.SIGKILL))
        timer.start()
        assert dask(genes) == expected   # the lost actor's batch is evaluated again as a task
        timer.join()
        assert dask(genes[:20]) == expected[:20]
        assert dask.rebuilds >= 1


def test_dask_with_multithreaded_workers_uses_tasks(small: Scenario):
    """Dask runs all actors of a worker in one thread: on a cluster of 2-thread workers the
    mapper sends ordinary tasks instead, and still returns results in order."""
    import logging

    from distributed import LocalCluster

    genes = _candidates(30, seed=4)
    with make_mapper(small) as serial:
        expected = serial(genes)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        with make_mapper(small, dask_scheduler=cluster.scheduler_address) as dask:
            assert dask._actors == [] and dask.workers == 2 and dask.batch_parts == 4  # noqa: SLF001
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
        import sys
        sys.path.insert(0, {str(ROOT / "tests")!r})
        import sctm_cosim
        from ga_helpers import small_scenario
        from sctm_cosim.parallel import make_mapper

        if __name__ == "__main__":
            with make_mapper(small_scenario(), workers=2) as pool:
                assert set(pool.worker_packages.values()) == {{sctm_cosim.__file__}}
                assert len(pool([[1] * small_scenario().gene_count] * 4)) == 4
            print("same package")
    """))
    r = subprocess.run([sys.executable, str(script)], cwd=shadow.parent, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "same package" in r.stdout


