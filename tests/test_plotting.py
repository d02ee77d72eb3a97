"""Tests for sctm_cosim.plotting: every figure is a real, non-blank PNG from a real trajectory."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from sctm_cosim import plotting
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.geometry import clearance
from sctm_cosim.results import FIGURE_FILES, new_run_dir, write_run
from sctm_cosim.scenario import Scenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def short_scenario(name: str) -> Scenario:
    s = load_scenario(SCENARIOS / f"{name}.toml")
    return s.with_overrides(
        timing=dataclasses.replace(s.timing, t_end=3.2),
        gene_count=100,
        weights=dataclasses.replace(s.weights, switch_sample=160),
    )


@pytest.fixture(scope="module", params=["case1", "case2"])
def sim(request):
    s = short_scenario(request.param)
    genes = np.random.default_rng(11).integers(1, 4, s.gene_count)
    ev = Evaluator(s)   # no FMUs built is a failure, not a skip
    with ev:
        evaluation = ev.evaluate(genes)
        traj = ev.simulate(genes)
        singles = {k: ev.simulate(np.full(s.gene_count, k)) for k in (1, 2, 3)}
    return s, genes, evaluation, traj, singles, clearance(traj.time, traj.states, s)


LOGBOOK = [{"gen": g, "nevals": 20, "best": 5e5 * 0.8 ** g, "mean": 2e6 * 0.9 ** g} for g in range(12)]


def assert_png(path: Path) -> None:
    data = Path(path).read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
    rgb = image[..., :3]
    assert float(rgb.var()) > 1e-3, f"{path} looks blank"
    # more than a frame: a good share of pixels is not white
    assert np.mean(rgb.min(axis=-1) < 0.9) > 0.01


def test_plot_states(tmp_path, sim):
    s, _, _, traj, _, _ = sim
    assert_png(plotting.plot_states(traj, s, tmp_path / "states.png"))


def test_plot_velocities(tmp_path, sim):
    _, _, _, traj, _, _ = sim
    assert_png(plotting.plot_velocities(traj, tmp_path / "velocities.png"))


def test_plot_xy_with_and_without_clearance(tmp_path, sim):
    s, _, _, traj, _, gap = sim
    assert_png(plotting.plot_xy(traj, s, tmp_path / "xy.png", clearance=gap))
    assert_png(plotting.plot_xy(traj, s, tmp_path / "xy_plain.png"))
    assert (tmp_path / "xy.png").read_bytes() != (tmp_path / "xy_plain.png").read_bytes()


def test_plot_xy_without_obstacles(tmp_path, sim):
    s, _, _, traj, _, _ = sim
    free = s.with_overrides(obstacles=())
    gap = clearance(traj.time, traj.states, free)
    assert_png(plotting.plot_xy(traj, free, tmp_path / "xy.png", clearance=gap))


def test_plot_fitness(tmp_path):
    assert_png(plotting.plot_fitness(LOGBOOK, tmp_path / "fitness.png"))
    other = [{"gen": r["gen"], "min": r["best"] * 1.5, "avg": float("inf")} for r in LOGBOOK]
    assert_png(plotting.plot_fitness(LOGBOOK, tmp_path / "two.png", other=other, labels=("paper", "fast")))
    assert_png(plotting.plot_fitness([], tmp_path / "empty.png"))


def test_fitness_history_keys():
    gen, best, mean = plotting.fitness_history([{"generation": 3, "min": 2.0, "avg": 4.0}])
    assert gen.tolist() == [3.0] and best.tolist() == [2.0] and mean.tolist() == [4.0]
    gen, best, mean = plotting.fitness_history([{"best": 1.0}, {"best": 0.5}])
    assert gen.tolist() == [0.0, 1.0] and mean is None


def test_plot_laws(tmp_path, sim):
    s, genes, _, traj, _, _ = sim
    assert_png(plotting.plot_laws(traj, genes, s, tmp_path / "laws.png"))


def test_plot_single_laws(tmp_path, sim):
    s, _, _, _, singles, _ = sim
    assert_png(plotting.plot_single_laws(singles, s, tmp_path / "single.png"))


def test_plot_run_draws_every_figure(tmp_path, sim):
    s, genes, evaluation, traj, _, gap = sim
    folder = new_run_dir(tmp_path, s.name)
    write_run(folder, s, genes, evaluation, traj, LOGBOOK, {}, gap)
    paths = plotting.plot_run(folder)
    assert [p.name for p in paths] == list(FIGURE_FILES)
    for p in paths:
        assert p.parent == folder
        assert_png(p)
    # redrawing is deterministic, byte for byte
    first = {p.name: p.read_bytes() for p in paths}
    plotting.plot_run(folder)
    assert {p.name: p.read_bytes() for p in paths} == first
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_plot_run_without_logbook(tmp_path, sim):
    s, genes, evaluation, traj, _, gap = sim
    folder = new_run_dir(tmp_path, s.name)
    write_run(folder, s, genes, evaluation, traj, None, {}, gap)
    for p in plotting.plot_run(folder):
        assert_png(p)


def test_no_pyplot_state():
    code = ("import sys, sctm_cosim.plotting, sctm_cosim.results; "
            "sys.exit('matplotlib.pyplot' in sys.modules)")
    root = Path(__file__).resolve().parents[1]
    result = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                            env={"PYTHONPATH": str(root), "PATH": ""})
    assert result.returncode == 0, result.stderr
