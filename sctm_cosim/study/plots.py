"""A study's figures, from its folder alone (study.csv, settings.json, points/): a map of success
and fitness over the start poses when an axis moves the start, and fitness, exact clearance and
final error against each numeric parameter axis, one line per seed (and per value of the other
axes).  `sctm-cosim plot-study DIR` redraws them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..scenario import Scenario, load_scenario  # noqa: E402
from .folder import SETTINGS_FILE, point_file  # noqa: E402
from .table import TABLE_FILE, read_table  # noqa: E402

START_FIGURE = "study_start_poses.png"


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def _span(values: list[float]) -> tuple[float, float]:
    """Axis limits around ``values`` with a margin (every start pose and the goal in view)."""
    lo, hi = min(values), max(values)
    pad = 0.08 * max(hi - lo, 0.1)
    return lo - pad, hi + pad


def _start_map(folder: Path, rows: list[dict[str, str]], seeds: list[int]) -> Path:
    """Start poses (x0, y0) per seed: filled = success, cross = not; colour = log10 eq. (30)."""
    scenarios: dict[str, Scenario] = {}
    for r in rows:
        label = f"p{int(r['point']):03d}"
        if label not in scenarios:
            scenarios[label] = load_scenario(point_file(folder, label))
    from ..robot_view import draw_obstacles

    fig, axes = plt.subplots(1, len(seeds), figsize=(5.0 * len(seeds), 4.6), squeeze=False, sharey=True)
    fits = [math.log10(v) for v in (_float(r["fitness"]) for r in rows) if v > 0 and math.isfinite(v)]
    lo, hi = (min(fits), max(fits)) if fits else (0.0, 1.0)
    scatter = None
    for ax, seed in zip(axes[0], seeds):
        mine = [r for r in rows if int(r["seed"]) == seed]
        for ok, marker in ((True, "o"), (False, "X")):
            pick = [r for r in mine if (r["success"] == "true") == ok]
            xs = [scenarios[f"p{int(r['point']):03d}"].q0[0] for r in pick]
            ys = [scenarios[f"p{int(r['point']):03d}"].q0[1] for r in pick]
            cs = [math.log10(max(_float(r["fitness"]), 1e-300)) if r["fitness"] else hi for r in pick]
            scatter = ax.scatter(xs, ys, c=cs, cmap="viridis", vmin=lo, vmax=hi, marker=marker, s=60,
                                 edgecolors="k", linewidths=0.5, zorder=4,
                                 label="succeeds (collision-free, converged, meets the targets)" if ok else "does not")
        first = next(iter(scenarios.values()))
        draw_obstacles(ax, first, alpha=0.5)
        ax.plot(*first.goal_q[:2], marker="*", color="r", ms=12, ls="none", zorder=5, label="goal")
        ax.set_title(f"seed {seed}: {sum(r['success'] == 'true' for r in mine)} of {len(mine)} succeed")
        ax.set_xlabel("x0 [m]")
        ax.set_xlim(*_span([s.q0[0] for s in scenarios.values()] + [first.goal_q[0]]))
        ax.set_ylim(*_span([s.q0[1] for s in scenarios.values()] + [first.goal_q[1]]))
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("y0 [m]")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.2)
    if scatter is not None:
        fig.colorbar(scatter, ax=list(axes[0]), label="log10 eq. (30)")
    path = folder / START_FIGURE
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _parameter_plot(folder: Path, rows: list[dict[str, str]], field: str, others: list[str],
                    categories: list[str] | None = None) -> Path:
    """eq. (30), exact min clearance and final error against ``field``'s value (or, for values
    that are not numbers, such as obstacle lists, against their number in the axis)."""
    def x_of(r: dict[str, str]) -> float:
        return float(categories.index(r[field])) if categories is not None else _float(r[field])

    fig, axes = plt.subplots(3, 1, figsize=(6.4, 8.0), sharex=True)
    groups: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        key = ", ".join([f"seed {r['seed']}", *(f"{o} = {r[o]}" for o in others)])
        groups.setdefault(key, []).append(r)
    for key, members in groups.items():
        members.sort(key=x_of)
        x = [x_of(r) for r in members]
        err = [max(_float(r["position_error"]), _float(r["velocity_error"])) for r in members]
        axes[0].plot(x, [_float(r["fitness"]) for r in members], marker="o", label=key)
        axes[1].plot(x, [_float(r["min_clearance"]) for r in members], marker="o")
        axes[2].plot(x, err, marker="o")
    axes[0].set_ylabel("eq. (30)")
    axes[0].set_yscale("log")
    axes[1].set_ylabel("exact min clearance [m]")
    axes[1].axhline(0.0, color="r", lw=0.8)
    axes[2].set_ylabel("final max error")
    axes[2].set_yscale("log")
    axes[2].axhline(1e-3, color="r", lw=0.8, ls="--", label="target 1e-3")
    xs = [x_of(r) for r in rows]
    if categories is not None:
        axes[2].set_xticks(range(len(categories)), [f"value {k}" for k in range(len(categories))])
    elif xs and min(xs) > 0 and max(xs) / min(xs) >= 100:
        axes[2].set_xscale("log")
    axes[2].set_xlabel(field if categories is None else f"{field} (the axis's values in order)")
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = folder / f"study_{field.replace('.', '_').replace('[', '_').replace(']', '')}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_study(folder: str | Path) -> list[Path]:
    """Draw the study folder's figures; returns their paths."""
    folder = Path(folder)
    settings = json.loads((folder / SETTINGS_FILE).read_text())
    _, rows = read_table(folder / TABLE_FILE)
    rows = [r for r in rows if r["status"] == "done"]
    if not rows:
        return []
    fields = [a["field"] for a in settings["axes"]]
    out = []
    if any(f.startswith("initial.q") for f in fields):
        out.append(_start_map(folder, rows, list(settings["seeds"])))
    for a in settings["axes"]:
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in a["values"])
        if a["field"].startswith("initial.q"):
            continue
        from .table import cell

        categories = None if numeric else [cell(v) for v in a["values"]]
        out.append(_parameter_plot(folder, rows, a["field"], [f for f in fields if f != a["field"]], categories))
    return out
