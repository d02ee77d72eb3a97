"""The "pareto" profile's result beside the run's best: its first front as ``front.csv`` (one row
a member: its objectives and its genes) and ``front.png`` (eq. 30 against the energy, coloured by
the switches), both written atomically."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .atomic import atomic_write_bytes, atomic_write_text

FRONT_CSV, FRONT_PNG = "front.csv", "front.png"
COLUMNS = ("member", "fitness", "tracking", "penalty", "switches", "energy_sum", "effort_sum",
           "saturated_time", "final_position_error", "final_velocity", "step_converged", "genes")


def front_rows(members: Sequence[Any], goal: Sequence[float], converged: Sequence[bool] | None = None
               ) -> list[list[Any]]:
    """The CSV rows of ``members`` (individuals with an ``evaluation``), floats exact to 17 digits;
    the final errors (max |q - q_d| and max |q'|) say what each member's savings cost in accuracy,
    ``converged`` whether it passed the convergence check's final-state test ("" if not run)."""
    rows = []
    for k, ind in enumerate(members):
        passed = "" if converged is None else str(bool(converged[k]))
        ev = ind.evaluation
        final = np.asarray(ev.final_state, dtype=float)
        position, velocity = np.max(np.abs(final[:3] - np.asarray(goal[:3]))), np.max(np.abs(final[3:]))
        rows.append([k, *(format(float(v), ".17g") for v in (ev.total, ev.tracking, ev.penalty)), ev.switches,
                     *(format(float(v), ".17g") for v in (ev.energy, ev.effort, ev.saturated_time, position, velocity)),
                     passed, "".join(str(int(g)) for g in ind)])
    return rows


def write_front(run_dir: str | Path, members: Sequence[Any], goal: Sequence[float],
                converged: Sequence[bool] | None = None) -> list[Path]:
    """front.csv and front.png of the first front ``members`` in ``run_dir`` (``goal``: x_d;
    ``converged``: each member's final-state test, drawn hollow where it failed)."""
    run_dir = Path(run_dir)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    writer.writerows(front_rows(members, goal, converged))
    atomic_write_text(run_dir / FRONT_CSV, buffer.getvalue())
    fig = Figure(figsize=(6.4, 4.8), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if members:
        fitness = np.array([ind.evaluation.total for ind in members])
        energy = np.array([ind.evaluation.energy for ind in members])
        switches = np.array([ind.evaluation.switches for ind in members])
        ok = np.ones(len(members), bool) if converged is None else np.asarray(converged, bool)
        points = ax.scatter(energy[ok], fitness[ok], c=switches[ok], cmap="viridis", s=28, edgecolors="k",
                            linewidths=0.4, label="step-converged", vmin=switches.min(), vmax=switches.max())
        if not ok.all():
            ax.scatter(energy[~ok], fitness[~ok], facecolors="none", edgecolors="0.4", s=28, linewidths=0.8,
                       label="not step-converged")
        ax.legend(loc="best", fontsize=8)
        fig.colorbar(points, ax=ax, label="law switches")
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no collision-free member", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("mechanical energy, energy_sum [J]")
    ax.set_ylabel("fitness, eq. (30)")
    ax.set_title(f"first front: {len(members)} collision-free members", fontsize=10)
    ax.grid(True, alpha=0.3)
    png = io.BytesIO()
    fig.savefig(png, format="png", metadata={"Software": None})
    atomic_write_bytes(run_dir / FRONT_PNG, png.getvalue())
    return [run_dir / FRONT_CSV, run_dir / FRONT_PNG]
