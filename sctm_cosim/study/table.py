"""study.csv: one row per point and seed, from its run folder's summary.json: the axis values,
the seed, eq. (30) and its parts, switches, final errors, the exact minimum clearance, the
verdicts, the wall time and the folder.  Rewritten atomically as runs finish."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Sequence

from ..atomic import atomic_write_text
from ..results import csv_text
from .spec import Point, Study

TABLE_FILE = "study.csv"
RESULT_COLUMNS = ("fitness", "tracking", "penalty", "switches", "position_error", "velocity_error",
                  "min_clearance", "collision_free", "converged", "meets_targets", "success", "wall_time_s",
                  "evaluations", "status", "message", "run_dir")
"""After ``point``, ``seed`` and one column per axis.  ``success``: collision-free, converged and
meeting the targets (final max|q - q_d| and max|q'| <= 1e-3, ``convergence.TARGET``)."""


def header(study: Study) -> list[str]:
    return ["point", "seed", *(a.field for a in study.axes), *RESULT_COLUMNS]


def cell(value: Any) -> str:
    """A value as CSV text: numbers exactly (repr), booleans as true/false, arrays as JSON."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def result_row(summary: dict[str, Any] | None) -> dict[str, Any]:
    """The result columns of a complete run's summary (empty for a run without one)."""
    if summary is None:
        return {}
    conv = summary.get("convergence") or {}
    pos = max((summary.get("final_position_error") or {"-": math.nan}).values())
    vel = max((summary.get("final_velocity") or {"-": math.nan}).values())
    fit = summary.get("fitness") or {}
    free, converged, meets = summary.get("collision_free"), conv.get("converged"), conv.get("meets_targets")
    return {"fitness": fit.get("total"), "tracking": fit.get("tracking"), "penalty": fit.get("penalty"),
            "switches": summary.get("switches"), "position_error": pos, "velocity_error": vel,
            "min_clearance": summary.get("min_clearance"), "collision_free": free, "converged": converged,
            "meets_targets": meets, "success": bool(free and converged and meets),
            "wall_time_s": summary.get("wall_time_s"), "evaluations": summary.get("evaluations")}


def row(study: Study, point: Point, seed: int, result: dict[str, Any], status: str, message: str,
        run_dir: str) -> list[str]:
    values = dict(point.values)
    cells: dict[str, Any] = {**result, "status": status, "message": message, "run_dir": run_dir}
    return [cell(point.index), cell(seed), *(cell(values[a.field]) for a in study.axes),
            *(cell(cells.get(c)) for c in RESULT_COLUMNS)]


def write_table(path: Path, study: Study, rows: dict[tuple[int, int], list[str]]) -> None:
    """study.csv with the rows known so far, in the study's order of points and seeds."""
    order = {(p.index, s): k for k, (p, s) in enumerate(study.runs)}
    ordered = [rows[key] for key in sorted(rows, key=lambda k: order[k])]
    atomic_write_text(path, csv_text(header(study), ordered))


def read_table(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """study.csv's header and rows (as text)."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def without_wall(rows: Sequence[dict[str, str]]) -> list[dict[str, str]]:
    """Rows without the columns that differ between identical runs (wall time, message)."""
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "message")} for r in rows]
