"""The DEAP GA (sctm_cosim.ga) and the evaluation back-ends (sctm_cosim.parallel).

All tests use a reduced Case 1 (3.2 s, 100 genes, population 12, elite 4) so a
generation takes milliseconds.
"""

from __future__ import annotations

import functools

import math
import os
import random
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sctm_cosim import ga as ga_module
from sctm_cosim.evaluation import FAILED_FITNESS, Evaluation, Evaluator
from sctm_cosim.ga import LOGBOOK_HEADER, PROFILES, GAResult, make_toolbox
from sctm_cosim.ga import run_ga as _run_ga

# These tests are about the paper's elitist generation (and its checkpoints and back-ends);
# the default profile, "sctm", has tests of its own in test_profiles.py.
run_ga = functools.partial(_run_ga, profile="paper")
from sctm_cosim.parallel import PoolMapper, WorkerCrashed, make_mapper
from sctm_cosim.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
from ga_helpers import rows, same_result, small_scenario  # noqa: E402



@pytest.fixture(scope="module")
def small() -> Scenario:
    return small_scenario()


@pytest.fixture(scope="module")
def reference(small: Scenario) -> GAResult:
    return run_ga(small, seed=7)


# --------------------------------------------------------------------------- evolution


def test_short_ga_lowers_the_best_fitness():
    s = small_scenario(mutation_rate=0.05, generations=8)
    for seed in (1, 2, 3):
        result = run_ga(s, seed=seed)
        best = result.logbook.select("min")
        assert best[-1] < best[0], f"seed {seed}: {best}"
        assert all(b2 <= b1 for b1, b2 in zip(best, best[1:])), "elitism: the best never gets worse"
        assert result.best.total == best[-1]
        assert result.best.ok and math.isfinite(result.best.total)


def test_result_fields_and_logbook(small: Scenario, reference: GAResult):
    r = reference
    assert list(r.logbook.header) == list(LOGBOOK_HEADER)
    assert r.logbook.select("gen") == [0, 1, 2, 3, 4]
    assert r.generations == 4 and r.seed == 7
    assert r.best_genes.dtype == np.int8 and r.best_genes.shape == (100,)
    assert set(np.unique(r.best_genes)) <= {1, 2, 3}
    assert r.failed == 0 and r.logbook.select("failed") == [0] * 5
    assert r.wall_time == pytest.approx(sum(r.logbook.select("wall")))
    with Evaluator(small) as ev:
        assert ev.evaluate(r.best_genes) == r.best
    assert r.hall_of_fame[0].fitness.values[0] == r.best.total
    assert r.logbook.select("best_collisions")[-1] == r.best.collisions
    for rec in r.logbook:
        assert rec["min"] <= rec["avg"] <= rec["max"]


def test_initial_population_uses_all_three_laws(small: Scenario):
    tb = make_toolbox(small.ga, small.gene_count, random.Random(3))
    pop = tb.population(n=12)
    genes = np.array(pop)
    assert genes.shape == (12, 100)
    counts = np.bincount(genes.ravel(), minlength=4)
    assert counts[0] == 0 and all(300 < c < 500 for c in counts[1:])  # about 400 each



def test_population_is_deaps_initrepeat_draw_for_draw(small: Scenario):
    """The bulk population against the plain DEAP composition it replaces."""
    from deap import creator, tools

    ours, ref = random.Random(4), random.Random(4)
    tb = make_toolbox(small.ga, small.gene_count, ours)
    gene = functools.partial(ref.choice, (1, 2, 3))
    expected = tools.initRepeat(list, functools.partial(tools.initRepeat, creator.SCTMIndividual, gene,
                                                        small.gene_count), 12)
    pop = tb.population(n=12)
    assert pop == expected and all(type(ind) is creator.SCTMIndividual for ind in pop)
    assert ours.getstate() == ref.getstate()

def test_same_seed_same_result_and_different_seeds_differ(small: Scenario, reference: GAResult):
    same_result(reference, run_ga(small, seed=7))
    other = run_ga(small, seed=8)
    assert rows(other) != rows(reference)
    assert not np.array_equal(other.best_genes, reference.best_genes)


def test_default_seed_is_the_scenarios(small: Scenario):
    assert run_ga(small, generations=1).seed == small.ga.seed
    same_result(run_ga(small, generations=1), run_ga(small, generations=1, seed=small.ga.seed))


def test_global_random_is_neither_used_nor_consulted(small: Scenario, reference: GAResult):
    random.seed(12345)
    before = random.getstate()
    result = run_ga(small, seed=7)
    assert random.getstate() == before, "run_ga drew from the global random module"
    same_result(result, reference)
    random.seed(999)
    same_result(run_ga(small, seed=7), reference)


def test_elites_are_not_reevaluated(small: Scenario, reference: GAResult, monkeypatch):
    calls = []
    original = Evaluator.evaluate

    def counting(self, genes):
        calls.append(1)
        return original(self, genes)

    monkeypatch.setattr(Evaluator, "evaluate", counting)
    result = run_ga(small, seed=7)
    pop, elite = small.ga.population, small.ga.elite
    assert len(calls) == pop + 4 * (pop - elite)
    assert result.logbook.select("nevals") == [pop] + [pop - elite] * 4
    assert result.evaluations == len(calls)
    same_result(result, reference)


def test_failed_candidates_get_the_worst_fitness_and_are_counted(small: Scenario, monkeypatch):
    original = Evaluator.evaluate

    def sometimes_failing(self, genes):
        if int(genes[0]) == 3:  # a third of the candidates "crash"
            return Evaluation(FAILED_FITNESS, FAILED_FITNESS, FAILED_FITNESS, 0, (math.nan,) * 6, 0,
                              error="fmi2DoStep: simulated failure")
        return original(self, genes)

    monkeypatch.setattr(Evaluator, "evaluate", sometimes_failing)
    result = run_ga(small, seed=7)
    failed = result.logbook.select("failed")
    assert failed[0] > 0 and sum(failed) == result.failed
    assert result.best.ok and result.best_genes[0] != 3
    for rec in result.logbook:
        assert math.isfinite(rec["min"]) and math.isfinite(rec["avg"]) and math.isfinite(rec["max"])
    # failed ones are the worst: never among the elite while finite ones exist
    for ind in result.hall_of_fame:
        assert ind.evaluation.ok


def test_all_failed_generation_is_recorded(small: Scenario, monkeypatch):
    def failing(self, genes):
        return Evaluation(FAILED_FITNESS, FAILED_FITNESS, FAILED_FITNESS, 0, (math.nan,) * 6, 0, error="boom")

    monkeypatch.setattr(Evaluator, "evaluate", failing)
    result = run_ga(small, seed=1, generations=1)
    assert result.failed == 12 + 8
    rec = result.logbook[0]
    assert rec["min"] == math.inf and math.isnan(rec["avg"]) and math.isnan(rec["max"])
    assert result.best.error == "boom"


def test_elite_zero_uses_tournaments(small: Scenario):
    s = small_scenario(elite=0)
    result = run_ga(s, seed=3, generations=2)
    assert result.logbook.select("nevals") == [12, 12, 12]
    same_result(result, run_ga(s, seed=3, generations=2))


def test_progress_callback_and_profiles(small: Scenario):
    seen = []
    run_ga(small, seed=1, generations=2, progress=lambda g, b: seen.append((g, b)))
    assert [g for g, _ in seen] == [0, 1, 2]
    assert all(b2 <= b1 for (_, b1), (_, b2) in zip(seen, seen[1:]))
    assert "paper" in PROFILES and str(PROFILES["paper"])
    quick = run_ga(small, seed=1, generations=1, profile="quick")
    assert quick.logbook.select("nevals") == [20, 16]
    with pytest.raises(ValueError, match="unknown GA profile 'nope'"):
        run_ga(small, profile="nope")


def test_signal_handlers_are_restored(small: Scenario):
    def mine(signum, frame):  # pragma: no cover - never called
        pass

    old = signal.signal(signal.SIGTERM, mine)
    try:
        before_int = signal.getsignal(signal.SIGINT)
        run_ga(small, seed=1, generations=1)
        assert signal.getsignal(signal.SIGTERM) is mine
        assert signal.getsignal(signal.SIGINT) is before_int
    finally:
        signal.signal(signal.SIGTERM, old)


def test_run_ga_in_a_thread(small: Scenario, reference: GAResult):
    """Outside the main thread no signal handlers can be installed; the GA still runs."""
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("r", run_ga(small, seed=7)))
    t.start()
    t.join(60)
    same_result(out["r"], reference)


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


def test_operators_are_deap_functions_bound_to_the_run_generator():
    bound = ga_module._bind_rng(ga_module.tools.cxUniform, random.Random(1))  # noqa: SLF001
    assert bound.__code__ is ga_module.tools.cxUniform.__code__
    assert bound.__globals__["random"] is not random
    with pytest.raises(RuntimeError, match="does not use the random module"):
        ga_module._bind_rng(lambda x: x, random.Random(1))  # noqa: SLF001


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


@pytest.mark.parametrize("elite", [3, 0])
def test_generation_plan_is_deaps_selection_and_vararnd(small: Scenario, elite: int):
    """The elitist loop draws a generation's randomness ahead (``_draw_plan``) and applies it
    once the parents' pool is known (``_apply_plan``).  That must draw from the run's
    generator exactly as ``select_parents`` (selRandom over the elite, or 2-tournaments when
    elite = 0) followed by DEAP's varAnd does, and give the same children; several
    generations in a row, with fitness ties in the tournaments."""
    import dataclasses

    from deap import creator

    from sctm_cosim.ga import _apply_plan, _draw_plan, _Generation

    settings = dataclasses.replace(small.ga, population=12, elite=elite, mutation_rate=0.02)
    rng_a, rng_b = random.Random(5), random.Random(5)
    tb_a = make_toolbox(settings, small.gene_count, rng_a)
    tb_b = make_toolbox(settings, small.gene_count, rng_b)
    pop_a, pop_b = tb_a.population(n=settings.population), tb_b.population(n=settings.population)
    for gen in range(4):
        for pop in (pop_a, pop_b):
            for k, ind in enumerate(pop):
                ind.fitness.values = (float(sum(ind) % 7 + (k % 3 == 0)),)   # ties on purpose
        pool_a = tb_a.select_elite(pop_a, elite) if elite else pop_a
        pool_b = tb_b.select_elite(pop_b, elite) if elite else pop_b
        expected = tb_a.vary(tb_a.select_parents(pool_a, settings.population - elite), tb_a,
                             settings.crossover_rate, 1.0)
        arrays = _Generation.of(pool_b)
        got = _apply_plan(_draw_plan(settings, small.gene_count, rng_b), arrays.genes, arrays.values)
        assert got.dtype == np.int8 and got.tolist() == [list(ind) for ind in expected], gen
        assert rng_a.getstate() == rng_b.getstate(), gen
        pop_a = (pool_a if elite else []) + expected
        pop_b = (pool_b if elite else []) + [creator.SCTMIndividual(row) for row in got.tolist()]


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


def test_elite_is_deaps_selbest_with_ties_and_failures():
    """``_Generation.best`` (a stable argsort of the fitness values) picks the same individuals
    in the same order as ``tools.selBest``, with ties, FAILED_FITNESS and k up to the size."""
    from deap import creator, tools

    from sctm_cosim.ga import _Generation

    rng = random.Random(3)
    for _ in range(200):
        population = []
        for _ in range(rng.randint(1, 40)):
            ind = creator.SCTMIndividual(rng.randint(1, 3) for _ in range(5))
            ind.fitness.values = (rng.choice([FAILED_FITNESS, float(rng.randint(0, 6)), rng.random()]),)
            population.append(ind)
        k = rng.randint(0, len(population))
        best = _Generation.of(population).best(k)
        assert [id(i) for i in best.individuals] == [id(i) for i in tools.selBest(population, k)]
        assert best.genes.tolist() == [list(i) for i in best.individuals]
        assert best.values.tolist() == [i.fitness.values[0] for i in best.individuals]


def test_hall_of_fame_prefilter_changes_nothing():
    """``_update_hall_of_fame`` against DEAP's own ``HallOfFame.update`` on batches with
    ties, duplicates of entries and failed (FAILED_FITNESS) candidates."""
    from deap import creator, tools

    rng = random.Random(5)
    ours, deaps = tools.HallOfFame(10), tools.HallOfFame(10)
    for _ in range(40):
        batch = []
        for _ in range(rng.randint(0, 30)):
            ind = creator.SCTMIndividual(rng.randint(1, 3) for _ in range(6))
            ind.fitness.values = (rng.choice([FAILED_FITNESS, float(rng.randint(0, 50))]),)
            batch.append(ind)
        ga_module._update_hall_of_fame(ours, batch)  # noqa: SLF001
        deaps.update(batch)
        assert [list(i) for i in ours] == [list(i) for i in deaps]
        assert [i.fitness.values for i in ours] == [i.fitness.values for i in deaps]
