"""Studies (issue #17): study files checked before anything runs, the same study.csv from every
back-end and after an interruption, and a real Dask cluster that loses a worker mid-run."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli_helpers import ROOT, run_cli, write_small_scenario
from sctm_cosim.study import StudyError, load_study, run_study
from sctm_cosim.study.table import read_table, without_wall

STUDY = """
name = "mini"
scenario = "small.toml"
profile = "paper"
generations = {generations}
seeds = [1, 2]

[set]
penalty.zeta = 1000.0

[[axis]]
field = "penalty.margin"
values = [0.05, 0.1]
"""


def _write(folder: Path, text: str, name: str = "study.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def study_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("study")
    write_small_scenario(folder)
    return _write(folder, STUDY.format(generations=3))


@pytest.fixture(scope="module")
def serial_rows(study_file: Path, tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, str]]:
    out = tmp_path_factory.mktemp("serial") / "out"
    outcome = run_study(load_study(study_file), out, plots=False)
    assert outcome.finished and outcome.complete == 4
    assert (out / "study.json").is_file()
    return without_wall(read_table(out / "study.csv")[1])


def test_the_table_has_one_complete_row_per_point_and_seed(serial_rows: list[dict[str, str]]):
    assert [(r["point"], r["seed"], r["penalty.margin"]) for r in serial_rows] == [
        ("0", "1", "0.05"), ("0", "2", "0.05"), ("1", "1", "0.1"), ("1", "2", "0.1")]
    for r in serial_rows:
        assert r["status"] == "done" and math.isfinite(float(r["fitness"]))
        assert float(r["fitness"]) == pytest.approx(float(r["tracking"]) + float(r["penalty"]), rel=1e-12)
    assert serial_rows[0]["fitness"] != serial_rows[1]["fitness"]   # the seed matters


def test_each_run_is_the_run_command_of_its_point(study_file: Path, serial_rows: list[dict[str, str]],
                                                  tmp_path: Path):
    """A point rerun alone with `sctm-cosim run` on the study folder's point scenario gives its row."""
    import json

    study = load_study(study_file)
    point = study.points[1]
    scenario = tmp_path / "p001.toml"
    scenario.write_text(point.scenario.to_toml())
    assert point.scenario.penalty.margin == 0.1 and point.scenario.penalty.zeta == 1000.0
    res = run_cli("run", str(scenario), "--out", str(tmp_path / "alone"), "--seed", "2", "--profile", "paper",
                  "--generations", "3", "--workers", "1", "--no-plots", "-q", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "alone" / "summary.json").read_text())
    assert repr(summary["fitness"]["total"]) == serial_rows[3]["fitness"]


@pytest.mark.parametrize("backend", [{"workers": 2}, {"dask_local": 2}])
def test_pool_and_local_dask_give_the_serial_table(study_file: Path, serial_rows: list[dict[str, str]],
                                                   tmp_path: Path, backend: dict[str, int]):
    outcome = run_study(load_study(study_file), tmp_path / "out", plots=False, **backend)
    assert outcome.finished
    assert without_wall(read_table(tmp_path / "out" / "study.csv")[1]) == serial_rows


@pytest.mark.parametrize("workers", ["1", "2"])
def test_an_interrupted_study_resumes_to_the_same_table(study_file: Path, serial_rows: list[dict[str, str]],
                                                        tmp_path: Path, workers: str):
    """SIGINT to the study's process alone (a pool's runs are interrupted by the study itself)."""
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    proc = subprocess.Popen([sys.executable, "-m", "sctm_cosim", "study", str(study_file), "--out", str(out),
                             "--no-plots", "--workers", workers], env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("runs/*/summary.json")) and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the study finished before the interruption landed")   # a very fast machine
    assert proc.returncode == 130, err
    assert f"--out {out} --resume" in err
    assert not (out / "study.json").exists()
    again = run_cli("study", str(study_file), "--out", str(out), "--no-plots", cwd=tmp_path)
    assert again.returncode == 2 and "--resume" in again.stderr   # nothing is overwritten
    done = run_cli("study", str(study_file), "--out", str(out), "--resume", "--no-plots", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert without_wall(read_table(out / "study.csv")[1]) == serial_rows


def test_resume_refuses_a_changed_study(study_file: Path, tmp_path: Path):
    out = tmp_path / "out"
    run_study(load_study(study_file), out, plots=False)
    changed = _write(study_file.parent, STUDY.format(generations=3).replace("0.05, 0.1", "0.05, 0.2"),
                     "changed.toml")
    with pytest.raises(StudyError, match="axes differ"):
        run_study(load_study(changed), out, resume=True, plots=False)
    base = (study_file.parent / "small.toml").read_text().replace("zeta = 10000.0", "zeta = 20000.0")
    _write(tmp_path, base, "small.toml")   # the same study file over another base scenario
    moved = _write(tmp_path, STUDY.format(generations=3).replace("[set]\npenalty.zeta = 1000.0\n", ""))
    run_study(load_study(moved), tmp_path / "out2", plots=False, workers=2)
    _write(tmp_path, base.replace("zeta = 20000.0", "zeta = 30000.0"), "small.toml")
    with pytest.raises(StudyError, match="point p000 .*changed since"):
        run_study(load_study(moved), tmp_path / "out2", resume=True, plots=False)


def _dask_process(*args: str, env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "distributed.cli." + args[0], *args[1:]], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def test_a_real_cluster_survives_a_killed_worker(tmp_path: Path, serial_rows: list[dict[str, str]],
                                                 study_file: Path):
    """`dask scheduler` and two `dask worker` processes; one worker is SIGKILLed during a run; every
    run completes once, and the table is the serial study's."""
    from distributed import Client

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    sched_file = tmp_path / "scheduler.json"
    procs = [_dask_process("dask_scheduler", "--scheduler-file", str(sched_file), "--port", "0",
                           "--no-dashboard", env=env)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        for _ in range(2):
            procs.append(_dask_process("dask_worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                                       "--no-nanny", "--no-dashboard", env=env))
        with Client(scheduler_file=str(sched_file), timeout="60s") as client:
            client.wait_for_workers(2, timeout=60)
            address = client.scheduler.address
        slow = _write(study_file.parent, STUDY.format(generations=12), "slow.toml")
        out = tmp_path / "out"
        proc = subprocess.Popen([sys.executable, "-m", "sctm_cosim", "study", str(slow), "--out", str(out),
                                 "--dask-scheduler", address, "--no-plots", "-q"], env=env,
                                stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 120
        while not list(out.glob("runs/*/checkpoint.pkl")) and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.3)
        os.kill(procs[1].pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
        assert procs[1].wait(timeout=10) == -signal.SIGKILL
        rows = read_table(out / "study.csv")[1]
        assert sorted((r["point"], r["seed"]) for r in rows) == [("0", "1"), ("0", "2"), ("1", "1"), ("1", "2")]
        reference = run_study(load_study(slow), tmp_path / "serial", plots=False)
        assert reference.finished
        assert without_wall(rows) == without_wall(read_table(tmp_path / "serial" / "study.csv")[1])
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_figures_and_the_completion_mark(study_file: Path, tmp_path: Path):
    """A start-pose axis gives the start map, a parameter axis its own figure; plot-study redraws
    them from the folder alone; study.json counts what study.csv holds."""
    import json

    text = STUDY.format(generations=1).replace('seeds = [1, 2]', 'seeds = [3]') + \
        '\n[[axis]]\nfield = "initial.q[0]"\nvalues = [0.5, 0.6]\n'
    path = _write(study_file.parent, text, "figures.toml")
    out = tmp_path / "out"
    assert run_study(load_study(path), out).finished
    figures = sorted(p.name for p in out.glob("study_*.png"))
    assert figures == ["study_penalty_margin.png", "study_start_poses.png"]
    summary = json.loads((out / "study.json").read_text())
    rows = read_table(out / "study.csv")[1]
    assert summary["runs"] == len(rows) == 4 and sorted(summary["figures"]) == figures
    assert summary["successes"] == sum(r["success"] == "true" for r in rows)
    for f in figures:
        (out / f).unlink()
    res = run_cli("plot-study", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in out.glob("study_*.png")) == figures
    assert all((out / f).stat().st_size > 10_000 for f in figures)
    bad = run_cli("plot-study", str(tmp_path), cwd=tmp_path)
    assert bad.returncode == 2 and "not a study folder" in bad.stderr
