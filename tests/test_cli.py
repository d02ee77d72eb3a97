"""The sctm-cosim command line end to end, in subprocesses, on a reduced scenario."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from cli_helpers import run_cli as cli, write_small_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RUN_FILES = ["scenario.toml", "summary.json", "best_sequence.csv", "trajectory.csv", "logbook.csv",
             "states.png", "velocities.png", "xy.png", "fitness.png", "laws.png"]


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """case1 cut to 3.2 s, 100 genes, population 12: a run takes a second."""
    return write_small_scenario(tmp_path_factory.mktemp("scen"))


def test_run_writes_every_result_file(small: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = cli("run", str(small), "--workers", "1", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name in RUN_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "small"
    assert summary["seed"] == 1
    assert summary["evaluations"] == 12 + 3 * (12 - 4)    # gen 0, then 3 generations; elites not re-evaluated
    assert summary["fitness"]["total"] > 0
    logbook = (out / "logbook.csv").read_text().splitlines()
    assert logbook[0].startswith("gen,") and len(logbook) == 1 + 4   # header, gen 0..3
    assert "results in" in r.stdout


def test_default_run_folder_is_new_each_time(small: Path, tmp_path: Path) -> None:
    a = cli("run", str(small), "--workers", "1", "--generations", "1", "--no-plots", cwd=tmp_path)
    b = cli("run", str(small), "--workers", "1", "--generations", "1", "--no-plots", cwd=tmp_path)
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    runs = sorted((tmp_path / "runs").iterdir())
    assert len(runs) == 2 and all((d / "summary.json").is_file() for d in runs)


def test_existing_folder_is_refused_without_force(small: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert cli("run", str(small), "--workers", "1", "--out", str(out), "--no-plots", cwd=tmp_path).returncode == 0
    before = (out / "summary.json").read_bytes()
    r = cli("run", str(small), "--workers", "1", "--out", str(out), "--seed", "5", cwd=tmp_path)
    assert r.returncode == 2
    assert "--force" in r.stderr
    assert (out / "summary.json").read_bytes() == before
    r = cli("run", str(small), "--workers", "1", "--out", str(out), "--seed", "5", "--force", "--no-plots",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["seed"] == 5


def test_resume_continues_to_the_uninterrupted_result(small: Path, tmp_path: Path) -> None:
    """A shorter run extended by --resume --generations: a feature of the generation-based
    profiles (an "sctm" run's budget is fixed by its generations, so it cannot be extended).
    The resume names no profile: it comes from the checkpoint."""
    paper = ("--profile", "paper")
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert cli("run", str(small), "--workers", "1", *paper, "--out", str(whole), "--no-plots", cwd=tmp_path).returncode == 0
    r = cli("run", str(small), "--workers", "1", *paper, "--out", str(part), "--generations", "1", "--no-plots",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = cli("run", str(small), "--workers", "1", "--out", str(part), "--resume", "--generations", "3", "--no-plots",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    a = json.loads((whole / "summary.json").read_text())
    b = json.loads((part / "summary.json").read_text())
    assert a["fitness"] == b["fitness"]
    assert b["evaluations"] == a["evaluations"] and b["resumed"]["from_generation"] == 1
    assert 0 < b["resumed"]["evaluations"] < b["evaluations"]
    assert b["wall_time_s"] > b["resumed"]["wall_time_s"] > 0
    assert (whole / "best_sequence.csv").read_text() == (part / "best_sequence.csv").read_text()


@pytest.mark.parametrize("profile", ["paper", "quick"])
def test_resume_without_generations_keeps_those_the_run_started_with(small: Path, tmp_path: Path,
                                                                       profile: str) -> None:
    """The resume command a run prints names neither --profile nor --generations: a `paper` or
    `quick` run of 2 generations (the scenario says 3) resumes from its last checkpoint as the
    2-generation run it was, the same result as a fresh one, and the summary says so."""
    out, fresh = tmp_path / "run", tmp_path / "fresh"
    args = ("--workers", "1", "--profile", profile, "--generations", "2", "--no-plots")
    assert cli("run", str(small), *args, "--out", str(out), cwd=tmp_path).returncode == 0
    assert cli("run", str(small), *args, "--out", str(fresh), cwd=tmp_path).returncode == 0
    r = cli("run", str(small), "--out", str(out), "--resume", "--no-plots", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, fresh))
    assert a["generations"] == b["generations"] and a["profile"] == profile
    assert a["fitness"] == b["fitness"] and a["evaluations"] == b["evaluations"]
    assert (out / "best_sequence.csv").read_text() == (fresh / "best_sequence.csv").read_text()


def test_the_printed_resume_command_gives_the_uninterrupted_result(small: Path, tmp_path: Path) -> None:
    """A `paper` run of 150 generations with --seed 9, stopped by SIGINT once it has a
    checkpoint, prints a resume command; run exactly as printed it ends as the uninterrupted
    run with the same settings (generations, profile and seed all come from the checkpoint)."""
    import os
    import shlex
    import signal
    import subprocess
    import sys
    import time

    from cli_helpers import ROOT as CHECKOUT

    out, whole = tmp_path / "run", tmp_path / "whole"
    args = ["--workers", "1", "--profile", "paper", "--generations", "150", "--seed", "9", "--no-plots", "--quiet"]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(CHECKOUT), os.environ.get("PYTHONPATH")])))
    p = subprocess.Popen([sys.executable, "-m", "sctm_cosim.cli", "run", str(small), *args, "--out", str(out)],
                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    def checkpoint() -> tuple[int, int] | None:
        try:
            st = (out / "checkpoint.pkl").stat()
        except FileNotFoundError:
            return None
        return st.st_ino, st.st_mtime_ns

    # SIGINT once the checkpoint has been written a second time (after generation 1), so the
    # resume starts mid-run whenever the signal lands; the first write is generation 0's
    deadline, first = time.monotonic() + 60, None
    while p.poll() is None and time.monotonic() < deadline:
        now = checkpoint()
        first = first or now
        if now is not None and now != first:
            break
        time.sleep(0.005)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, f"the run was not interrupted (exit {p.returncode}): {err}"
    printed = [line for line in err.splitlines() if line.startswith("resume with: ")]
    assert len(printed) == 1, err
    command = shlex.split(printed[0][len("resume with: "):])
    assert command[:2] == ["sctm-cosim", "run"] and "--resume" in command
    r = cli(*command[1:], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert cli("run", str(small), *args, "--out", str(whole), cwd=tmp_path).returncode == 0
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, whole))
    assert a["resumed"] is not None and 0 < a["resumed"]["from_generation"] < 150
    assert (a["generations"], a["profile"], a["seed"], a["fitness"], a["evaluations"]) == \
        (b["generations"], b["profile"], b["seed"], b["fitness"], b["evaluations"])
    assert (out / "best_sequence.csv").read_text() == (whole / "best_sequence.csv").read_text()


def test_resume_of_an_sctm_run_keeps_its_generations(small: Path, tmp_path: Path) -> None:
    """The resume command the CLI prints has no --generations: an "sctm" run started with
    --generations 3 resumes (here: its finished checkpoint) as a 3-generation run."""
    out = tmp_path / "run"
    r = cli("run", str(small), "--workers", "1", "--out", str(out), "--generations", "3", "--no-plots", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    before = json.loads((out / "summary.json").read_text())
    r = cli("run", str(small), "--workers", "1", "--out", str(out), "--resume", "--no-plots", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    after = json.loads((out / "summary.json").read_text())
    assert after["fitness"] == before["fitness"] and after["generations"] == 3 and after["profile"] == "sctm"
    # the whole run's time and rate, not the resumed call's (which had nothing left to do)
    logged = sum(float(row["wall"]) for row in csv.DictReader((out / "logbook.csv").open()))
    assert before["resumed"] is None
    assert after["resumed"]["from_generation"] == 3 and after["resumed"]["evaluations"] == 0
    assert after["evaluations"] == before["evaluations"]
    assert after["wall_time_s"] >= logged > 0
    assert after["evaluations_per_second"] <= after["evaluations"] / logged


@pytest.mark.parametrize("damage", ["truncate", "garbage", "missing"])
def test_resume_refuses_a_bad_checkpoint(small: Path, tmp_path: Path, damage: str) -> None:
    out = tmp_path / "run"
    assert cli("run", str(small), "--workers", "1", "--out", str(out), "--generations", "1", "--no-plots",
               cwd=tmp_path).returncode == 0
    ck = out / "checkpoint.pkl"
    if damage == "truncate":
        ck.write_bytes(ck.read_bytes()[:50])
    elif damage == "garbage":
        ck.write_bytes(b"not a checkpoint at all" * 10)
    else:
        ck.unlink()
    r = cli("run", str(small), "--workers", "1", "--out", str(out), "--resume", cwd=tmp_path)
    assert r.returncode == 2
    assert "checkpoint" in r.stderr.lower() and "Traceback" not in r.stderr


def test_simulate_single_law_and_all_laws(tmp_path: Path) -> None:
    psc = ROOT / "scenarios" / "psc.toml"
    r = cli("simulate", str(psc), "--law", "1", "--out", str(tmp_path / "one"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "one" / "summary.json").read_text())
    assert summary["switches"] == 0
    # law 1 servoes x and y: both at the goal, theta is not controlled
    assert summary["final_position_error"]["x"] < 1e-3 and summary["final_position_error"]["y"] < 1e-3
    assert summary["final_position_error"]["theta"] > 0.1
    r = cli("simulate", str(psc), "--law", "all", "--out", str(tmp_path / "all"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "all" / "single_laws.png").stat().st_size > 0
    assert len((tmp_path / "all" / "single_laws.csv").read_text().splitlines()) == 4


def test_simulate_a_sequence_file_and_bad_input(small: Path, tmp_path: Path) -> None:
    seq = tmp_path / "seq.txt"
    seq.write_text("\n".join(["1"] * 50 + ["3"] * 50))
    r = cli("simulate", str(small), "--sequence", str(seq), "--out", str(tmp_path / "s"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "s" / "summary.json").read_text())["switches"] == 1
    for bad, words in [("7", "law"), ("x", "law")]:
        r = cli("simulate", str(small), "--law", bad, "--out", str(tmp_path / f"b{bad}"), cwd=tmp_path)
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr
    seq.write_text("1\n2\n")
    r = cli("simulate", str(small), "--sequence", str(seq), "--out", str(tmp_path / "c"), cwd=tmp_path)
    assert r.returncode == 2 and "2 genes" in r.stderr


def test_plot_redraws_figures(small: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert cli("run", str(small), "--workers", "1", "--out", str(out), "--no-plots", cwd=tmp_path).returncode == 0
    assert not (out / "xy.png").exists()
    r = cli("plot", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ["states.png", "velocities.png", "xy.png", "fitness.png", "laws.png"]:
        assert (out / name).stat().st_size > 0
    r = cli("plot", str(tmp_path / "nothing-here"), cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_export_fmu(tmp_path: Path) -> None:
    r = cli("export-fmu", str(tmp_path / "fmus"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    from fmpy.validation import validate_fmu

    for name in ["PPRPlant.fmu", "PPRSCTM.fmu", "PPRController.fmu"]:
        assert validate_fmu(str(tmp_path / "fmus" / name)) == []
    r = cli("export-fmu", str(tmp_path / "fmus"), cwd=tmp_path)
    assert r.returncode == 2 and "--force" in r.stderr
    assert cli("export-fmu", str(tmp_path / "fmus"), "--force", cwd=tmp_path).returncode == 0


@pytest.mark.parametrize("bad", sorted((ROOT / "tests" / "data" / "bad_scenarios").glob("*.toml"))[:12],
                         ids=lambda p: p.stem)
def test_bad_scenario_gives_a_clear_error(bad: Path, tmp_path: Path) -> None:
    r = cli("run", str(bad), "--workers", "1", "--out", str(tmp_path / "x"), cwd=tmp_path)
    assert r.returncode == 2
    assert bad.name in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("command", ["run", "simulate", "simulate --sequence"])
def test_force_never_deletes_the_commands_input(small: Path, tmp_path: Path, command: str) -> None:
    """A scenario (or sequence) file that is one of the --out folder's result files, here the
    folder's own scenario.toml or best_sequence.csv, is the command's input: --force refuses
    (exit 2, naming the file) and deletes nothing (issue #20 item 5)."""
    out = tmp_path / "run"
    assert cli("run", str(small), "--workers", "1", "--generations", "1", "--out", str(out), "--no-plots",
               cwd=tmp_path).returncode == 0
    scenario, sequence = out / "scenario.toml", out / "best_sequence.csv"
    scenario.write_text("# a user's own comment\n" + scenario.read_text())
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    args = {"run": ["run", str(scenario), "--workers", "1", "--generations", "1"],
            "simulate": ["simulate", str(scenario), "--law", "1"],
            "simulate --sequence": ["simulate", str(small), "--sequence", str(sequence)]}[command]
    r = cli(*args, "--out", str(out), "--force", cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "--force would delete" in r.stderr and "an input of this command" in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


@pytest.mark.parametrize("bad", [("--workers", "-1"), ("--workers", "100000"), ("--dask-local", "0"),
                                 ("--dask-local", "100000"), ("--seed", "-1"), ("--generations", "-5"),
                                 ("--profile", "nope"), ("--dask-scheduler", "tcp://127.0.0.1:1")])
def test_a_refused_run_creates_no_folder(small: Path, tmp_path: Path, bad: tuple[str, str],
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """Every argument is checked before the run folder exists, and a run that cannot start (an
    unreachable Dask scheduler: one line, exit 2) removes the folder it made, so the corrected
    command then runs without --force (issue #20 item 4)."""
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "1s")
    out = tmp_path / "run"
    r = cli("run", str(small), "--out", str(out), "--no-plots", *bad, cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and r.stderr.strip().splitlines()[-1].startswith("sctm-cosim run: error:")
    assert not out.exists()
    r = cli("run", str(small), "--workers", "1", "--generations", "1", "--out", str(out), "--no-plots", cwd=tmp_path)
    assert r.returncode == 0, r.stderr


def test_a_re_sorted_sequence_file_is_refused(small: Path, tmp_path: Path) -> None:
    """best_sequence.csv's `gene` column says where each law goes: rows out of gene order are
    refused (exit 2, naming the row) instead of silently giving another sequence (issue #20 item 11)."""
    out = tmp_path / "run"
    assert cli("run", str(small), "--workers", "1", "--generations", "1", "--out", str(out), "--no-plots",
               cwd=tmp_path).returncode == 0
    lines = (out / "best_sequence.csv").read_text().splitlines()
    swapped = tmp_path / "swapped.csv"
    swapped.write_text("\n".join([lines[0], lines[2], lines[1], *lines[3:]]) + "\n")
    r = cli("simulate", str(small), "--sequence", str(swapped), "--out", str(tmp_path / "sim"), cwd=tmp_path)
    assert r.returncode == 2 and "row 1 has gene '1', expected 0" in r.stderr, r.stderr
    assert not (tmp_path / "sim").exists()
    r = cli("simulate", str(small), "--sequence", str(out / "best_sequence.csv"), "--out", str(tmp_path / "sim"),
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
