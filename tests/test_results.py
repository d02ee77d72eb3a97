"""Tests for sctm_cosim.results: the run folder, atomic writes and the round trip."""

from __future__ import annotations

import dataclasses
import errno
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sctm_cosim import results
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.geometry import clearance
from sctm_cosim.atomic import atomic_write_bytes, atomic_write_text
from sctm_cosim.results import (
    FIGURE_FILES,
    RESULT_FILES,
    RunDirError,
    RunDirExistsError,
    new_run_dir,
    read_run,
    write_run,
)
from sctm_cosim.scenario import Scenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def short_scenario(name: str = "case1") -> Scenario:
    """The scenario cut to 3.2 s and 100 genes (same 0.032 s per gene)."""
    s = load_scenario(SCENARIOS / f"{name}.toml")
    return s.with_overrides(
        timing=dataclasses.replace(s.timing, t_end=3.2),
        gene_count=100,
        weights=dataclasses.replace(s.weights, switch_sample=160),
    )


@pytest.fixture(scope="module")
def run_inputs():
    s = short_scenario()
    genes = np.random.default_rng(7).integers(1, 4, s.gene_count)
    ev = Evaluator(s)   # no FMUs built is a failure, not a skip
    with ev:
        evaluation = ev.evaluate(genes)
        traj = ev.simulate(genes)
    gap = clearance(traj.time, traj.states, s)
    logbook = [{"gen": g, "nevals": 10, "best": 1e6 / (g + 1), "mean": 2e6 / (g + 1), "note": "x,y"}
               for g in range(5)]
    return s, genes, evaluation, traj, logbook, gap


def write(tmp_path: Path, run_inputs, **extra) -> tuple[Path, dict]:
    s, genes, evaluation, traj, logbook, gap = run_inputs
    folder = new_run_dir(tmp_path / "runs", s.name)
    summary = write_run(folder, s, genes, evaluation, traj, logbook,
                        {"wall_time_s": 2.0, "evaluations": 50, **extra}, gap)
    return folder, summary


def strict_json(text: str):
    def refuse(token):
        raise AssertionError(f"non-JSON token {token} in summary.json")
    return json.loads(text, parse_constant=refuse)


# --------------------------------------------------------------------------- round trip


def test_write_read_round_trip(tmp_path, run_inputs):
    s, genes, evaluation, traj, logbook, gap = run_inputs
    folder, summary = write(tmp_path, run_inputs, extra_key="hello")
    for name in RESULT_FILES:
        assert (folder / name).is_file(), name
    data = read_run(folder)
    assert data.scenario == s
    np.testing.assert_array_equal(data.genes, genes)
    t = data.trajectory
    np.testing.assert_allclose(t.time, traj.time, rtol=1e-15, atol=0)
    np.testing.assert_allclose(t.states, traj.states, rtol=1e-15, atol=0)
    np.testing.assert_allclose(t.forces, traj.forces, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(t.law, traj.law)
    np.testing.assert_array_equal(t.sample, traj.sample)
    np.testing.assert_array_equal(t.saturated, traj.saturated)
    assert data.logbook == logbook
    assert data.summary == summary

    sm = data.summary
    assert sm["fitness"] == {"total": evaluation.total, "tracking": evaluation.tracking,
                             "penalty": evaluation.penalty}
    assert sm["collisions"] == evaluation.collisions
    assert sm["switches"] == evaluation.switches == int(np.count_nonzero(genes[1:] != genes[:-1]))
    assert list(sm["final_state"].values()) == list(evaluation.final_state)
    for i, key in enumerate(("x", "y", "theta")):
        assert sm["final_position_error"][key] == pytest.approx(abs(evaluation.final_state[i] - s.goal_q[i]))
    for i, key in enumerate(("vx", "vy", "omega")):
        assert sm["final_velocity"][key] == pytest.approx(abs(evaluation.final_state[3 + i]))
    assert sm["min_clearance"] == gap.min_clearance
    assert sm["collision_free"] == gap.collision_free
    assert sm["clearance"]["link"] == gap.link
    assert sm["clearance"]["time"] == gap.time
    assert sm["clearance"]["obstacle"] == gap.obstacle
    assert sm["wall_time_s"] == 2.0 and sm["evaluations"] == 50
    assert sm["evaluations_per_second"] == pytest.approx(25.0)
    assert sm["seed"] == s.ga.seed
    assert set(sm["versions"]) == {"sctm_cosim", "fmpy", "numpy", "deap", "python"}
    assert sm["extra_key"] == "hello"


def test_best_sequence_csv_columns(tmp_path, run_inputs):
    s, genes, *_ = run_inputs
    folder, _ = write(tmp_path, run_inputs)
    lines = (folder / "best_sequence.csv").read_text().splitlines()
    assert lines[0] == "gene,t_start,t_end,law"
    assert len(lines) == 1 + s.gene_count
    gene, t0, t1, law = lines[2].split(",")
    assert int(gene) == 1 and float(t0) == pytest.approx(0.032) and float(t1) == pytest.approx(0.064)
    assert int(law) == genes[1]
    header = (folder / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t,x,y,theta,vx,vy,omega,fx,fy,law,saturated")


def test_summary_is_strict_json_with_null_for_non_finite(tmp_path, run_inputs):
    s, genes, evaluation, traj, logbook, _ = run_inputs
    free = s.with_overrides(obstacles=())
    gap = clearance(traj.time, traj.states, free)
    assert math.isinf(gap.min_clearance)
    failed = dataclasses.replace(evaluation, total=math.inf, tracking=math.nan, penalty=-math.inf,
                                 error="FMU failed")
    folder = new_run_dir(tmp_path, "nan")
    summary = write_run(folder, free, genes, failed, traj, None, {"odd": [math.nan, 1.0]}, gap)
    text = (folder / "summary.json").read_text()
    data = strict_json(text)
    assert "NaN" not in text and "Infinity" not in text
    assert data["fitness"] == {"total": None, "tracking": None, "penalty": None}
    assert data["min_clearance"] is None and data["collision_free"] is True
    assert data["odd"] == [None, 1.0]
    assert data["error"] == "FMU failed"
    assert summary == data
    assert read_run(folder).logbook == []


def test_summary_written_last(tmp_path, run_inputs, monkeypatch):
    order = []
    real, real_chunks = results.atomic_write_text, results.atomic_write_chunks
    monkeypatch.setattr(results, "atomic_write_text", lambda p, t: (order.append(Path(p).name), real(p, t)))
    monkeypatch.setattr(results, "atomic_write_chunks",
                        lambda p, c: (order.append(Path(p).name), real_chunks(p, c)))
    write(tmp_path, run_inputs)
    assert order[-1] == "summary.json"
    assert sorted(order) == sorted(RESULT_FILES)


def test_failed_rewrite_leaves_folder_incomplete(tmp_path, run_inputs, monkeypatch):
    s, genes, evaluation, traj, logbook, gap = run_inputs
    folder, _ = write(tmp_path, run_inputs)
    before = (folder / "trajectory.csv").read_bytes()
    real = results._trajectory_csv

    def disk_full_after_one_chunk(tr, rows_per_chunk=10):   # the stream fails part-way
        chunks = real(tr, rows_per_chunk)
        yield next(chunks)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(results, "_trajectory_csv", disk_full_after_one_chunk)
    with pytest.raises(OSError, match="No space"):
        write_run(folder, s, genes, evaluation, traj, logbook, {}, gap)
    assert not (folder / "summary.json").exists()
    assert (folder / "trajectory.csv").read_bytes() == before   # the old file, not a part of the new
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]
    with pytest.raises(RunDirError, match="no summary.json: the run did not finish"):
        read_run(folder)


# --------------------------------------------------------------------------- folders


def test_default_folder_name(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "timestamp", lambda: "20240102-030405")
    folder = new_run_dir(tmp_path / "runs", "case1")
    assert folder == tmp_path / "runs" / "case1-20240102-030405"
    assert folder.is_dir()


def test_two_runs_in_the_same_second_get_different_folders(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "timestamp", lambda: "20240102-030405")
    folders = [new_run_dir(tmp_path, "case1") for _ in range(3)]
    assert [f.name for f in folders] == ["case1-20240102-030405", "case1-20240102-030405-2",
                                         "case1-20240102-030405-3"]
    assert all(f.is_dir() for f in folders)


def test_unpinned_runs_never_share_a_folder(tmp_path):
    folders = {new_run_dir(tmp_path, "case1") for _ in range(5)}
    assert len(folders) == 5


def test_scenario_name_is_made_safe(tmp_path):
    folder = new_run_dir(tmp_path, "../evil name")
    assert folder.parent == tmp_path and "/" not in folder.name and " " not in folder.name


def test_explicit_existing_folder_refused_without_force(tmp_path, run_inputs):
    folder, _ = write(tmp_path, run_inputs)
    with pytest.raises(RunDirExistsError, match="--force.*--out") as info:
        new_run_dir(tmp_path, "case1", name=str(folder))
    assert isinstance(info.value, FileExistsError)
    assert (folder / "summary.json").is_file()  # untouched


def test_explicit_folder_created_when_absent(tmp_path):
    folder = new_run_dir(tmp_path, "case1", name="my/run")
    assert folder == tmp_path / "my" / "run" and folder.is_dir()


def test_force_replaces_known_files_only(tmp_path, run_inputs):
    s, genes, evaluation, traj, logbook, gap = run_inputs
    folder, _ = write(tmp_path, run_inputs)
    (folder / "notes.txt").write_text("mine")
    (folder / "states.png").write_bytes(b"old figure")
    again = new_run_dir(tmp_path, "case1", force=True, name=str(folder))
    assert again == folder
    assert (folder / "notes.txt").read_text() == "mine"
    assert not (folder / "summary.json").exists()
    assert not (folder / "states.png").exists()
    other = genes.copy()
    other[0] = 1 + other[0] % 3
    write_run(folder, s, other, evaluation, traj, None, {}, gap)
    data = read_run(folder)
    np.testing.assert_array_equal(data.genes, other)
    assert data.logbook == []
    assert (folder / "notes.txt").read_text() == "mine"


def test_explicit_path_that_is_a_file_is_refused(tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(RunDirError, match="not a folder"):
        new_run_dir(tmp_path, "case1", force=True, name="file")


# --------------------------------------------------------------------------- reading errors


def test_folder_without_summary_is_incomplete(tmp_path, run_inputs):
    folder, _ = write(tmp_path, run_inputs)
    (folder / "summary.json").unlink()
    with pytest.raises(RunDirError, match="no summary.json: the run did not finish"):
        read_run(folder)


def test_empty_new_folder_is_incomplete(tmp_path):
    folder = new_run_dir(tmp_path, "case1")
    with pytest.raises(RunDirError, match="no summary.json"):
        read_run(folder)


def test_missing_folder_and_missing_file(tmp_path, run_inputs):
    with pytest.raises(RunDirError, match="no such run folder"):
        read_run(tmp_path / "nope")
    folder, _ = write(tmp_path, run_inputs)
    (folder / "trajectory.csv").unlink()
    with pytest.raises(RunDirError, match="missing trajectory.csv"):
        read_run(folder)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN"])
def test_a_non_finite_trajectory_value_is_refused_naming_row_and_column(tmp_path, run_inputs, value):
    """A damaged trajectory.csv (NaN or inf where the FMU never writes one) is refused with
    its row and column, so `plot` does not draw it silently."""
    folder, _ = write(tmp_path, run_inputs)
    path = folder / "trajectory.csv"
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[2] = value          # row 3 of the data, column y
    lines[3] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RunDirError, match=r"trajectory\.csv: row 3 has .* in column y .*damaged"):
        read_run(folder)
    if value == "nan":   # and `plot` refuses it as bad input
        from sctm_cosim import cli
        assert cli.main(["plot", str(folder)]) == cli.EXIT_BAD_INPUT


def test_corrupt_summary_reported(tmp_path, run_inputs):
    folder, _ = write(tmp_path, run_inputs)
    (folder / "summary.json").write_text("{not json")
    with pytest.raises(RunDirError, match="not valid JSON"):
        read_run(folder)


# --------------------------------------------------------------------------- atomic writes


def test_atomic_write_replaces_and_leaves_no_temp_files(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write_text(target, "one")
    atomic_write_text(target, "two ✓")
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert target.read_text(encoding="utf-8") == "two ✓"
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]


def test_known_files_list():
    assert RESULT_FILES[-1] == "summary.json"
    assert set(FIGURE_FILES) == {"states.png", "velocities.png", "xy.png", "fitness.png", "laws.png", "strobe.png"}
