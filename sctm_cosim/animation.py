"""An animation of a run folder's robot (``robot_view`` draws it): a GIF through Pillow or an MP4
through ffmpeg, one frame every ``speed / fps`` seconds of simulated time, the last at its end.
The file is written under a temporary name in its folder and renamed when complete.
"""

from __future__ import annotations

import io
import itertools
import math
import os
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
from matplotlib import animation as mpl_animation
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.text import Text
from PIL import Image

from .atomic import fsync_dir
from .results import RunData, read_run

from .robot_view import (RobotArtists, SIZE_IN, TIP_COLOR, draw_goal, frame_axes, new_figure, checked_trajectory, draw_robot, law_at, law_color, law_label, states_at, tip_path, update_robot)

MAX_FRAMES = 20_000
"""The most frames ``animate`` draws (an .mp4's frames are streamed to ffmpeg) ..."""
MAX_GIF_FRAMES = 5_000
"""... and the most in a .gif: Pillow holds every GIF frame (one byte a pixel, 230 kB at 480 x 480)
until it writes the file, so 5,000 frames take about 1.2 GB of memory."""
MAX_GIF_FPS = 50.0
"""GIF delays are whole hundredths of a second, and viewers slow delays under 0.02 s to 0.1 s."""
ANIMATION_DPI = 80
"""Frames of SIZE_IN x SIZE_IN inches at this resolution: 480 x 480 pixels (even sides, as H.264 needs)."""
SUFFIXES = (".gif", ".mp4")


# --------------------------------------------------------------------------- animation


@dataclass
class Scene:
    """An animation's figure and its reused artists; ``update(t)`` shows the run at time t."""

    figure: Figure
    ax: Axes
    run: RunData
    robot: RobotArtists
    trace: Line2D
    time_text: Text
    law_text: Text
    tips: np.ndarray
    time_decimals: int = 2

    def update(self, t: float) -> list[Artist]:
        """Move every artist to time t (state interpolated, law of the step from t on)."""
        traj, scenario = self.run.trajectory, self.run.scenario
        q = states_at(traj, t)
        law = law_at(traj, t)
        update_robot(self.robot, q, scenario, law)
        done = int(np.searchsorted(traj.time, t, side="right"))   # rows at or before t
        length = scenario.link("arm").length
        tip = (q[0] + length * math.cos(q[2]), q[1] + length * math.sin(q[2]))
        self.trace.set_data(np.r_[self.tips[:done, 0], tip[0]], np.r_[self.tips[:done, 1], tip[1]])
        self.time_text.set_text(f"t = {t:.{self.time_decimals}f} s of {float(traj.time[-1]):g} s")
        self.law_text.set_text(law_label(law))
        self.law_text.set_color(law_color(law))
        return [*self.robot.artists(), self.trace, self.time_text, self.law_text]


def build_scene(run: RunData, time_step: float | None = None) -> Scene:
    """The animation's figure (6 x 6 in at 80 dpi) for ``run``, drawn at its first time; ``time_step``
    (the frames' spacing) sets how many decimals the clock shows."""
    traj, scenario = checked_trajectory(run), run.scenario
    fig = new_figure(SIZE_IN, SIZE_IN, ANIMATION_DPI)
    box = (0.13, 0.08, 0.84, 0.82)   # fixed: no layout pass per frame
    ax = fig.add_axes(box)
    frame_axes(ax, traj, scenario, box_ratio=box[3] / box[2])
    q0 = states_at(traj, float(traj.time[0]))
    robot = draw_robot(ax, q0, scenario, law=law_at(traj, float(traj.time[0])))
    draw_goal(ax, scenario)
    (trace,) = ax.plot([], [], color=TIP_COLOR, lw=1.2, zorder=5, label="tip path")
    time_text = fig.text(0.13, 0.945, "", fontsize=10, va="center", family="monospace")
    law_text = fig.text(0.97, 0.945, "", fontsize=11, va="center", ha="right", weight="bold")
    fig.text(0.13, 0.975, scenario.name, fontsize=9, va="center", color="0.3")
    decimals = 2 if time_step is None else max(2, math.ceil(-math.log10(time_step) - 1e-9))
    scene = Scene(fig, ax, run, robot, trace, time_text, law_text, tip_path(traj, scenario), decimals)
    scene.update(float(traj.time[0]))
    return scene


def frame_times(t_start: float, t_end: float, fps: float, speed: float) -> np.ndarray:
    """t_k = t_start + k speed / fps up to t_end; the last frame is at t_end (the final state)."""
    step = speed / fps
    n = frame_count(t_start, t_end, fps, speed)
    times: np.ndarray = np.minimum(t_start + np.arange(n) * step, t_end)
    return times


def frame_count(t_start: float, t_end: float, fps: float, speed: float) -> int:
    """How many frames ``frame_times`` gives: one per ``speed / fps`` seconds, and one for the end
    unless a step lands on it (within rounding); ValueError above MAX_FRAMES."""
    spans = (t_end - t_start) / (speed / fps)
    n = math.ceil(spans * (1 - 1e-12) - 1e-12) + 1 if spans < MAX_FRAMES else MAX_FRAMES + 1   # nan, inf too
    if n > MAX_FRAMES:
        raise ValueError(f"{t_end - t_start:g} s at --fps {fps:g} and --speed {speed:g} is about "
                         f"{spans + 1:.3g} frames, more than {MAX_FRAMES}: give a larger --speed or a smaller --fps")
    return max(n, 1)


def gif_durations(n: int, fps: float) -> list[int]:
    """Per-frame delays (ms, whole hundredths of a second as GIF stores them) whose running sum
    stays within 5 ms of k * 1000 / fps."""
    marks = [round(k * 100 / fps) for k in range(n + 1)]
    return [10 * (b - a) for a, b in itertools.pairwise(marks)]


class _GifWriter(mpl_animation.PillowWriter):
    """PillowWriter that keeps each frame as compressed palette bytes instead of an RGB image (4 %
    of the memory) and gives Pillow per-frame delays that keep the GIF's clock right."""

    def setup(self, fig: Figure, outfile: str | Path, dpi: float | None = None) -> None:
        super().setup(fig, outfile, dpi=dpi)
        self._packed: list[tuple[bytes, list[int], tuple[int, int]]] = []

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        canvas = self.fig.canvas
        rgba = None
        if not savefig_kwargs and self.dpi == self.fig.dpi and isinstance(canvas, FigureCanvasAgg):
            # FuncAnimation has just drawn the canvas (draw_idle): use it rather than draw it again
            if self.fig.stale:
                canvas.draw_idle()
            if not self.fig.stale:
                rgba = Image.fromarray(np.asarray(canvas.buffer_rgba()), "RGBA")  # type: ignore[no-untyped-call]
        if rgba is None:
            buffer = io.BytesIO()
            self.fig.savefig(buffer, **{**savefig_kwargs, "format": "rgba", "dpi": self.dpi})
            rgba = Image.frombytes("RGBA", self.frame_size, buffer.getvalue())
        # 255 colours leave Pillow an index for "unchanged" pixels (optimize=True: smaller deltas)
        frame = rgba.convert("RGB").quantize(colors=255, method=Image.Quantize.FASTOCTREE)
        self._packed.append((zlib.compress(frame.tobytes(), 1), frame.getpalette() or [], frame.size))

    def _frames_out(self) -> Iterator[Image.Image]:
        for data, palette, size in self._packed:
            frame = Image.frombytes("P", size, zlib.decompress(data))
            frame.putpalette(palette)
            yield frame

    def finish(self) -> None:
        if not self._packed:   # nothing grabbed (a failure before the first frame): write nothing
            return
        frames = self._frames_out()
        first = next(frames)
        first.save(self.outfile, format="GIF", save_all=True, append_images=frames, loop=0, optimize=True,
                   duration=gif_durations(len(self._packed), self.fps))
        self._packed = []


@dataclass(frozen=True)
class AnimationResult:
    """What ``animate`` wrote: the file and how many frames it drew."""

    path: Path
    frames: int


def _positive(name: str, value: float) -> float:
    """``value`` as a float, or ValueError unless it is a finite number > 0."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"--{name} {value!r}: give a number > 0") from None
    if isinstance(value, bool) or not math.isfinite(number) or number <= 0:
        raise ValueError(f"--{name} {value!r}: give a finite number > 0")
    return number


def _writer(suffix: str, fps: float) -> mpl_animation.AbstractMovieWriter:
    """The movie writer for ``suffix`` (ValueError when it cannot be written here)."""
    if suffix == ".gif":
        return _GifWriter(fps=fps)  # type: ignore[arg-type]  # the stubs say int; any fps works
    if not mpl_animation.writers.is_available("ffmpeg"):
        raise ValueError("ffmpeg is not installed, and .mp4 needs it: install ffmpeg, or write a .gif "
                         "(which works without it)")
    return mpl_animation.FFMpegWriter(fps=fps, codec="h264",  # type: ignore[arg-type]  # as above
                                      extra_args=["-pix_fmt", "yuv420p"])


def animate(run_dir: str | Path, out_path: str | Path, fps: float = 20, speed: float = 1.0,
            progress: Callable[[int, int], None] | None = None) -> AnimationResult:
    """An animation of the run in ``run_dir``, written to ``out_path`` (.gif, or .mp4 with ffmpeg).

    One frame every ``speed / fps`` seconds of simulated time from the trajectory's start to its
    end, the end included; at most MAX_FRAMES frames (.gif: fps at most MAX_GIF_FPS).  The file is
    written under a temporary name in its folder and renamed when complete, so a failure leaves
    nothing (or the old file).  ``progress(done, total)`` is called as each frame is drawn.
    ValueError for bad settings; read_run's RunDirError for a bad run folder.
    """
    fps, speed = _positive("fps", fps), _positive("speed", speed)
    out_path = Path(out_path)
    suffix = out_path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"{out_path}: unknown animation suffix {out_path.suffix or '(none)'!r}: use .gif or .mp4")
    if suffix == ".gif" and fps > MAX_GIF_FPS:
        raise ValueError(f"--fps {fps:g} is too fast for a GIF (its delays are whole hundredths of a second, "
                         f"and viewers slow delays under 0.02 s down): use --fps {MAX_GIF_FPS:g} or less, "
                         "or a larger --speed")
    writer = _writer(suffix, fps)
    run = read_run(run_dir)
    traj = checked_trajectory(run)
    t_start, t_end = float(traj.time[0]), float(traj.time[-1])
    times = frame_times(t_start, t_end, fps, speed)
    if suffix == ".gif" and len(times) > MAX_GIF_FRAMES:
        raise ValueError(f"{t_end - t_start:g} s at --fps {fps:g} and --speed {speed:g} is {len(times)} frames, more "
                         f"than {MAX_GIF_FRAMES} for a .gif (Pillow holds every frame in memory): give a larger "
                         "--speed or a smaller --fps, or write an .mp4")
    scene = build_scene(run, time_step=speed / fps)

    fd, tmp_name = tempfile.mkstemp(dir=out_path.parent, prefix=f".{out_path.name}.", suffix=suffix)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        movie = mpl_animation.FuncAnimation(scene.figure, lambda k: scene.update(float(times[k])),
                                            frames=len(times), init_func=list, blit=False,
                                            cache_frame_data=False, repeat=False)
        report = progress
        callback = None if report is None else (lambda i, n: report(i + 1, len(times)))
        movie.save(str(tmp), writer=writer, dpi=ANIMATION_DPI, progress_callback=callback)
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, out_path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(out_path.parent)
    return AnimationResult(out_path, len(times))
