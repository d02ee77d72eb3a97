"""Tests for sctm_cosim.animation: what is drawn where and when, the GIF's frames and clock, bad input."""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from PIL import Image

from sctm_cosim import animation
from sctm_cosim.animation import MAX_FRAMES, MAX_GIF_FRAMES, animate, build_scene, frame_times
from sctm_cosim.robot_view import LAW_COLORS, draw_strobe, law_label, strobe_figure
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.geometry import clearance
from sctm_cosim.results import RunDirError, read_run, write_run
from sctm_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]   # conftest.py puts this checkout first on the path
T_END = 3.2


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A complete run folder: case1 cut to 3.2 s and 100 genes, random laws 1..3 (many switches)."""
    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    s = s.with_overrides(name="anim", timing=dataclasses.replace(s.timing, t_end=T_END), gene_count=100,
                         weights=dataclasses.replace(s.weights, switch_sample=160))
    genes = np.random.default_rng(7).integers(1, 4, s.gene_count)
    with Evaluator(s) as ev:   # no FMUs built is a failure, not a skip
        evaluation = ev.evaluate(genes)
        traj = ev.simulate(genes)
    folder = tmp_path_factory.mktemp("run")
    write_run(folder, s, genes, evaluation, traj, None, {}, clearance(traj.time, traj.states, s))
    return folder


@pytest.fixture(scope="module")
def run(run_dir):
    return read_run(run_dir)


def interp_state(traj, t: float) -> np.ndarray:
    """The state at t, linear between the two rows around it (the test's own reference)."""
    k = int(np.searchsorted(traj.time, t, side="right"))   # traj.time[k - 1] <= t < traj.time[k]
    t0, t1 = traj.time[k - 1], traj.time[k]
    w = (t - t0) / (t1 - t0)
    return (1 - w) * traj.states[k - 1] + w * traj.states[k]


def edge_angle(vertices: np.ndarray) -> float:
    """The direction of a polygon's first edge."""
    d = vertices[1] - vertices[0]
    return math.atan2(d[1], d[0])


def listing(folder: Path) -> list[str]:
    return sorted(os.listdir(folder))


# --------------------------------------------------------------------------- the GIF


@pytest.mark.parametrize("fps, speed, frames", [(10, 2.0, 17), (20, 1.5, 44)])
def test_gif_frames_and_clock_follow_fps_and_speed(tmp_path, run_dir, fps, speed, frames):
    """One frame per speed / fps simulated seconds, the last at t_end; each shown 1 / fps s."""
    calls = []
    result = animate(run_dir, tmp_path / "run.gif", fps=fps, speed=speed, progress=lambda d, n: calls.append((d, n)))
    assert result.path == tmp_path / "run.gif" and result.frames == frames
    step = speed / fps
    assert (frames - 2) * step < T_END <= (frames - 1) * step + 1e-9   # 3.2 s: 17 x 0.2 s, or 43 x 0.075 s + the end
    times = frame_times(0.0, T_END, fps, speed)
    assert len(times) == frames and times[-1] == T_END and np.allclose(np.diff(times[:-1]), step)
    assert calls == [(k, frames) for k in range(1, frames + 1)]
    with Image.open(tmp_path / "run.gif") as gif:
        assert gif.size == (480, 480)
        assert gif.n_frames == frames
        durations = []
        for k in range(gif.n_frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
    assert durations == [1000 / fps] * frames                  # 100 ms or 50 ms: exact in centiseconds
    assert sum(durations) == pytest.approx(frames * 1000 / fps)
    assert listing(tmp_path) == ["run.gif"]                     # no temporary file left


def test_gif_frame_is_the_scene_at_its_time(tmp_path, run_dir, run):
    """Frame k of the GIF is the picture build_scene draws at t_k (not a neighbour's)."""
    animate(run_dir, tmp_path / "run.gif", fps=10, speed=2.0)
    times = frame_times(0.0, T_END, 10, 2.0)
    scene = build_scene(run, time_step=0.2)

    def difference(frame: np.ndarray, t: float) -> np.ndarray:
        """Per pixel, the largest channel difference between ``frame`` and the scene drawn at t."""
        scene.update(t)
        scene.figure.canvas.draw()
        return np.abs(frame - np.asarray(scene.figure.canvas.buffer_rgba())[..., :3]).max(axis=-1)

    with Image.open(tmp_path / "run.gif") as gif:
        for k in (1, 8, 16):   # moving, and the last frame (the final state)
            gif.seek(k)
            frame = np.asarray(gif.convert("RGB"), dtype=float)
            assert difference(frame, float(times[k])).max() < 40           # only the palette's rounding
            assert (difference(frame, float(times[k - 1])) > 60).sum() > 500   # the frame before: moved


# --------------------------------------------------------------------------- one frame


def test_frame_shows_the_interpolated_pose_and_the_active_law(run):
    traj, scenario = run.trajectory, run.scenario
    scene = build_scene(run)
    for t in (0.1234, 1.5037, 2.71828):
        k = int(np.searchsorted(traj.time, t, side="right"))
        assert traj.time[k - 1] < t < traj.time[k]                 # between rows: interpolation matters
        x, y, theta = interp_state(traj, t)[:3]
        scene.update(t)
        robot = scene.robot
        arm = robot.arm.get_xy()[:4]
        assert edge_angle(arm) == pytest.approx(theta, abs=1e-12)
        assert edge_angle(robot.x_carriage.get_xy()[:4]) == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(robot.x_carriage.get_xy()[:4].mean(axis=0), [x, 0.0], atol=1e-12)
        np.testing.assert_allclose(robot.y_carriage.get_xy()[:4].mean(axis=0), [x, y], atol=1e-12)
        np.testing.assert_allclose(robot.y_rail.get_xdata(), [x, x], atol=1e-12)
        np.testing.assert_allclose(robot.x_rail.get_ydata(), [0.0, 0.0])
        length = scenario.link("arm").length   # the arm runs from the pivot to the tip, its width across
        pivot_end = arm[[0, 3]].mean(axis=0)
        np.testing.assert_allclose(pivot_end, [x, y], atol=1e-12)
        np.testing.assert_allclose(np.hypot(*(arm[1] - arm[0])), length, atol=1e-12)
        np.testing.assert_allclose(np.hypot(*(arm[3] - arm[0])), scenario.link("arm").width, atol=1e-12)
        ellipse = robot.ellipses["arm"]                            # the checked link's, dashed
        assert set(robot.ellipses) == {link.name for link in scenario.links if link.checked}
        np.testing.assert_allclose(ellipse.get_center(), [x + length / 2 * math.cos(theta),
                                                          y + length / 2 * math.sin(theta)], atol=1e-12)
        assert ellipse.get_angle() == pytest.approx(math.degrees(theta))
        assert ellipse.get_linestyle() == "--"
        law = int(traj.law[k])                                     # the step from t_(k-1) to t_k holds t
        assert scene.law_text.get_text() == law_label(law) and law_label(law).startswith(f"law {law}:")
        assert robot.arm.get_facecolor() == pytest.approx(to_rgba(LAW_COLORS[law]))
        assert scene.time_text.get_text().startswith(f"t = {t:.2f} s")
        tip_x, tip_y = scene.trace.get_data()
        assert len(tip_x) == k + 1                                 # the rows up to t, then the tip now
        assert (tip_x[-1], tip_y[-1]) == pytest.approx((x + length * math.cos(theta), y + length * math.sin(theta)))
        assert [(o.center, o.radius) for o in robot.obstacles] == [((o.x, o.y), o.r) for o in scenario.obstacles]


def test_law_switches_at_the_gene_boundary(run):
    """Just before a switch the old gene's law is shown, just after it the new one's."""
    scene = build_scene(run)
    genes, duration = run.genes, run.scenario.gene_duration
    switches = [i for i in range(1, len(genes)) if genes[i] != genes[i - 1]]
    assert len(switches) > 10
    for i in switches[:5]:
        for t, law in ((i * duration - 1e-6, genes[i - 1]), (i * duration + 1e-6, genes[i])):
            scene.update(t)
            assert scene.law_text.get_text() == law_label(int(law)), (i, t)


def test_first_and_last_frame_are_the_start_and_final_state(run):
    traj = run.trajectory
    scene = build_scene(run)
    for t, row in ((0.0, 0), (T_END, -1)):
        scene.update(t)
        assert edge_angle(scene.robot.arm.get_xy()[:4]) == pytest.approx(traj.states[row, 2], abs=1e-12)
        np.testing.assert_allclose(scene.robot.pivot.get_xydata()[0], traj.states[row, :2], atol=1e-12)
    assert scene.law_text.get_text() == law_label(int(traj.law[-1]))
    assert scene.trace.get_xydata().shape == (len(traj.time) + 1, 2)   # the whole tip path


# --------------------------------------------------------------------------- strobe


def test_strobe_poses_are_evenly_spaced_in_motion_and_older_ones_fainter(tmp_path, run):
    traj = run.trajectory
    fig = Figure()
    FigureCanvasAgg(fig)
    poses = draw_strobe(fig.add_subplot(), run, n_poses=7)
    assert len(poses) == 7
    # evenly spaced in motion, computed here from the rows: the path length of (x, y, L theta)
    L = run.scenario.links[2].length
    q = traj.states[:, :3] * [1.0, 1.0, L]
    moved = np.r_[0.0, np.cumsum(np.sqrt((np.diff(q, axis=0) ** 2).sum(axis=1)))]
    at_poses = np.interp([p.time for p in poses], traj.time, moved)
    np.testing.assert_allclose(at_poses, np.linspace(0.0, moved[-1], 7), rtol=1e-9, atol=1e-12)
    assert poses[0].time == 0.0 and poses[-1].time <= T_END
    alphas = [p.alpha for p in poses]
    assert all(a < b for a, b in itertools.pairwise(alphas)) and alphas[-1] == 1.0
    for p in poses:
        assert p.robot.arm.get_alpha() == p.alpha and p.robot.x_carriage.get_alpha() == p.alpha
        theta = np.interp(p.time, traj.time, traj.states[:, 2])
        assert edge_angle(p.robot.arm.get_xy()[:4]) == pytest.approx(theta, abs=1e-12)
        np.testing.assert_allclose(p.robot.x_carriage.get_xy()[:4].mean(axis=0),
                                   [np.interp(p.time, traj.time, traj.states[:, 0]), 0.0], atol=1e-12)
    arms = [patch for patch in fig.axes[0].patches if any(patch is p.robot.arm for p in poses)]
    assert len(arms) == 7

    path = strobe_figure(run, tmp_path / "strobe.png", n_poses=12)
    assert path == tmp_path / "strobe.png" and listing(tmp_path) == ["strobe.png"]
    with Image.open(path) as png:
        assert png.format == "PNG" and png.size[0] > 500
        pixels = np.asarray(png.convert("RGB"), dtype=float)
    assert pixels.var() > 100 and (pixels.min(axis=-1) < 200).mean() > 0.01   # not blank
    with pytest.raises(ValueError, match="n_poses"):
        strobe_figure(run, tmp_path / "one.png", n_poses=1)
    assert listing(tmp_path) == ["strobe.png"]


# --------------------------------------------------------------------------- bad input


@pytest.fixture
def out_dir(tmp_path) -> Path:
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "keep.txt").write_text("unrelated")
    return folder


def test_not_a_run_folder(tmp_path, out_dir):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(RunDirError, match="summary.json"):
        animate(empty, out_dir / "a.gif")
    with pytest.raises(RunDirError, match="no such run folder"):
        animate(tmp_path / "missing", out_dir / "a.gif")
    assert listing(out_dir) == ["keep.txt"]


def test_trajectory_with_a_nan_row(tmp_path, run_dir, out_dir):
    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken)
    lines = (broken / "trajectory.csv").read_text().splitlines(keepends=True)
    cells = lines[6].split(",")
    cells[1] = "nan"
    lines[6] = ",".join(cells)
    (broken / "trajectory.csv").write_text("".join(lines))
    with pytest.raises(RunDirError, match=r"trajectory\.csv: row 6 has nan in column x"):
        animate(broken, out_dir / "a.gif")
    assert listing(out_dir) == ["keep.txt"]


def test_truncated_trajectory_file(tmp_path, run_dir, out_dir):
    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken)
    text = (broken / "trajectory.csv").read_text()
    (broken / "trajectory.csv").write_text(text[: len(text) // 2].rsplit(",", 3)[0])   # cut inside a row
    with pytest.raises(RunDirError, match=r"trajectory\.csv"):
        animate(broken, out_dir / "a.gif")
    assert listing(out_dir) == ["keep.txt"]


@pytest.mark.parametrize("kwargs, message", [
    ({"fps": 0}, "--fps 0: give a finite number > 0"),
    ({"fps": -5}, "--fps -5"),
    ({"fps": math.inf}, "--fps inf"),
    ({"fps": "fast"}, "--fps 'fast'"),
    ({"speed": 0.0}, "--speed 0.0"),
    ({"speed": -1.0}, "--speed -1.0"),
    ({"speed": math.nan}, "--speed nan"),
    ({"fps": 60}, "too fast for a GIF.*--fps 50 or less"),
])
def test_bad_fps_or_speed(run_dir, out_dir, kwargs, message):
    with pytest.raises(ValueError, match=message):
        animate(run_dir, out_dir / "a.gif", **kwargs)
    assert listing(out_dir) == ["keep.txt"]


@pytest.mark.parametrize("name, shown", [("a.avi", "'.avi'"), ("a", "'(none)'"), ("a.gif.txt", "'.txt'")])
def test_unknown_suffix(run_dir, out_dir, name, shown):
    with pytest.raises(ValueError, match=re.escape(f"unknown animation suffix {shown}: use .gif or .mp4")):
        animate(run_dir, out_dir / name)
    assert listing(out_dir) == ["keep.txt"]


def test_mp4_without_ffmpeg(run_dir, out_dir, monkeypatch):
    monkeypatch.setattr(animation.mpl_animation.writers, "is_available", lambda name: False)
    with pytest.raises(ValueError, match=r"ffmpeg is not installed.*\.gif \(which works without it\)"):
        animate(run_dir, out_dir / "a.mp4")
    assert listing(out_dir) == ["keep.txt"]


def test_unwritable_destination(tmp_path, run_dir, out_dir):
    blocker = out_dir / "keep.txt"   # a regular file where a folder should be
    with pytest.raises(OSError):
        animate(run_dir, blocker / "a.gif")
    with pytest.raises(OSError):
        animate(run_dir, out_dir / "no_such_folder" / "a.gif")
    assert listing(out_dir) == ["keep.txt"] and blocker.read_text() == "unrelated"


@pytest.mark.parametrize("fps, speed, bound", [(20, 1e-4, MAX_FRAMES), (50, 0.02, MAX_GIF_FRAMES)])
def test_too_many_frames(run_dir, out_dir, fps, speed, bound):
    with pytest.raises(ValueError, match=rf"more than {bound}.*larger --speed or a smaller --fps"):
        animate(run_dir, out_dir / "a.gif", fps=fps, speed=speed)
    assert listing(out_dir) == ["keep.txt"]


def test_failure_while_drawing_leaves_the_old_file(run_dir, out_dir):
    """A failure mid-way (here: the progress callback) leaves no temporary file, and the old
    animation at the destination as it was."""
    (out_dir / "a.gif").write_bytes(b"old animation")

    def progress(done: int, total: int) -> None:
        if done == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        animate(run_dir, out_dir / "a.gif", fps=10, speed=2.0, progress=progress)
    assert listing(out_dir) == ["a.gif", "keep.txt"]
    assert (out_dir / "a.gif").read_bytes() == b"old animation"
