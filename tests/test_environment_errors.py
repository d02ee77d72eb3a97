"""Issue #20 item 3: what the operating system refuses reaches the user as one line naming the
path and the cause, exit status 2, and no folder that looks complete.

Real conditions where any user can make them (an output path under a file, a name too long, a
device file, a closed stdout, a file that is not an FMU). A read-only folder and a full disk are
injected at the calls that meet them (``os.mkdir``, ``tempfile.mkstemp``, ``os.fsync``) with the
errors the OS gives, because the tests may run as root, which ignores permission bits.
"""

from __future__ import annotations

import csv
import errno
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from sctm_cosim import atomic
from sctm_cosim.cli import main

from cli_helpers import ROOT, run_cli, write_small_scenario


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_small_scenario(tmp_path_factory.mktemp("scen"))


@pytest.fixture(scope="module")
def finished(small: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete run folder (for check and plot)."""
    out = tmp_path_factory.mktemp("done") / "run"
    assert main(["run", str(small), "--workers", "1", "--generations", "1", "--no-plots", "--out", str(out)]) == 0
    return out


def one_line_error(capsys: pytest.CaptureFixture, status: int, *words: str) -> str:
    """The command failed with exit status 2 and said why in one line (no traceback)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2, err
    assert err and "Traceback" not in "\n".join(err), err
    line = err[-1]
    assert line.startswith("sctm-cosim "), err
    for w in words:
        assert w in line, (w, line)
    return line


def looks_complete(folder: Path) -> bool:
    return (folder / "summary.json").exists()


# --------------------------------------------------------------------------- real conditions

COMMANDS_WRITING_A_FOLDER = [
    ("run", ["--workers", "1", "--generations", "1", "--no-plots"]),
    ("simulate", ["--law", "1"]),
]


@pytest.mark.parametrize("command, extra", COMMANDS_WRITING_A_FOLDER, ids=[c for c, _ in COMMANDS_WRITING_A_FOLDER])
def test_an_output_path_under_a_file(small, tmp_path, capsys, command, extra):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    status = main([command, str(small), *extra, "--out", str(blocker / "run")])
    one_line_error(capsys, status, str(blocker), "Not a directory")


@pytest.mark.parametrize("command, extra", COMMANDS_WRITING_A_FOLDER, ids=[c for c, _ in COMMANDS_WRITING_A_FOLDER])
def test_a_file_name_too_long(small, tmp_path, capsys, command, extra):
    status = main([command, str(small), *extra, "--out", str(tmp_path / ("r" * 300))])
    one_line_error(capsys, status, "File name too long")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/null", "/dev/urandom"])
def test_a_device_file_as_scenario_or_sequence(small, tmp_path, capsys, device):
    """Read forever before: refused at once as not a regular file."""
    one_line_error(capsys, main(["run", device, "--out", str(tmp_path / "r")]), device, "not a regular file")
    one_line_error(capsys, main(["simulate", str(small), "--sequence", device, "--out", str(tmp_path / "s")]),
                   device, "not a regular file")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["99999999999999999999999", "-99999999999999999999999", "1e400", "3.5"])
def test_a_sequence_value_no_integer_holds(small, tmp_path, capsys, value):
    seq = tmp_path / "seq.txt"
    seq.write_text("\n".join([value] + ["1"] * 99) + "\n")
    one_line_error(capsys, main(["simulate", str(small), "--sequence", str(seq), "--out", str(tmp_path / "s")]),
                   "whole number")
    assert not (tmp_path / "s").exists()


def test_a_scenario_file_too_large_is_not_read(tmp_path, capsys):
    big = tmp_path / "big.toml"
    with big.open("wb") as handle:
        handle.truncate(2 << 20)   # sparse: 2 MiB of zeros
    one_line_error(capsys, main(["run", str(big), "--out", str(tmp_path / "r")]), "is not a scenario file")


@pytest.mark.parametrize("what", ["text", "empty", "folder_is_a_file"])
def test_the_fmu_folder_holds_no_fmu(small, tmp_path, what):
    """SCTM_COSIM_FMU_DIR at a file, or at a folder whose PPRSCTM.fmu is not one."""
    if what == "folder_is_a_file":
        target = tmp_path / "not_a_folder"
        target.write_text("x")
    else:
        target = tmp_path / "fmus"
        target.mkdir()
        (target / "PPRSCTM.fmu").write_text("" if what == "empty" else "not a zip file\n")
    env = {**os.environ, "SCTM_COSIM_FMU_DIR": str(target)}
    r = subprocess.run([sys.executable, "-m", "sctm_cosim.cli", "simulate", str(small), "--law", "1",
                        "--out", str(tmp_path / "s")], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120, env={**env, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert str(target) in r.stderr and ("not a usable FMU" in r.stderr or "is missing" in r.stderr), r.stderr
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("command", ["profiles", "export-fmu", "simulate"])
def test_stdout_closed_before_the_output(small, tmp_path, command):
    """`sctm-cosim profiles | true`: the reader is gone before anything is written."""
    args = {"profiles": ["profiles"], "export-fmu": ["export-fmu", str(tmp_path / "fmus")],
            "simulate": ["simulate", str(small), "--law", "1", "--out", str(tmp_path / "s")]}[command]
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        r = subprocess.run([sys.executable, "-m", "sctm_cosim.cli", *args], cwd=tmp_path, stdout=write_end,
                           stderr=subprocess.PIPE, text=True, timeout=300,
                           env={**os.environ, "PYTHONPATH": str(ROOT)})
    finally:
        os.close(write_end)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [f"sctm-cosim {command}: error: stdout was closed before the "
                                             "output was written"], r.stderr


# --------------------------------------------------------------------------- injected conditions

def _read_only(monkeypatch: pytest.MonkeyPatch, root: Path) -> None:
    """Under ``root`` nothing can be created, as on a read-only file system."""
    real_mkdir, real_mkstemp = os.mkdir, tempfile.mkstemp

    def mkdir(path, *a, **k):
        if str(path).startswith(str(root)):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real_mkdir(path, *a, **k)

    def mkstemp(*a, dir=None, **k):
        if dir is not None and str(dir).startswith(str(root)):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(dir))
        return real_mkstemp(*a, dir=dir, **k)

    monkeypatch.setattr(os, "mkdir", mkdir)
    monkeypatch.setattr(atomic.tempfile, "mkstemp", mkstemp)


def _disk_full(monkeypatch: pytest.MonkeyPatch, after: int = 0) -> None:
    """Every atomic write fails with ENOSPC at its fsync after ``after`` successful fsyncs (two a
    write: the file's and its folder's)."""
    real = atomic.os.fsync
    left = [after]

    def fsync(fd):
        if left[0] <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        left[0] -= 1
        return real(fd)

    monkeypatch.setattr(atomic.os, "fsync", fsync)


def test_read_only_folder_for_every_command_that_writes(small, finished, tmp_path, capsys, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    _read_only(monkeypatch, tmp_path)
    cases = [
        ["run", str(small), "--workers", "1", "--generations", "1", "--out", str(ro / "run")],
        ["simulate", str(small), "--law", "all", "--out", str(ro / "sim")],
        ["export-fmu", str(ro / "fmus")],
    ]
    for argv in cases:
        one_line_error(capsys, main(argv), str(ro), "Read-only file system")
    assert list(ro.iterdir()) == []
    _read_only(monkeypatch, finished)   # plot and check write into the run folder itself
    for argv in (["plot", str(finished)], ["check", str(finished)]):
        one_line_error(capsys, main(argv), str(finished), "Read-only file system")
    assert looks_complete(finished)


def test_a_full_disk_while_a_run_writes_its_results_loses_nothing(small, tmp_path, capsys, monkeypatch):
    """The GA's result stays in the checkpoint; the printed command writes the results after
    space is freed, and they are the ones an undisturbed run writes."""
    out, whole = tmp_path / "run", tmp_path / "whole"
    args = ["--workers", "1", "--generations", "2", "--no-plots"]
    assert main(["run", str(small), *args, "--out", str(whole)]) == 0
    capsys.readouterr()
    _disk_full(monkeypatch, after=6)   # the checkpoints of generations 0, 1, 2 (file and folder), then nothing
    line = one_line_error(capsys, main(["run", str(small), *args, "--out", str(out)]),
                          "No space left on device", "--resume")
    assert not looks_complete(out) and (out / "checkpoint.pkl").is_file()
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    monkeypatch.undo()
    resume = line.split("write them with: ", 1)[1].split()
    assert resume[:2] == ["sctm-cosim", "run"]
    assert main(resume[1:] + ["--no-plots"]) == 0
    for name in ("best_sequence.csv", "trajectory.csv"):
        assert (out / name).read_bytes() == (whole / name).read_bytes(), name
    assert _without_wall(out / "logbook.csv") == _without_wall(whole / "logbook.csv")


def _without_wall(path: Path) -> list[dict]:
    """The logbook's rows without their wall time, the one column that differs between runs."""
    with path.open(newline="") as handle:
        return [{k: v for k, v in row.items() if k != "wall"} for row in csv.DictReader(handle)]


@pytest.mark.parametrize("after", [0, 2])
def test_a_full_disk_during_the_run_keeps_what_is_complete(small, tmp_path, capsys, monkeypatch, after):
    """ENOSPC at the first or second checkpoint: one line, and no folder that looks complete."""
    out = tmp_path / "run"
    _disk_full(monkeypatch, after=after)
    one_line_error(capsys, main(["run", str(small), "--workers", "1", "--generations", "2", "--out", str(out)]),
                   "No space left on device")
    assert not looks_complete(out)
    assert not out.exists() or not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_a_full_disk_for_simulate_and_plot(small, finished, tmp_path, capsys, monkeypatch):
    _disk_full(monkeypatch)
    one_line_error(capsys, main(["simulate", str(small), "--law", "2", "--out", str(tmp_path / "s")]),
                   "No space left on device")
    assert not (tmp_path / "s").exists()   # nothing that blocks the same command later
    before = {p.name: p.read_bytes() for p in finished.iterdir() if p.suffix == ".png"}
    one_line_error(capsys, main(["plot", str(finished)]), "No space left on device")
    assert {p.name: p.read_bytes() for p in finished.iterdir() if p.suffix == ".png"} == before


def test_the_cli_subprocess_gives_the_same_one_line(tmp_path):
    """The command as a user runs it behaves like main(): exit 2, one line, no traceback."""
    blocker = tmp_path / "f"
    blocker.write_text("x")
    r = run_cli("export-fmu", str(blocker / "fmus"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sctm-cosim export-fmu: error: "), r.stderr
    assert str(blocker) in lines[0] and "Not a directory" in lines[0], r.stderr
