"""Figures of a run in the spirit of the paper (Figs. 3, 5-9).

Every function builds its own ``matplotlib.figure.Figure`` on the Agg canvas (pyplot is
never imported, so no global figure state leaks) and writes a PNG atomically.  Output
is deterministic: fixed size and dpi, and no software/date metadata in the file.

* plot_states       Fig. 5: x, y, theta vs time with the goal dashed
* plot_velocities   Fig. 6: vx, vy, omega vs time
* plot_xy           Fig. 7/9: X-Y plane: obstacles, evolving link ellipses, tip and pivot paths
* plot_fitness      Fig. 8: best and mean fitness per generation (log scale)
* plot_laws         active law over time and the carriage forces
* plot_single_laws  Fig. 3: each elemental law applied alone
* plot_run          all of the above that a run folder supports, and robot_view.strobe_figure
                    (Fig. 7/9's robot at successive instants), from read_run
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Ellipse, Patch, Polygon

from .evaluation import Genes, Trajectory
from .geometry import LinkRectangle, link_ellipses, link_rectangles, nearest_points
from .atomic import atomic_write_bytes
from .results import read_run
from .obstacles import AnyObstacle, Obstacle, polygon_of
from .scenario import Scenario

if TYPE_CHECKING:   # matplotlib.colors is imported where used
    from matplotlib.colors import Colormap, ListedColormap

DPI = 120
COLORS = {"x": "tab:blue", "y": "tab:orange", "theta": "tab:green"}
LAW_LABELS = {0: "0 (off)", 1: "1: (x, y)", 2: "2: (y, $\\theta$)", 3: "3: (x, $\\theta$)"}
STATE_LABELS = {
    "x": ("$x$", "m"), "y": ("$y$", "m"), "theta": (r"$\theta$", "rad"),
    "vx": (r"$\dot{x}$", "m/s"), "vy": (r"$\dot{y}$", "m/s"), "omega": (r"$\dot{\theta}$", "rad/s"),
}


# --------------------------------------------------------------------------- helpers


def _figure(width: float, height: float, rows: int = 1, sharex: bool = False) -> tuple[Figure, np.ndarray]:
    """A figure on the Agg canvas and its ``rows`` axes (a column of ``Axes``)."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, axes


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    atomic_write_bytes(path, buffer.getvalue())
    return path


def _time_axis(ax: Axes, traj: Trajectory) -> None:
    ax.set_xlim(float(traj.time[0]), float(traj.time[-1]) if len(traj.time) > 1 else 1.0)
    ax.grid(True, alpha=0.3)


def _draw_coordinates(ax: Axes, traj: Trajectory, names: Sequence[str], columns: Sequence[int],
                      goal: Sequence[float] | None) -> None:
    for name, col, color in zip(names, columns, COLORS.values()):
        symbol, unit = STATE_LABELS[name]
        ax.plot(traj.time, traj.states[:, col], color=color, lw=1.6, label=f"{symbol} [{unit}]")
        if goal is not None:
            ax.axhline(goal[col % 3], color=color, ls="--", lw=1.0, alpha=0.8,
                       label=f"{symbol} goal = {goal[col % 3]:.4g} {unit} (dashed)")
    _time_axis(ax, traj)
    ax.set_xlabel("time [s]")


def _final_text(traj: Trajectory, names: Sequence[str], columns: Sequence[int]) -> str:
    parts = [f"{STATE_LABELS[n][0]} = {traj.states[-1, c]:.3g}" for n, c in zip(names, columns)]
    return f"at t = {traj.time[-1]:g} s: " + ", ".join(parts)


# --------------------------------------------------------------------------- Fig. 5 / 6


def plot_states(traj: Trajectory, scenario: Scenario, path: str | Path) -> Path:
    """Fig. 5: x, y (m) and theta (rad) against time, each goal as a dashed line."""
    fig, (ax,) = _figure(8, 4.5)
    goal = scenario.goal_q
    _draw_coordinates(ax, traj, ("x", "y", "theta"), (0, 1, 2), goal)
    ax.set_ylabel("position [m], angle [rad]")
    ax.set_title(f"{scenario.name}: time response of $x$, $y$, $\\theta$\n{_final_text(traj, ('x', 'y', 'theta'), (0, 1, 2))}",
                 fontsize=10)
    ax.legend(loc="best", fontsize=8, ncol=2)
    return _save(fig, path)


def plot_velocities(traj: Trajectory, path: str | Path) -> Path:
    """Fig. 6: vx, vy (m/s) and omega (rad/s) against time (the goal is rest, drawn at 0)."""
    fig, (ax,) = _figure(8, 4.5)
    _draw_coordinates(ax, traj, ("vx", "vy", "omega"), (3, 4, 5), None)
    ax.axhline(0.0, color="k", lw=0.8, ls="--", alpha=0.6, label="0 (rest)")
    ax.set_ylabel("velocity [m/s], angular velocity [rad/s]")
    ax.set_title(r"time response of $\dot{x}$, $\dot{y}$, $\dot{\theta}$" + f"\n{_final_text(traj, ('vx', 'vy', 'omega'), (3, 4, 5))}",
                 fontsize=10)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


# --------------------------------------------------------------------------- Fig. 7 / 9


def _frame_indices(time: np.ndarray, states: np.ndarray, every: float, arm_length: float) -> np.ndarray:
    """Row indices at t = 0, every, 2 every, ... and the end, leaving out frames whose pose
    is within 1 % of the arm length (and 0.01 rad) of the last frame kept, so an arm at rest
    is drawn once instead of as a smear of identical ellipses."""
    if len(time) == 0:
        return np.zeros(0, dtype=int)
    marks = np.arange(0.0, float(time[-1]) + 1e-9, every)
    idx = np.unique(np.r_[np.clip(np.searchsorted(time, marks), 0, len(time) - 1), len(time) - 1])
    kept = [int(idx[0])]
    for k in idx[1:]:
        d = states[k, :3] - states[kept[-1], :3]
        if math.hypot(d[0], d[1]) > 0.01 * arm_length or abs(d[2]) > 0.01 or k == idx[-1]:
            kept.append(int(k))
    if len(kept) > 1:  # the end frame replaces a kept frame at the same pose
        d = states[kept[-1], :3] - states[kept[-2], :3]
        if math.hypot(d[0], d[1]) <= 0.01 * arm_length and abs(d[2]) <= 0.01:
            kept.pop(-2)
    return np.array(kept, dtype=int)


def _rect_corners(xc: float, yc: float, angle: float, half_l: float, half_w: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    local = np.array([[-half_l, -half_w], [half_l, -half_w], [half_l, half_w], [-half_l, half_w]])
    corners: np.ndarray = np.c_[xc + c * local[:, 0] - s * local[:, 1], yc + s * local[:, 0] + c * local[:, 1]]
    return corners


def _closest_points(rect: LinkRectangle, obstacle: AnyObstacle) -> tuple[np.ndarray, np.ndarray]:
    """Closest point on a rectangle (LinkRectangle of one state) and on the obstacle's outline."""
    xc, yc, angle = float(rect.xc), float(rect.yc), float(rect.angle)
    vertices = polygon_of(obstacle)
    if vertices is not None:
        return nearest_points(_rect_corners(xc, yc, angle, rect.half_l, rect.half_w), np.array(vertices))
    assert isinstance(obstacle, Obstacle)
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = obstacle.x - xc, obstacle.y - yc
    u = np.clip(c * dx + s * dy, -rect.half_l, rect.half_l)
    v = np.clip(-s * dx + c * dy, -rect.half_w, rect.half_w)
    on_rect = np.array([xc + c * u - s * v, yc + s * u + c * v])
    direction = on_rect - np.array([obstacle.x, obstacle.y])
    norm = float(np.hypot(*direction))
    unit = direction / norm if norm > 1e-12 else np.array([1.0, 0.0])
    on_circle = np.array([obstacle.x, obstacle.y]) + obstacle.r * unit
    return on_rect, on_circle


def obstacle_patch(obstacle: AnyObstacle, **style: Any) -> Patch:
    """A disc's Circle or a rectangle's or polygon's Polygon, drawn with ``style``."""
    vertices = polygon_of(obstacle)
    if vertices is None:
        assert isinstance(obstacle, Obstacle)
        return Circle(obstacle.centre, obstacle.r, **style)
    return Polygon(np.array(vertices), closed=True, **style)


def _draw_obstacles(ax: Axes, scenario: Scenario) -> None:
    """Grey obstacles; a disc has a "+" at its centre (the point the penalty tests against the
    ellipses), a rectangle or polygon is tested whole (docs/OBSTACLES.md)."""
    centre_labelled = False
    for j, o in enumerate(scenario.obstacles):
        ax.add_patch(obstacle_patch(o, facecolor="0.55", edgecolor="k", lw=1.0, alpha=0.85, zorder=3,
                                    label=(("obstacle (radius r)" if o.shape == "disc" else "obstacle")
                                           if j == 0 else None)))
        if isinstance(o, Obstacle):
            ax.plot(o.x, o.y, "k+", ms=10, mew=1.5, zorder=4,
                    label=None if centre_labelled else "obstacle centre (tested by the penalty)")
            centre_labelled = True
        ax.annotate(f"O{j}", o.centre, xytext=(6, 6), textcoords="offset points", fontsize=8, zorder=4)


def _draw_ellipses(ax: Axes, traj: Trajectory, scenario: Scenario, every: float, cmap: Any) -> bool:
    """The checked links' inflated ellipses every ``every`` seconds, coloured by time; whether any."""
    checked = [link.name for link in scenario.links if link.checked]
    frames = _frame_indices(traj.time, traj.states, every, scenario.link("arm").length)
    if not checked or not len(frames):
        return False
    t_end = float(traj.time[-1])
    ell = link_ellipses(traj.states[frames], scenario)
    for name in checked:
        e = ell[name]
        for i, k in enumerate(frames):
            frac = float(traj.time[k]) / t_end if t_end > 0 else 1.0
            ax.add_patch(Ellipse((float(e.xc[i]), float(e.yc[i])), 2 * e.a, 2 * e.b,
                                 angle=math.degrees(float(e.angle[i])), fill=False,
                                 edgecolor=cmap(frac), alpha=0.45 + 0.55 * frac, lw=1.0, zorder=2,
                                 label=(f"{name} ellipse (eq. 28 + d) every {every:g} s while moving"
                                        if i == len(frames) - 1 else None)))
    return True


def _draw_arm(ax: Axes, traj: Trajectory, scenario: Scenario) -> None:
    """The pivot and tip paths, and the arm bar at the start, the end and (dotted) the goal."""
    states, arm_length = traj.states, scenario.link("arm").length
    x, y, th = states[:, 0], states[:, 1], states[:, 2]
    ax.plot(x, y, color="tab:blue", lw=1.4, zorder=5, label="pivot path (x, y)")
    ax.plot(x + arm_length * np.cos(th), y + arm_length * np.sin(th), color="tab:red", lw=1.4, zorder=5,
            label="tip path")

    def bar(q: Sequence[float] | np.ndarray, **kw: Any) -> None:
        xe, ye = q[0] + arm_length * math.cos(q[2]), q[1] + arm_length * math.sin(q[2])
        ax.plot([q[0], xe], [q[1], ye], solid_capstyle="round", zorder=6, **kw)

    if len(states):
        bar(states[0], color="0.15", lw=4, label=f"arm at start (t = {traj.time[0]:g} s)")
        bar(states[-1], color="tab:purple", lw=4, label=f"arm at end (t = {float(traj.time[-1]):g} s)")
    bar(scenario.goal_q, color="k", lw=2, ls=":", label="arm at goal")
    ax.plot(*scenario.q0[:2], "o", color="0.15", ms=8, zorder=7, label="start pivot")
    ax.plot(*scenario.goal_q[:2], "*", color="tab:green", mec="k", ms=14, zorder=7, label="goal pivot")


def _draw_closest_approach(ax: Axes, traj: Trajectory, scenario: Scenario, clearance: Any) -> str:
    """The link at the closest approach, the gap and its annotation; returns the title's extra line."""
    k = int(np.argmin(np.abs(traj.time - clearance.time)))
    rect = link_rectangles(traj.states[k], scenario)[clearance.link]
    obstacle = scenario.obstacles[clearance.obstacle]
    ax.add_patch(Polygon(_rect_corners(float(rect.xc), float(rect.yc), float(rect.angle), rect.half_l, rect.half_w),
                         closed=True, facecolor="gold", edgecolor="darkorange", lw=1.2, zorder=6,
                         label=f"{clearance.link} at closest approach"))
    on_rect, on_circle = _closest_points(rect, obstacle)
    if clearance.min_clearance > 0:  # the gap itself; an overlap has no gap to draw
        ax.plot([on_rect[0], on_circle[0]], [on_rect[1], on_circle[1]], color="crimson", lw=1.5, zorder=8)
    ax.plot(*on_rect, "x", color="crimson", ms=9, mew=2, zorder=8, label="closest approach")
    word = "clearance" if clearance.min_clearance > 0 else "OVERLAP"
    ax.annotate(f"{word} {clearance.min_clearance:.4f} m\n{clearance.link} – O{clearance.obstacle}"
                f" at t = {clearance.time:.2f} s",
                (on_rect[0], on_rect[1]), xytext=(30, -40), textcoords="offset points", fontsize=8, zorder=9,
                color="crimson", arrowprops={"arrowstyle": "->", "color": "crimson"},
                bbox={"boxstyle": "round", "fc": "white", "ec": "crimson", "alpha": 0.9})
    return (f"\nmin exact clearance {clearance.min_clearance:.4f} m "
            f"({'collision free' if clearance.collision_free else 'COLLISION'})")


def plot_xy(traj: Trajectory, scenario: Scenario, path: str | Path, clearance: Any = None,
            every: float = 1.0) -> Path:
    """Fig. 7/9: the X-Y plane: obstacles, the checked links' inflated ellipses (eq. 28 + margin d)
    every ``every`` seconds coloured by time (light = early), the pivot and tip paths, the arm at
    the start, the end and the goal, and with a ``geometry.Clearance`` the closest approach."""
    fig, (ax,) = _figure(8, 7.5)
    t_end = float(traj.time[-1]) if len(traj.time) else 1.0
    cmap = _colormap_cut(_colormap("Greens"), 0.3, 1.0)
    _draw_obstacles(ax, scenario)
    with_ellipses = _draw_ellipses(ax, traj, scenario, every, cmap)
    _draw_arm(ax, traj, scenario)
    title_extra = ""
    if clearance is not None and clearance.obstacle is not None and clearance.time is not None:
        title_extra = _draw_closest_approach(ax, traj, scenario, clearance)
    if with_ellipses:
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        fig.colorbar(ScalarMappable(norm=Normalize(0.0, t_end), cmap=cmap), ax=ax, shrink=0.6,
                     label="ellipse time [s]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{scenario.name}: path of the elliptical model and the manipulator tip{title_extra}",
                 fontsize=10)
    fig.legend(loc="outside lower center", ncol=3, fontsize=7, framealpha=0.9)
    return _save(fig, path)


def _colormap(name: str) -> Colormap:
    from matplotlib import colormaps

    return colormaps[name]


def _colormap_cut(cmap: Colormap, low: float, high: float) -> ListedColormap:
    """The part low..high of a colormap (so that early ellipses stay visible)."""
    from matplotlib.colors import ListedColormap

    return ListedColormap(cmap(np.linspace(low, high, 256)))


# --------------------------------------------------------------------------- Fig. 8


_GEN_KEYS = ("gen", "generation")
_BEST_KEYS = ("best", "min", "best_fitness")
_MEAN_KEYS = ("mean", "avg", "average", "mean_fitness")


def _column(rows: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> np.ndarray | None:
    for key in keys:
        if rows and all(key in row for row in rows):
            values = []
            for row in rows:
                try:
                    values.append(float(row[key]))
                except (TypeError, ValueError):
                    values.append(math.nan)
            return np.array(values)
    return None


def fitness_history(rows: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Generation, best and mean columns of logbook rows.

    Generation key: gen or generation (else 0, 1, ...); best: best, min or best_fitness;
    mean: mean, avg, average or mean_fitness.  Missing columns are None.
    """
    gen = _column(rows, _GEN_KEYS)
    if gen is None:
        gen = np.arange(len(rows), dtype=float)
    return gen, _column(rows, _BEST_KEYS), _column(rows, _MEAN_KEYS)


def _positive(values: np.ndarray) -> np.ndarray:
    """Values usable on a log axis (non-finite or <= 0 become NaN, i.e. gaps)."""
    return np.where(np.isfinite(values) & (values > 0), values, np.nan)


def plot_fitness(logbook_rows: Sequence[Mapping[str, Any]] | None, path: str | Path,
                 other: Sequence[Mapping[str, Any]] | None = None,
                 labels: Sequence[str] = ("run", "other")) -> Path:
    """Fig. 8: best (solid) and mean (dashed) fitness per generation, log y axis.

    ``other`` adds a second history on the same axes (e.g. another GA profile), named by
    ``labels``.  Failed (inf) or non-positive values are left as gaps.  Without any rows the
    figure says so.
    """
    fig, (ax,) = _figure(8, 4.5)
    histories = [(logbook_rows or [], labels[0] if labels else "run", "tab:blue")]
    if other is not None:
        histories.append((other, labels[1] if len(labels) > 1 else "other", "tab:red"))
    drawn = False
    finals = []
    for rows, label, color in histories:
        if not rows:
            continue
        gen, best, mean = fitness_history(rows)
        name = f"{label}: " if other is not None else ""
        if best is not None and np.any(np.isfinite(_positive(best))):
            ax.plot(gen, _positive(best), color=color, lw=1.8, label=f"{name}best fitness")
            drawn = True
            finite = best[np.isfinite(best)]
            if finite.size:
                finals.append(f"{label} best {finite.min():.4g}")
        if mean is not None and np.any(np.isfinite(_positive(mean))):
            ax.plot(gen, _positive(mean), color=color, lw=1.0, ls="--", alpha=0.8,
                    label=f"{name}mean fitness (finite)")
            drawn = True
    if drawn:
        ax.set_yscale("log")
        ax.legend(loc="best", fontsize=8)
    else:
        ax.text(0.5, 0.5, "no GA history in this run\n(logbook is empty)", ha="center", va="center",
                transform=ax.transAxes, fontsize=12, color="0.3")
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness (eq. 30) [-]")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title("evolutionary history" + (f"\n{', '.join(finals)}" if finals else ""), fontsize=10)
    return _save(fig, path)


# --------------------------------------------------------------------------- laws


def plot_laws(traj: Trajectory, genes: Genes, scenario: Scenario, path: str | Path) -> Path:
    """Top: the active law per gene as a step plot (switch count in the title).  Bottom: the
    carriage forces fx, fy against time with the +-f_max limit; saturated rows are marked."""
    fig, (ax_law, ax_force) = _figure(9, 6, rows=2, sharex=True)
    g = np.asarray(genes).astype(int).reshape(-1)
    edges = np.arange(len(g) + 1) * scenario.gene_duration
    switches = int(np.count_nonzero(g[1:] != g[:-1]))
    ax_law.stairs(g, edges, color="tab:blue", lw=1.4, baseline=None)
    used = sorted(set(g.tolist()) | {1, 2, 3})
    ax_law.set_yticks(used, [LAW_LABELS.get(k, str(k)) for k in used])
    ax_law.set_ylim(min(used) - 0.4, max(used) + 0.4)
    ax_law.set_ylabel("active control law")
    ax_law.grid(True, alpha=0.3)
    share = ", ".join(f"law {k}: {np.mean(g == k):.0%}" for k in (1, 2, 3))
    ax_law.set_title(f"{scenario.name}: switching sequence, {switches} switches "
                     f"({len(g)} genes of {scenario.gene_duration:g} s; {share})", fontsize=10)

    f_max = scenario.controller.f_max
    ax_force.plot(traj.time, traj.forces[:, 0], color="tab:blue", lw=1.0, label="$f_x$ [N]")
    ax_force.plot(traj.time, traj.forces[:, 1], color="tab:orange", lw=1.0, label="$f_y$ [N]")
    for sign in (1, -1):
        ax_force.axhline(sign * f_max, color="crimson", ls="--", lw=1.0,
                         label=f"±$f_{{max}}$ = {f_max:g} N" if sign > 0 else None)
    if np.any(traj.saturated):
        ts = traj.time[traj.saturated]
        ax_force.plot(ts, np.full(ts.shape, f_max * 1.05), "|", color="crimson", ms=6,
                      label=f"saturated ({int(np.count_nonzero(traj.saturated))} steps)")
    ax_force.set_ylim(-1.15 * f_max, 1.15 * f_max)
    ax_force.set_ylabel("force [N]")
    ax_force.set_xlabel("time [s]")
    ax_force.grid(True, alpha=0.3)
    ax_force.legend(loc="upper right", fontsize=8, ncol=2)
    ax_force.set_xlim(0.0, scenario.timing.t_end)
    ax_force.set_title("carriage forces", fontsize=10)
    return _save(fig, path)


# --------------------------------------------------------------------------- Fig. 3


def plot_single_laws(trajectories: Mapping[int, Trajectory], scenario: Scenario, path: str | Path) -> Path:
    """Fig. 3: one panel per law applied alone (law 1 top, 2 middle, 3 bottom), x, y, theta vs time."""
    laws = sorted(trajectories)
    fig, axes = _figure(8, 2.8 * max(len(laws), 1) + 0.5, rows=max(len(laws), 1), sharex=True)
    for ax, law in zip(axes, laws):
        traj = trajectories[law]
        _draw_coordinates(ax, traj, ("x", "y", "theta"), (0, 1, 2), scenario.goal_q)
        ax.set_ylabel("position [m], angle [rad]", fontsize=8)
        ax.set_title(f"control law {LAW_LABELS.get(law, str(law))} alone — "
                     f"{_final_text(traj, ('x', 'y', 'theta'), (0, 1, 2))}", fontsize=9)
        if ax is not axes[-1]:
            ax.set_xlabel("")
    axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    fig.suptitle(f"{scenario.name}: time responses of $x$, $y$, $\\theta$ using each elemental controller alone",
                 fontsize=10)
    return _save(fig, path)


# --------------------------------------------------------------------------- run folder


def plot_run(run_dir: str | Path) -> list[Path]:
    """(Re)draw a run folder's figures from read_run: states, velocities, xy, fitness, laws and the
    stroboscopic picture of the robot (``robot_view.strobe_figure``) (.png).

    The closest approach in xy.png is recomputed from the trajectory (geometry.clearance).
    """
    from .robot_view import strobe_figure   # it draws with this module's labels: imported here
    from .geometry import clearance as exact_clearance

    run_dir = Path(run_dir)
    data = read_run(run_dir)
    traj, scenario = data.trajectory, data.scenario
    gap = exact_clearance(traj.time, traj.states, scenario)
    return [
        plot_states(traj, scenario, run_dir / "states.png"),
        plot_velocities(traj, run_dir / "velocities.png"),
        plot_xy(traj, scenario, run_dir / "xy.png", clearance=gap),
        plot_fitness(data.logbook, run_dir / "fitness.png"),
        plot_laws(traj, data.genes, scenario, run_dir / "laws.png"),
        strobe_figure(data, run_dir / "strobe.png"),
    ]
