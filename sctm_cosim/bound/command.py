"""`sctm-cosim bound`: the relaxed problem solved from several starts, rounded to schedules, and
every rounded schedule evaluated through PPRSCTM.fmu like any candidate; written to one folder.

Files: ``relaxed_alpha.csv`` (the best start's law weights per gene), ``rounded-*.csv`` (in the
``best_sequence.csv`` format), ``bound.png`` (alpha over time, against a GA schedule if one is
given), and ``bound.json`` last, which marks the folder complete.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..atomic import atomic_write_text
from ..results import csv_text, json_safe, package_versions
from ..scenario import Scenario
from .problem import RelaxedProblem, Solution

BOUND_FILE = "bound.json"
ALPHA_FILE = "relaxed_alpha.csv"
FIGURE_FILE = "bound.png"
WORDING = ("local bound: IPOPT found a local optimum of the relaxed problem; it bounds eq. (30) of every "
           "collision-free schedule from below only if it is the global one, which is not certified")
NOT_CONVERGED = ("no bound: no IPOPT start converged to a feasible point; relaxed_value is the value of "
                 "the least infeasible solve (see starts), which bounds nothing")


@dataclass(frozen=True)
class BoundSettings:
    """What `bound` solves and rounds."""

    starts: int = 3                        # IPOPT starts: the GA schedule if given, uniform, random
    seed: int = 1                          # of the random starts
    max_switches: Sequence[int] = (10, 20, 40, 80)   # one CIA rounding per limit
    jit: bool = True                       # compile the NLP's functions (C compiler; 10x faster)
    max_iter: int = 800
    ipopt: dict[str, Any] = field(default_factory=dict)


def ipopt_options(settings: BoundSettings) -> dict[str, Any]:
    """IPOPT and CasADi options: a limited-memory Hessian (the exact one costs 30x an iteration);
    since L-BFGS does not drive the dual infeasibility down to a tight tolerance on the full
    cases, a solve also ends (Solved_To_Acceptable_Level) once the constraints hold to 1e-6 and
    the objective has moved less than 1e-6 relative for 15 iterations (docs/BOUND.md)."""
    opts: dict[str, Any] = {"ipopt.max_iter": settings.max_iter, "ipopt.hessian_approximation": "limited-memory",
                            "ipopt.honor_original_bounds": "yes",   # alpha in [0, 1] exactly
                            "ipopt.mu_strategy": "adaptive", "ipopt.tol": 1e-6,
                            "ipopt.acceptable_tol": 1e6, "ipopt.acceptable_iter": 15,
                            "ipopt.acceptable_obj_change_tol": 1e-6, "ipopt.acceptable_constr_viol_tol": 1e-6,
                            "ipopt.acceptable_compl_inf_tol": 1.0}
    if settings.jit:
        opts.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"], "verbose": False}})
    opts.update(settings.ipopt)
    return opts


def start_points(s: Scenario, settings: BoundSettings, ga_genes: np.ndarray | None) -> list[tuple[str, np.ndarray]]:
    """(name, alpha0) of every start: the GA schedule one-hot if given, uniform weights, then random
    schedules of 4 to 40 runs, one-hot (seeded by ``settings.seed``)."""
    G = s.gene_count
    out: list[tuple[str, np.ndarray]] = []
    if ga_genes is not None:
        out.append(("ga", np.eye(3)[np.asarray(ga_genes) - 1]))
    out.append(("uniform", np.full((G, 3), 1.0 / 3.0)))
    rng = np.random.default_rng(settings.seed)
    k = 0
    while len(out) < settings.starts:
        runs = int(rng.integers(4, 41))
        cuts = np.sort(rng.choice(np.arange(1, G), size=min(runs - 1, G - 1), replace=False))
        laws = rng.integers(1, 4, len(cuts) + 1)
        genes = np.repeat(laws, np.diff(np.concatenate([[0], cuts, [G]])))
        out.append((f"random-{k}", np.eye(3)[genes - 1]))
        k += 1
    return out[:max(1, settings.starts)]


def solve_all(problem: RelaxedProblem, starts: list[tuple[str, np.ndarray]]) -> list[Solution]:
    """IPOPT from every start (one after the other: the NLP's map already uses both cores)."""
    return [problem.solve(alpha0, name) for name, alpha0 in starts]


FEASIBLE = 1e-6
"""The largest constraint violation of a solve that counts as feasible."""


def best_solution(solutions: list[Solution]) -> tuple[Solution, bool]:
    """The lowest value among the converged, feasible solves, and True; if there is none, the
    solve of the smallest violation, and False: its value is then no bound at all."""
    good = [s for s in solutions if s.success and s.max_violation <= FEASIBLE and np.isfinite(s.value)]
    if good:
        return min(good, key=lambda s: s.value), True
    return min(solutions, key=lambda s: (s.max_violation, s.value)), False


def alpha_csv(alpha: np.ndarray, duration: float) -> str:
    """relaxed_alpha.csv: gene, its start time, and the three weights."""
    return csv_text(("gene", "t_start", "alpha_1", "alpha_2", "alpha_3"),
                    ((i, format(i * duration, ".17g"), *(format(float(a), ".17g") for a in row))
                     for i, row in enumerate(alpha)))


def write_bound(folder: Path, record: dict[str, Any]) -> Path:
    """bound.json, last: its presence marks the folder complete."""
    path = folder / BOUND_FILE
    record = {**record, "versions": package_versions(), "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    atomic_write_text(path, json.dumps(json_safe(record), indent=2, allow_nan=False) + "\n")
    return path


def solution_record(sol: Solution) -> dict[str, Any]:
    return {"start": sol.start, "relaxed_value": sol.value, "status": sol.status, "success": sol.success,
            "iterations": sol.iterations, "seconds": sol.seconds, "max_violation": sol.max_violation}
