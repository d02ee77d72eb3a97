"""A policy's figures: its membership functions (one panel per input, each rule's Gaussian in
its law's colour), the training's best score per generation, and a map of the final error over
a grid of start poses (x0, y0 at a few theta0), computed by the native driver."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..plotting import DPI, _figure, _save
from ..scenario import Scenario
from .encoding import SCALES
from .episodes import GOAL_TOL, final_errors
from .spec import INPUTS, Policy

LAW_COLOURS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green"}
MAP_THETAS = (-math.pi / 2, 0.0, math.pi / 2, math.pi)
MAP_POINTS = 15


def _row(width: float, height: float, n: int) -> tuple[Figure, np.ndarray]:
    """A figure on the Agg canvas with ``n`` axes side by side."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(1, n, squeeze=False)[0]


def plot_memberships(policy: Policy, path: Path) -> Path:
    used = [i for i, n in enumerate(INPUTS) if n in policy.inputs]
    fig, axes = _row(3.2 * len(used), 2.8, len(used))
    for ax, i in zip(axes, used):
        span = 2.0 * SCALES[i]
        e = np.linspace(-span, span, 400)
        for rule in policy.rules:
            ax.plot(e, np.exp(-0.5 * ((e - rule.centre[i]) / rule.width[i]) ** 2), color=LAW_COLOURS[rule.law],
                    lw=1.2)
        ax.set_xlabel(INPUTS[i])
        ax.set_ylim(0, 1.05)
    axes[0].set_ylabel("membership")
    for law, colour in LAW_COLOURS.items():
        axes[0].plot([], [], color=colour, label=f"law {law}")
    axes[0].legend(fontsize=7)
    return _save(fig, path)


def plot_scores(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    fig, axes = _figure(6.0, 3.5)
    ax = axes[0]
    gens = [r["generation"] for r in rows]
    ax.plot(gens, [r["best_so_far"] for r in rows], label="best so far")
    ax.plot(gens, [r["median"] for r in rows], label="median of the generation", alpha=0.6)
    ax.set_xlabel("generation")
    ax.set_ylabel("mean log10(1 + eq. 30)")
    ax.legend()
    return _save(fig, path)


def final_error_grid(scenario: Scenario, policy: Policy, n: int = MAP_POINTS,
                     thetas: Sequence[float] = MAP_THETAS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x0 values, y0 values, final max error [theta, y, x]) over the scenario's goal +- 0.5 m."""
    from ..native import NativeEvaluator, SCTMPolicy

    native, c_policy = NativeEvaluator(scenario), SCTMPolicy.of(policy)
    xs = scenario.goal_q[0] + np.linspace(-0.5, 0.5, n)
    ys = scenario.goal_q[1] + np.linspace(-0.5, 0.5, n)
    err = np.empty((len(thetas), n, n))
    for k, th in enumerate(thetas):
        for a, y in enumerate(ys):
            for b, x in enumerate(xs):
                f, _, _, z = native.policy_episode(c_policy, (x, y, th, 0.0, 0.0, 0.0))
                err[k, a, b] = max(final_errors(scenario, z))
    return xs, ys, err


def plot_final_error_map(scenario: Scenario, policy: Policy, path: Path) -> Path:
    xs, ys, err = final_error_grid(scenario, policy)
    fig, axes = _row(3.2 * len(MAP_THETAS), 3.2, len(MAP_THETAS))
    shown = np.log10(np.clip(np.nan_to_num(err, posinf=1e3), 1e-6, 1e3))
    for ax, th, e in zip(axes, MAP_THETAS, shown):
        im = ax.pcolormesh(xs, ys, e, vmin=-4, vmax=1, cmap="viridis", shading="nearest")
        ax.contour(xs, ys, e, levels=[math.log10(GOAL_TOL)], colors="w", linewidths=0.8)
        ax.set_title(f"theta0 = {th:.2f}", fontsize=9)
        ax.set_xlabel("x0 [m]")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y0 [m]")
    fig.colorbar(im, ax=list(axes), label="log10 final max error (white: 1e-2)")
    return _save(fig, path)


def plot_training(folder: Path, scenario: Scenario, policy: Policy, rows: Sequence[dict[str, Any]]) -> list[Path]:
    return [plot_memberships(policy, folder / "memberships.png"), plot_scores(rows, folder / "training.png"),
            plot_final_error_map(scenario, policy, folder / "final_error_map.png")]


def plot_start_outcomes(scenario: Scenario, results: Sequence[Any], path: Path) -> Path:
    """The evaluated start poses (x0, y0): filled = success, cross = not; colour = theta0."""
    from ..plotting import _draw_obstacles

    fig, axes = _figure(5.0, 4.5)
    ax = axes[0]
    ok = [r for r in results if r.success]
    bad = [r for r in results if not r.success]
    kw = {"c": None, "cmap": "twilight", "vmin": -math.pi, "vmax": math.pi}
    if ok:
        sc = ax.scatter([r.start[0] for r in ok], [r.start[1] for r in ok], marker="o", s=18,
                        **{**kw, "c": [r.start[2] for r in ok]}, label=f"success ({len(ok)})")
    if bad:
        sc = ax.scatter([r.start[0] for r in bad], [r.start[1] for r in bad], marker="x", s=18,
                        **{**kw, "c": [r.start[2] for r in bad]}, label=f"not ({len(bad)})")
    _draw_obstacles(ax, scenario)
    ax.plot([scenario.goal_q[0]], [scenario.goal_q[1]], "k*", ms=10, label="goal")
    fig.colorbar(sc, ax=ax, label="theta0 [rad]")
    ax.set_xlabel("x0 [m]")
    ax.set_ylabel("y0 [m]")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)
