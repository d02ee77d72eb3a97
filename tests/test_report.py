"""Issue #21: report.html holds a run folder in one file: it parses as HTML, embeds every figure of
the folder byte for byte, carries summary.json's numbers and the command that reproduces the run,
and loads nothing from outside."""

from __future__ import annotations

import base64
import json
import shlex
from html.parser import HTMLParser
from pathlib import Path

import pytest

from sctm_cosim.cli import main
from sctm_cosim.report import REPORT_FILE, report_html, reproduce_command
from sctm_cosim.results import RunDirError

from cli_helpers import write_small_scenario

VOID = {"meta", "img", "br", "hr", "link", "input"}


class _Checker(HTMLParser):
    """Collects the images and every tag, and checks that tags nest and close."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.images: list[str] = []
        self.tags: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        if tag == "img":
            self.images.append(dict(attrs)["src"] or "")
        for name, value in attrs:
            assert name not in ("href",) or (value or "").startswith("#"), (tag, name, value)
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag: str) -> None:
        assert self.stack and self.stack[-1] == tag, (tag, self.stack)
        self.stack.pop()

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def parse(text: str) -> _Checker:
    checker = _Checker()
    checker.feed(text)
    checker.close()
    assert checker.stack == [], checker.stack
    return checker


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("rep")
    small = write_small_scenario(folder)
    out = folder / "run"
    assert main(["run", str(small), "--workers", "1", "--generations", "2", "--out", str(out), "--quiet"]) == 0
    return out


def test_every_run_folder_has_a_self_contained_report(run_folder):
    text = (run_folder / REPORT_FILE).read_text()
    page = parse(text)
    assert "script" not in page.tags and "link" not in page.tags   # nothing loaded from elsewhere
    assert "http://" not in text and "https://" not in text
    pngs = sorted(run_folder.glob("*.png"))
    assert len(pngs) >= 5 and (run_folder / "strobe.png") in pngs
    embedded = [base64.b64decode(src.split(",", 1)[1]) for src in page.images if src.startswith("data:image/png")]
    assert sorted(embedded) == sorted(p.read_bytes() for p in pngs)   # every figure, byte for byte
    assert all(src.startswith("data:") for src in page.images)


def test_the_report_carries_the_summary_s_numbers(run_folder):
    summary = json.loads((run_folder / "summary.json").read_text())
    words = " ".join(parse((run_folder / REPORT_FILE).read_text()).text)
    assert f"{summary['fitness']['total']:.6g}" in words
    assert f"{summary['min_clearance']:.6g}" in words
    assert f"{summary['switches']}" in words and "seed" in words
    for v in summary["final_position_error"].values():
        assert f"{v:.6g}" in words
    assert summary["versions"]["sctm_cosim"] in words


def test_the_command_in_the_report_reproduces_the_run(run_folder, tmp_path, capsys):
    summary = json.loads((run_folder / "summary.json").read_text())
    command = reproduce_command(run_folder, summary)
    assert command in " ".join(parse((run_folder / REPORT_FILE).read_text()).text)
    args = shlex.split(command)
    assert args[:2] == ["sctm-cosim", "run"]
    assert main(args[1:] + ["--workers", "1", "--out", str(tmp_path / "again"), "--quiet", "--no-plots"]) == 0
    for name in ("best_sequence.csv", "trajectory.csv"):
        assert (tmp_path / "again" / name).read_bytes() == (run_folder / name).read_bytes()


def test_the_report_command_rewrites_it_and_refuses_what_is_not_a_run(run_folder, tmp_path, capsys):
    (run_folder / REPORT_FILE).unlink()
    assert main(["report", str(run_folder)]) == 0
    assert (run_folder / REPORT_FILE).is_file()
    assert str(run_folder / REPORT_FILE) in capsys.readouterr().out
    with pytest.raises(RunDirError):
        report_html(tmp_path)
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path) in err[0]
    assert not (tmp_path / REPORT_FILE).exists()


def test_a_simulate_folder_has_one_too_with_its_own_command(tmp_path):
    small = write_small_scenario(tmp_path)
    out = tmp_path / "sim"
    assert main(["simulate", str(small), "--law", "2", "--out", str(out), "--quiet"]) == 0
    text = (out / REPORT_FILE).read_text()
    parse(text)
    command = reproduce_command(out, json.loads((out / "summary.json").read_text()))
    assert shlex.split(command)[:2] == ["sctm-cosim", "simulate"] and "--sequence" in command


def test_animate_writes_the_folder_s_animation_and_the_report_embeds_it(run_folder, capsys):
    from PIL import Image

    assert main(["animate", str(run_folder), "--fps", "10", "--speed", "2", "--quiet"]) == 0
    gif = run_folder / "animation.gif"
    with Image.open(gif) as image:
        assert image.n_frames == 17   # 3.2 s at 2 s a second, 10 frames a second, the end included
    text = (run_folder / REPORT_FILE).read_text()
    page = parse(text)
    gifs = [src for src in page.images if src.startswith("data:image/gif;base64,")]
    assert len(gifs) == 1 and base64.b64decode(gifs[0].split(",", 1)[1]) == gif.read_bytes()
    out = capsys.readouterr().out
    assert "animation.gif (17 frames)" in out and REPORT_FILE in out


@pytest.mark.parametrize("case", ["not_a_run", "under_a_file", "fps_zero", "speed_nan", "suffix", "nan_row"])
def test_animate_refuses_bad_input_in_one_line(run_folder, tmp_path, capsys, case):
    import shutil

    folder = run_folder
    out = tmp_path / "a.gif"
    extra: list[str] = []
    if case == "not_a_run":
        folder = tmp_path
    elif case == "under_a_file":
        (tmp_path / "f").write_text("x")
        out = tmp_path / "f" / "a.gif"
    elif case == "fps_zero":
        extra = ["--fps", "0"]
    elif case == "speed_nan":
        extra = ["--speed", "nan"]
    elif case == "suffix":
        out = tmp_path / "a.avi"
    else:   # a damaged copy of the folder: one trajectory value NaN
        folder = tmp_path / "copy"
        shutil.copytree(run_folder, folder)
        rows = (folder / "trajectory.csv").read_text().splitlines()
        cells = rows[5].split(",")
        cells[1] = "nan"
        rows[5] = ",".join(cells)
        (folder / "trajectory.csv").write_text("\n".join(rows) + "\n")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    status = main(["animate", str(folder), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "Traceback" not in err[0], err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before   # nothing half-written
