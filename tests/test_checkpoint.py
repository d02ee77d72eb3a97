"""Checkpoints (sctm_cosim.checkpoint) and resuming / interrupting run_ga."""

from __future__ import annotations

import functools

import dataclasses
import hashlib
import os
import pickle
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sctm_cosim.checkpoint import (
    CHECKPOINT_VERSION,
    MAGIC,
    CheckpointError,
    load_checkpoint,
    read_checkpoint,
    save_checkpoint,
    scenario_fingerprint,
)
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.ga import GAInterrupted, GAResult
from sctm_cosim.ga import run_ga as _run_ga

# These tests are about the paper's elitist generation (and its checkpoints and back-ends);
# the default profile, "sctm", has tests of its own in test_ga_sctm.py.
run_ga = functools.partial(_run_ga, profile="paper")
from sctm_cosim.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
from ga_helpers import same_result, small_scenario  # noqa: E402



@pytest.fixture(scope="module")
def small() -> Scenario:
    return small_scenario(mutation_rate=0.02)


@pytest.fixture(scope="module")
def uninterrupted(small: Scenario) -> GAResult:
    return run_ga(small, seed=5, generations=6)


@pytest.fixture()
def ckpt(small: Scenario, tmp_path: Path) -> Path:
    path = tmp_path / "run" / "checkpoint.pkl"
    run_ga(small, seed=5, generations=2, checkpoint=path)
    return path


# --------------------------------------------------------------------------- resume


def test_resume_equals_uninterrupted(small: Scenario, ckpt: Path, uninterrupted: GAResult):
    assert read_checkpoint(ckpt).generation == 2
    resumed = run_ga(small, generations=6, checkpoint=ckpt, resume=True)
    same_result(resumed, uninterrupted)
    assert read_checkpoint(ckpt).generation == 6
    # resuming a finished run returns it unchanged
    same_result(run_ga(small, generations=6, checkpoint=ckpt, resume=True), uninterrupted)


def test_resume_in_steps_and_with_other_backends(small: Scenario, ckpt: Path, uninterrupted: GAResult):
    run_ga(small, generations=3, checkpoint=ckpt, resume=True, workers=2)
    run_ga(small, generations=5, checkpoint=ckpt, resume=True)
    same_result(run_ga(small, generations=6, checkpoint=ckpt, resume=True, seed=5), uninterrupted)


def test_checkpoint_every_and_extending_a_run(tmp_path: Path, uninterrupted: GAResult):
    s = small_scenario(mutation_rate=0.02, checkpoint_every=4, generations=6)
    path = tmp_path / "c.pkl"
    seen = []

    def progress(gen: int, best: float) -> None:
        seen.append(read_checkpoint(path).generation if path.exists() else None)

    run_ga(s, seed=5, generations=5, checkpoint=path, progress=progress)
    assert seen == [0, 0, 0, 0, 4, 4]            # written at generations 0 and 4 ...
    assert read_checkpoint(path).generation == 5  # ... and at the end
    # generations and checkpoint_every are not part of the fingerprint; a resume runs to the
    # generations the run started with (5: nothing left) unless it is given others
    longer = small_scenario(mutation_rate=0.02, checkpoint_every=2, generations=6)
    assert run_ga(longer, checkpoint=path, resume=True).generations == 5
    same_result(run_ga(longer, checkpoint=path, resume=True, generations=6), uninterrupted)


def test_checkpoint_contents(small: Scenario, ckpt: Path):
    data = read_checkpoint(ckpt)
    assert data.fingerprint == scenario_fingerprint(small)
    assert data.seed == 5 and data.profile == "paper" and data.scenario_name == "case1"
    assert len(data.population) == 12 and len(data.logbook) == 3
    assert data.evaluations == 12 + 2 * 8
    genes, evaluation = data.population[0]
    assert isinstance(genes, bytes) and len(genes) == 100 and set(genes) <= {1, 2, 3}
    assert set(evaluation) >= {"total", "collisions", "error"}
    assert not list(ckpt.parent.glob(".*.tmp")), "temporary files left behind"


# --------------------------------------------------------------------------- refusals


def _refused(path: Path, scenario: Scenario, *words: str, **kwargs) -> str:
    with pytest.raises(CheckpointError) as info:
        run_ga(scenario, generations=4, checkpoint=path, resume=True, **kwargs)
    msg = str(info.value)
    assert str(path) in msg
    for word in words:
        assert word in msg, msg
    return msg


def test_corrupt_checkpoint_is_refused(small: Scenario, ckpt: Path):
    blob = bytearray(ckpt.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    ckpt.write_bytes(bytes(blob))
    msg = _refused(ckpt, small, "corrupt", "sha256")
    assert "fresh run" in msg  # says what to do


def test_truncated_checkpoint_is_refused(small: Scenario, ckpt: Path):
    blob = ckpt.read_bytes()
    ckpt.write_bytes(blob[: len(blob) - 100])
    _refused(ckpt, small, "truncated")
    ckpt.write_bytes(blob[:10])
    _refused(ckpt, small, "truncated")
    ckpt.write_bytes(b"")
    _refused(ckpt, small, "truncated")


def test_foreign_checkpoint_is_refused(small: Scenario, ckpt: Path):
    other = small.with_overrides(penalty=dataclasses.replace(small.penalty, zeta=1.0))
    _refused(ckpt, other, "another scenario", "penalty.zeta")
    bigger = small_scenario(mutation_rate=0.02, population=14)
    _refused(ckpt, bigger, "another scenario", "ga.population")


def test_wrong_version_is_refused(small: Scenario, ckpt: Path):
    blob = bytearray(ckpt.read_bytes())
    struct.pack_into(">I", blob, len(MAGIC), CHECKPOINT_VERSION + 1)
    ckpt.write_bytes(bytes(blob))
    _refused(ckpt, small, f"version {CHECKPOINT_VERSION + 1}", f"version {CHECKPOINT_VERSION}")


def test_not_a_checkpoint_is_refused(small: Scenario, ckpt: Path):
    ckpt.write_bytes(pickle.dumps({"generation": 3}))
    _refused(ckpt, small, "not an sctm-cosim GA checkpoint")


def test_missing_checkpoint_and_bad_arguments(small: Scenario, ckpt: Path, tmp_path: Path):
    _refused(tmp_path / "nothing.pkl", small, "does not exist", "without resume")
    _refused(ckpt, small, "seed 5, not 6", seed=6)
    _refused(ckpt, small, "profile 'paper', not 'quick'", profile="quick")
    with pytest.raises(CheckpointError, match="beyond the requested generations = 1"):
        run_ga(small, generations=1, checkpoint=ckpt, resume=True)
    with pytest.raises(ValueError, match="needs the checkpoint path"):
        run_ga(small, resume=True)


def test_payload_with_object_references_is_refused(small: Scenario, ckpt: Path):
    """A well-formed file whose pickle names a callable cannot run it."""
    payload = pickle.dumps(os.system)
    digest = hashlib.sha256(struct.pack(">IQ", CHECKPOINT_VERSION, len(payload)) + payload).digest()
    ckpt.write_bytes(MAGIC + struct.pack(">IQ32s", CHECKPOINT_VERSION, len(payload), digest) + payload)
    _refused(ckpt, small, "corrupt", "plain data only")


def test_atomic_write_keeps_the_old_checkpoint_on_failure(ckpt: Path, monkeypatch):
    data = read_checkpoint(ckpt)
    before = ckpt.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(ckpt, dataclasses.replace(data, generation=99))
    assert ckpt.read_bytes() == before
    assert not list(ckpt.parent.glob(".*.tmp"))
    monkeypatch.undo()
    save_checkpoint(ckpt, dataclasses.replace(data, generation=99))
    assert read_checkpoint(ckpt).generation == 99


def test_load_checkpoint_checks_the_scenario(small: Scenario, ckpt: Path):
    assert load_checkpoint(ckpt, small).generation == 2
    other = small.with_overrides(name="renamed")
    with pytest.raises(CheckpointError, match="differing fields: name"):
        load_checkpoint(ckpt, other)


# --------------------------------------------------------------------------- signals

SCRIPT = textwrap.dedent("""
    import dataclasses, sys
    from pathlib import Path
    sys.path.insert(0, {root!r})
    sys.path.insert(0, {tests!r})
    from test_checkpoint import small_scenario
    from sctm_cosim.ga import run_ga

    if __name__ == "__main__":
        s = small_scenario(mutation_rate=0.02)
        run_ga(s, seed=5, generations=1_000_000, checkpoint=Path(sys.argv[1]), workers=int(sys.argv[2]),
               profile="paper")
        print("finished?!")
""")


@pytest.mark.parametrize("signum, workers", [(signal.SIGINT, 1), (signal.SIGTERM, 2), (signal.SIGHUP, 1)])
def test_signal_leaves_a_usable_checkpoint(small: Scenario, tmp_path: Path, signum: int, workers: int):
    script = tmp_path / "run.py"
    script.write_text(SCRIPT.format(root=str(ROOT), tests=str(ROOT / "tests")))
    path = tmp_path / "ckpt.pkl"
    proc = subprocess.Popen([sys.executable, str(script), str(path), str(workers)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not path.exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no checkpoint appeared"
            time.sleep(0.02)
        time.sleep(0.2)  # let it run a few more generations
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode != 0
    assert "finished?!" not in out
    name = signal.Signals(signum).name
    assert f"GAInterrupted: GA interrupted by {name} after generation" in err, err
    assert "checkpoint written to" in err and "resume=True" in err
    gen = read_checkpoint(path).generation
    assert f"after generation {gen};" in err
    assert gen >= 1
    resumed = run_ga(small, generations=gen + 2, checkpoint=path, resume=True)
    same_result(resumed, run_ga(small, seed=5, generations=gen + 2))


def test_first_signal_finishes_the_generation(small: Scenario, tmp_path: Path, uninterrupted: GAResult):
    path = tmp_path / "c.pkl"

    def progress(gen: int, best: float) -> None:
        if gen == 2:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(GAInterrupted) as info:
        run_ga(small, seed=5, generations=6, checkpoint=path, progress=progress)
    assert isinstance(info.value, KeyboardInterrupt)
    assert info.value.generation == 2 and info.value.checkpoint == path
    assert info.value.signal_name == "SIGINT"
    assert read_checkpoint(path).generation == 2
    same_result(run_ga(small, generations=6, checkpoint=path, resume=True), uninterrupted)


def test_first_signal_keeps_a_paper_generation_being_evaluated(small: Scenario, tmp_path: Path, monkeypatch):
    """Serially, a signal in the middle of generation 3 ends the run after generation 3 (its
    evaluations are not thrown away); with the pool, where generation 3 is already being
    evaluated while generation 2 is recorded, a signal during 2's progress call ends it
    after 3 as well.  Both resume to the uninterrupted run."""
    s = small_scenario(mutation_rate=0.02)
    uninterrupted = run_ga(s, seed=5, generations=6, profile="paper")
    calls = []
    original = Evaluator.evaluate

    def evaluate(self, genes):
        calls.append(1)
        if len(calls) == 12 + 2 * 8 + 4:   # in generation 3 (population 12, elite 4)
            os.kill(os.getpid(), signal.SIGINT)
        return original(self, genes)

    path = tmp_path / "serial.pkl"
    monkeypatch.setattr(Evaluator, "evaluate", evaluate)
    with pytest.raises(GAInterrupted, match="after generation 3;"):
        run_ga(s, seed=5, generations=6, checkpoint=path, profile="paper")
    monkeypatch.undo()
    assert len(calls) == 12 + 3 * 8 and read_checkpoint(path).generation == 3
    same_result(run_ga(s, generations=6, checkpoint=path, resume=True), uninterrupted)

    def progress(gen: int, best: float) -> None:
        if gen == 2:
            os.kill(os.getpid(), signal.SIGINT)

    path = tmp_path / "pool.pkl"
    with pytest.raises(GAInterrupted, match="after generation 3;"):
        run_ga(s, seed=5, generations=6, checkpoint=path, profile="paper", workers=2, progress=progress)
    assert read_checkpoint(path).generation == 3
    same_result(run_ga(s, generations=6, checkpoint=path, resume=True), uninterrupted)


def test_second_signal_abandons_the_generation(small: Scenario, tmp_path: Path, uninterrupted: GAResult,
                                               monkeypatch):
    path = tmp_path / "c.pkl"
    s = small_scenario(mutation_rate=0.02, checkpoint_every=100)
    calls = []
    original = Evaluator.evaluate

    def evaluate(self, genes):
        calls.append(1)
        if len(calls) == 12 + 2 * 8 + 3:  # in generation 3
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
        return original(self, genes)

    monkeypatch.setattr(Evaluator, "evaluate", evaluate)
    with pytest.raises(GAInterrupted, match="after generation 2;") as info:
        run_ga(s, seed=5, generations=6, checkpoint=path)
    assert len(calls) < 12 + 3 * 8, "generation 3 was not abandoned"
    assert info.value.generation == 2 and read_checkpoint(path).generation == 2
    monkeypatch.undo()
    same_result(run_ga(s, generations=6, checkpoint=path, resume=True), uninterrupted)


def test_signal_without_checkpoint_path(small: Scenario):
    def progress(gen: int, best: float) -> None:
        os.kill(os.getpid(), signal.SIGTERM)

    with pytest.raises(GAInterrupted, match="no checkpoint path was given") as info:
        run_ga(small, seed=5, generations=6, progress=progress)
    assert info.value.checkpoint is None and info.value.generation == 0


def test_an_error_keeps_the_last_complete_generation(tmp_path: Path, uninterrupted: GAResult):
    s = small_scenario(mutation_rate=0.02, checkpoint_every=100)
    path = tmp_path / "c.pkl"

    def progress(gen: int, best: float) -> None:
        if gen == 3:
            raise RuntimeError("callback failed")

    with pytest.raises(RuntimeError, match="callback failed"):
        run_ga(s, seed=5, generations=6, checkpoint=path, progress=progress)
    assert read_checkpoint(path).generation == 3
    same_result(run_ga(s, generations=6, checkpoint=path, resume=True), uninterrupted)


def test_resume_without_a_profile_takes_the_checkpoints(small: Scenario, tmp_path: Path):
    """run_ga's default profile is "sctm"; resuming a "paper" checkpoint without naming a
    profile continues it as "paper", to the uninterrupted result."""
    path = tmp_path / "c.pkl"
    run_ga(small, seed=5, generations=2, checkpoint=path)
    resumed = _run_ga(small, generations=6, checkpoint=path, resume=True)
    assert resumed.profile == "paper"
    same_result(resumed, run_ga(small, seed=5, generations=6))
