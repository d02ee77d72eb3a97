"""The robot drawn from a run's trajectory: one pose, the state at any time, and the stroboscopic
figure (the paper's Figs. 7 and 9).

* draw_robot / update_robot   the whole robot at one pose (rails, carriages, arm, checked links'
                              ellipses dashed, obstacles); the artists are returned for reuse
* draw_strobe / strobe_figure the robot at instants evenly spaced in motion, older ones fainter

Like ``sctm_cosim.plotting``, figures are ``matplotlib.figure.Figure`` objects on the Agg canvas
(pyplot is never imported) and files are written atomically. The state at a time is interpolated
linearly between the trajectory's rows; the law shown is the one of the step that runs from that
time on (a row's ``law`` is the law of the step that ended at the row).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Sequence

import numpy as np
import numpy.typing as npt
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Ellipse, Patch, Polygon

from .atomic import atomic_write_bytes
from .evaluation import Trajectory
from .geometry import link_ellipses, link_rectangles
from .plotting import LAW_LABELS, obstacle_patch
from .results import TRAJECTORY_FILE, RunData, RunDirError
from .scenario import Scenario

SIZE_IN = 6.0
"""Width and height of an animation frame in inches (animation.py draws at ANIMATION_DPI)."""
STROBE_DPI = 120
LAW_COLORS = {0: "0.5", 1: "tab:blue", 2: "tab:orange", 3: "tab:purple"}
"""The arm's colour under each law (0: controller off)."""
ELLIPSE_COLOR = "tab:green"   # plot_xy draws the checked links' ellipses in greens
TIP_COLOR = "tab:red"         # and the tip path in red


# --------------------------------------------------------------------------- one pose


@dataclass
class RobotArtists:
    """What ``draw_robot`` drew; ``update_robot`` moves it to another pose."""

    x_carriage: Polygon
    y_carriage: Polygon
    arm: Polygon
    pivot: Line2D
    ellipses: dict[str, Ellipse]
    x_rail: Line2D | None = None
    y_rail: Line2D | None = None
    obstacles: list[Patch] = field(default_factory=list)

    def artists(self) -> list[Artist]:
        """Every artist, for FuncAnimation's return value."""
        out: list[Artist] = [a for a in (self.x_rail, self.y_rail) if a is not None]
        return out + [self.x_carriage, self.y_carriage, self.arm, self.pivot, *self.ellipses.values(),
                      *self.obstacles]


def law_label(law: int) -> str:
    """The text naming ``law``, as on laws.png ("law 2: (y, theta)", theta in math text)."""
    return f"law {LAW_LABELS.get(int(law), str(law))}"


def law_color(law: int) -> str:
    """The arm's colour under ``law`` (grey for a law this module does not know)."""
    return LAW_COLORS.get(int(law), "0.5")


def rectangle_corners(xc: float, yc: float, angle: float, half_l: float, half_w: float) -> np.ndarray:
    """The 4 corners (4, 2) of a rotated rectangle, the first edge running along ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    u = np.array([-half_l, half_l, half_l, -half_l])
    v = np.array([-half_w, -half_w, half_w, half_w])
    corners: np.ndarray = np.c_[xc + c * u - s * v, yc + s * u + c * v]
    return corners


def _link_corners(q: Sequence[float] | np.ndarray, scenario: Scenario) -> dict[str, np.ndarray]:
    """Each link's rectangle corners at pose q, keyed by link name (geometry's convention)."""
    return {name: rectangle_corners(float(r.xc), float(r.yc), float(r.angle), r.half_l, r.half_w)
            for name, r in link_rectangles(np.asarray(q, dtype=float)[:3], scenario).items()}


def draw_obstacles(ax: Axes, scenario: Scenario, alpha: float = 0.85) -> list[Patch]:
    """The obstacles (discs, rectangles, polygons) in plot_xy's grey (the first one labelled for a legend)."""
    patches = []
    for j, o in enumerate(scenario.obstacles):
        patch = obstacle_patch(o, facecolor="0.55", edgecolor="k", lw=1.0, alpha=alpha, zorder=3,
                               label="obstacle" if j == 0 else None)
        ax.add_patch(patch)
        patches.append(patch)
    return patches


def draw_robot(ax: Axes, q: Sequence[float] | np.ndarray, scenario: Scenario, law: int | None = None,
               alpha: float = 1.0, rails: bool = True, obstacles: bool = True) -> RobotArtists:
    """The whole robot at pose q = (x, y, theta, ...) into ``ax``: the X carriage on its rail (the
    X axis), the Y carriage on its rail (parallel to Y through the X carriage), the arm (coloured
    by ``law``), the checked links' ellipses (dashed) and, with ``obstacles``, the obstacles."""
    corners = _link_corners(q, scenario)
    x, y = float(q[0]), float(q[1])
    x_rail = y_rail = None
    if rails:   # axhline/axvline span the axes whatever its limits
        x_rail = ax.axhline(0.0, color="0.6", lw=1.2, alpha=alpha, zorder=1)
        y_rail = ax.axvline(x, color="0.6", lw=1.2, alpha=alpha, zorder=1)
    x_carriage = Polygon(corners["x_carriage"], closed=True, facecolor="0.35", edgecolor="k", lw=0.8,
                         alpha=alpha, zorder=4)
    y_carriage = Polygon(corners["y_carriage"], closed=True, facecolor="0.7", edgecolor="k", lw=0.8,
                         alpha=alpha, zorder=5)
    colour = law_color(0 if law is None else law)   # edge too: the bar is thin at this scale
    arm = Polygon(corners["arm"], closed=True, facecolor=colour, edgecolor=colour, lw=1.5, alpha=alpha, zorder=6)
    for patch in (x_carriage, y_carriage, arm):
        ax.add_patch(patch)
    (pivot,) = ax.plot([x], [y], "o", color="k", ms=3.5, alpha=alpha, zorder=7)
    ellipses = {}
    for name, e in link_ellipses(np.asarray(q, dtype=float)[:3], scenario).items():
        if scenario.link(name).checked:
            ellipses[name] = Ellipse((float(e.xc), float(e.yc)), 2 * e.a, 2 * e.b,
                                     angle=math.degrees(float(e.angle)), fill=False, edgecolor=ELLIPSE_COLOR,
                                     ls="--", lw=1.1, alpha=alpha, zorder=2)
            ax.add_patch(ellipses[name])
    discs = draw_obstacles(ax, scenario) if obstacles else []
    return RobotArtists(x_carriage, y_carriage, arm, pivot, ellipses, x_rail, y_rail, discs)


def update_robot(robot: RobotArtists, q: Sequence[float] | np.ndarray, scenario: Scenario,
                 law: int | None = None) -> None:
    """Move ``robot``'s artists to pose q (and colour the arm by ``law`` if given), in place."""
    corners = _link_corners(q, scenario)
    x, y = float(q[0]), float(q[1])
    robot.x_carriage.set_xy(corners["x_carriage"])
    robot.y_carriage.set_xy(corners["y_carriage"])
    robot.arm.set_xy(corners["arm"])
    robot.pivot.set_data([x], [y])
    if robot.y_rail is not None:
        robot.y_rail.set_xdata([x, x])
    if law is not None:
        robot.arm.set_facecolor(law_color(law))
        robot.arm.set_edgecolor(law_color(law))
    for name, e in link_ellipses(np.asarray(q, dtype=float)[:3], scenario).items():
        if name in robot.ellipses:
            robot.ellipses[name].set_center((float(e.xc), float(e.yc)))
            robot.ellipses[name].set_angle(math.degrees(float(e.angle)))


# --------------------------------------------------------------------------- the trajectory in time


def checked_trajectory(run: RunData) -> Trajectory:
    """The run's trajectory if it can be drawn in time: rows present, time increasing."""
    traj = run.trajectory
    path = run.run_dir / TRAJECTORY_FILE
    if len(traj.time) == 0:
        raise RunDirError(f"{path}: no rows: nothing to draw; `sctm-cosim simulate` its best_sequence.csv again")
    steps = np.diff(traj.time)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0)) + 1
        raise RunDirError(f"{path}: time does not increase at row {k + 1} ({traj.time[k - 1]!r} then "
                          f"{traj.time[k]!r}): the file is damaged")
    return traj


def states_at(traj: Trajectory, t: float | npt.ArrayLike) -> np.ndarray:
    """The state(s) (x, y, theta, vx, vy, omega) at time(s) t, linear between rows, held outside."""
    times = np.asarray(t, dtype=float)
    out = np.stack([np.interp(times, traj.time, traj.states[:, i]) for i in range(traj.states.shape[1])],
                   axis=-1)
    return out


def law_at(traj: Trajectory, t: float) -> int:
    """The law of the step that runs from time t on (at the end: the last step's law)."""
    if len(traj.law) < 2:
        return int(traj.law[0]) if len(traj.law) else 0
    k = int(np.searchsorted(traj.time, t, side="right"))
    return int(traj.law[min(max(k, 1), len(traj.law) - 1)])


def tip_path(traj: Trajectory, scenario: Scenario) -> np.ndarray:
    """The arm tip (T, 2) at every row: pivot + arm length along theta."""
    length = scenario.link("arm").length
    x, y, th = traj.states[:, 0], traj.states[:, 1], traj.states[:, 2]
    tips: np.ndarray = np.c_[x + length * np.cos(th), y + length * np.sin(th)]
    return tips


def view_limits(traj: Trajectory, scenario: Scenario, margin: float = 0.05) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) holding every link and checked ellipse over the run, the obstacles and the goal."""
    rects = link_rectangles(traj.states, scenario)
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    for r in rects.values():   # a circle round each rectangle bounds it at any angle
        reach = math.hypot(r.half_l, r.half_w)
        xs += [np.atleast_1d(r.xc - reach), np.atleast_1d(r.xc + reach)]
        ys += [np.atleast_1d(r.yc - reach), np.atleast_1d(r.yc + reach)]
    for name, e in link_ellipses(traj.states, scenario).items():
        if scenario.link(name).checked:
            xs += [np.atleast_1d(e.xc - e.a), np.atleast_1d(e.xc + e.a)]
            ys += [np.atleast_1d(e.yc - e.a), np.atleast_1d(e.yc + e.a)]
    for o in scenario.obstacles:
        x0, x1, y0, y1 = o.bounds()
        xs += [np.array([x0, x1])]
        ys += [np.array([y0, y1])]
    gx, gy, gth = scenario.goal_q
    length = scenario.link("arm").length
    xs += [np.array([gx, gx + length * math.cos(gth)])]
    ys += [np.array([gy, gy + length * math.sin(gth)])]
    x_all, y_all = np.concatenate(xs), np.concatenate(ys)
    x0, x1, y0, y1 = float(x_all.min()), float(x_all.max()), float(y_all.min()), float(y_all.max())
    pad = margin * max(x1 - x0, y1 - y0, 1e-3)
    return x0 - pad, x1 + pad, y0 - pad, y1 + pad


def draw_goal(ax: Axes, scenario: Scenario) -> list[Artist]:
    """The arm at the goal pose (dotted) and the goal pivot (a star), as in plot_xy."""
    gx, gy, gth = scenario.goal_q
    length = scenario.link("arm").length
    (bar,) = ax.plot([gx, gx + length * math.cos(gth)], [gy, gy + length * math.sin(gth)], color="k",
                     lw=2, ls=":", zorder=8, label="arm at goal")
    (star,) = ax.plot([gx], [gy], "*", color="tab:green", mec="k", ms=12, zorder=8, label="goal pivot")
    return [bar, star]


def frame_axes(ax: Axes, traj: Trajectory, scenario: Scenario, box_ratio: float | None = None) -> None:
    """Limits that hold the whole run at equal aspect, labels and a light grid.  With ``box_ratio``
    (the axes' height / width) the limits are widened to fill that box; else the box shrinks."""
    x0, x1, y0, y1 = view_limits(traj, scenario)
    if box_ratio is not None:
        grow_x = max((y1 - y0) / box_ratio - (x1 - x0), 0.0) / 2
        grow_y = max((x1 - x0) * box_ratio - (y1 - y0), 0.0) / 2
        x0, x1, y0, y1 = x0 - grow_x, x1 + grow_x, y0 - grow_y, y1 + grow_y
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_autoscale_on(False)
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.grid(True, alpha=0.3)


def new_figure(width: float, height: float, dpi: float, layout: Literal["constrained"] | None = None) -> Figure:
    """A figure on the Agg canvas (no pyplot)."""
    fig = Figure(figsize=(width, height), dpi=dpi, layout=layout)
    FigureCanvasAgg(fig)
    return fig


# --------------------------------------------------------------------------- strobe (Figs. 7, 9)


@dataclass
class StrobePose:
    """One pose of the stroboscopic figure: its time, law, alpha and artists."""

    time: float
    law: int
    alpha: float
    robot: RobotArtists


def motion(traj: Trajectory, arm_length: float) -> np.ndarray:
    """How far the robot has moved by each row: the path length of (x, y, arm_length * theta),
    so a turn of the arm counts as far as its tip goes."""
    q = traj.states[:, :3] * np.array([1.0, 1.0, arm_length])
    moved: np.ndarray = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))]
    return moved


def strobe_times(traj: Trajectory, n_poses: int, arm_length: float = 1.0) -> np.ndarray:
    """n_poses instants evenly spaced in motion (``motion``), from the start to where the robot
    stops moving: the paper's strobe pictures show the motion, and evenly spaced times would pile
    most poses on the goal where a run settles early. Evenly in time if the robot never moves."""
    if isinstance(n_poses, bool) or not isinstance(n_poses, (int, np.integer)) or n_poses < 2:
        raise ValueError(f"n_poses = {n_poses!r}: give a whole number of poses, 2 or more")
    moved = motion(traj, arm_length)
    if not moved[-1] > 0:
        return np.linspace(float(traj.time[0]), float(traj.time[-1]), int(n_poses))
    targets = np.linspace(0.0, moved[-1], int(n_poses))
    rows = np.minimum(np.searchsorted(moved, targets, side="left"), len(moved) - 1)
    # linear within the row where the target is reached (motion grows linearly between rows)
    lo = np.maximum(rows - 1, 0)
    span = moved[rows] - moved[lo]
    frac = np.where(span > 0, (targets - moved[lo]) / np.where(span > 0, span, 1.0), 0.0)
    times: np.ndarray = traj.time[lo] + frac * (traj.time[rows] - traj.time[lo])
    return times


def draw_strobe(ax: Axes, run: RunData, n_poses: int = 12) -> list[StrobePose]:
    """The robot at ``n_poses`` instants evenly spaced in motion into ``ax`` (older poses fainter), with the
    obstacles, the tip's path and the goal pose; returns the poses, oldest first."""
    traj, scenario = checked_trajectory(run), run.scenario
    times = strobe_times(traj, n_poses, scenario.links[2].length)
    frame_axes(ax, traj, scenario)
    draw_obstacles(ax, scenario)
    tips = tip_path(traj, scenario)
    ax.plot(tips[:, 0], tips[:, 1], color=TIP_COLOR, lw=1.2, zorder=5, label="tip path")
    ax.axhline(0.0, color="0.6", lw=1.2, zorder=1)   # the X rail, once
    poses = []
    for i, (t, q) in enumerate(zip(times, states_at(traj, times))):
        alpha = 0.25 + 0.75 * i / (len(times) - 1)
        law = law_at(traj, float(t))
        robot = draw_robot(ax, q, scenario, law=law, alpha=alpha, rails=False, obstacles=False)
        robot.y_rail = ax.axvline(float(q[0]), color="0.6", lw=0.8, alpha=0.5 * alpha, zorder=1)
        poses.append(StrobePose(float(t), law, alpha, robot))
    draw_goal(ax, scenario)
    handles: list[Any] = []
    for law in sorted({p.law for p in poses}):
        handles.append(Polygon(np.zeros((3, 2)), facecolor=law_color(law), edgecolor=law_color(law),
                               label=f"arm, {law_label(law)}"))
    handles.append(Ellipse((0, 0), 1, 1, fill=False, edgecolor=ELLIPSE_COLOR, ls="--",
                           label="checked link's ellipse (eq. 28 + d)"))
    ax.legend(handles=handles + ax.get_legend_handles_labels()[0], loc="best", fontsize=7, framealpha=0.9)
    ax.set_title(f"{scenario.name}: the robot at {len(times)} instants evenly spaced in its motion, "
                 f"t = {times[0]:.3g} to {times[-1]:.3g} s (fainter = earlier)", fontsize=10)
    return poses


def strobe_figure(run: RunData, path: str | Path, n_poses: int = 12) -> Path:
    """The paper's stroboscopic picture of ``run`` (Figs. 7, 9) as a PNG written atomically to ``path``."""
    fig = new_figure(7.5, 7.5, STROBE_DPI, layout="constrained")
    draw_strobe(fig.add_subplot(), run, n_poses)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=STROBE_DPI, metadata={"Software": None})
    path = Path(path)
    atomic_write_bytes(path, buffer.getvalue())
    return path
