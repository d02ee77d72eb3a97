"""One `bound` run: build the relaxed problem, solve it from every start, round the best alpha
(sum-up rounding and CIA at each switch limit, open loop; tracking rounding of its trajectory,
closed loop), evaluate the schedules through PPRSCTM.fmu, and write the folder (``command.py``
names its files)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_write_text
from ..evaluation import Evaluation, Evaluator
from ..results import sequence_text
from ..scenario import Scenario
from . import rounding
from .command import (ALPHA_FILE, FIGURE_FILE, NOT_CONVERGED, WORDING, BoundSettings, alpha_csv, best_solution,
                      ipopt_options, solution_record, solve_all, start_points, write_bound)
from .problem import RelaxedProblem
from .tracking import PRESETS, tracking_rounding


def rounded_schedules(alpha: np.ndarray, duration: float, limits: tuple[int, ...]) -> list[dict[str, Any]]:
    """Sum-up rounding and one CIA rounding per switch limit: {name, method, genes, deviation, ...}."""
    out: list[dict[str, Any]] = []
    sur = rounding.sum_up_rounding(alpha, duration)
    out.append({"name": "rounded-sur", "method": "sum-up rounding", "max_switches": None, "genes": sur,
                "deviation": rounding.deviation(alpha, sur, duration), "proven_optimal": None})
    for m in limits:
        r = rounding.cia_rounding(alpha, duration, m)
        out.append({"name": f"rounded-cia-{m}", "method": r.method, "max_switches": m, "genes": r.schedule,
                    "deviation": r.deviation, "proven_optimal": r.proven_optimal})
    return out


def evaluation_record(s: Scenario, e: Evaluation) -> dict[str, Any]:
    """What bound.json says of a schedule evaluated through the FMU."""
    goal = [*s.goal_q, *s.goal_qd]
    return {"fitness": e.total, "tracking": e.tracking, "penalty": e.penalty, "switches": e.switches,
            "collision_free": e.ok and e.collisions == 0, "collisions": e.collisions, "error": e.error,
            "final_error": [abs(x - g) for x, g in zip(e.final_state, goal)]}


def plot_alpha(path: Path, alpha: np.ndarray, duration: float, ga_genes: np.ndarray | None) -> None:
    """Stacked alpha over time, and the GA's schedule below it when there is one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = duration * np.arange(alpha.shape[0] + 1)
    rows = 2 if ga_genes is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.6 * rows), sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.stackplot(t, *[np.append(alpha[:, i], alpha[-1, i]) for i in range(3)], step="post",
                 labels=[f"law {k}" for k in (1, 2, 3)])
    ax.set(ylabel="relaxed alpha", ylim=(0, 1), title="relaxed law weights (best start)")
    ax.legend(loc="upper right", ncol=3, fontsize="small")
    if ga_genes is not None:
        axes[1, 0].step(t, np.append(ga_genes, ga_genes[-1]), where="post")
        axes[1, 0].set(ylabel="GA law", yticks=[1, 2, 3])
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_bound(s: Scenario, folder: Path, settings: BoundSettings, ga_genes: np.ndarray | None = None,
              ga_fitness: float | None = None) -> dict[str, Any]:
    """The whole command into ``folder`` (which exists); returns bound.json's record."""
    from ..modelica import plant_function

    t0 = time.perf_counter()
    problem = RelaxedProblem(s, plant_function(), ipopt_options(settings))
    build = time.perf_counter() - t0
    solutions = solve_all(problem, start_points(s, settings, ga_genes))
    best, converged = best_solution(solutions)
    duration = s.gene_duration
    atomic_write_text(folder / ALPHA_FILE, alpha_csv(best.alpha, duration))
    rounded = rounded_schedules(best.alpha, duration, tuple(settings.max_switches))
    relaxed_states = problem.trajectory(best.alpha)[0]
    for name, weights in PRESETS.items():
        rounded.append({"name": f"rounded-{name}", "method": "tracking rounding (greedy, one gene ahead)",
                        "max_switches": None, "tracking_weights": list(weights), "deviation": None,
                        "proven_optimal": None, "genes": tracking_rounding(problem, relaxed_states, weights)})
    with Evaluator(s) as ev:
        for r in rounded:
            atomic_write_text(folder / f"{r['name']}.csv", sequence_text(r["genes"], duration))
            r.update(evaluation_record(s, ev.evaluate(r["genes"])))
            r["file"] = f"{r.pop('name')}.csv"
            del r["genes"]
    plot_alpha(folder / FIGURE_FILE, best.alpha, duration, ga_genes)
    record: dict[str, Any] = {
        "scenario": s.name, "kind": WORDING if converged else NOT_CONVERGED, "converged": converged,
        "relaxed_value": best.value, "best_start": best.start,
        "starts": [solution_record(x) for x in solutions], "rounded": rounded,
        "settings": {"starts": settings.starts, "seed": settings.seed, "max_switches": list(settings.max_switches),
                     "jit": settings.jit, "max_iter": settings.max_iter},
        "build_seconds": build, "wall_time_s": time.perf_counter() - t0,
        "grid": {"genes": problem.grid.genes, "substeps": problem.grid.substeps,
                 "obstacle_constraints": int(np.sum(np.isfinite(problem.lbg))) - 7 * problem.grid.genes - 6},
    }
    feasible = [r for r in rounded if r["collision_free"]]
    record["best_rounded"] = min(feasible, key=lambda r: r["fitness"])["file"] if feasible else None
    if ga_fitness is not None:
        record["ga"] = {"fitness": ga_fitness, "gap": (ga_fitness - best.value) / best.value if converged else None}
    write_bound(folder, record)
    return record
