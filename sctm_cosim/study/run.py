"""``run_study``: every point and seed of a study run to its own run folder, on the chosen
back-end, with study.csv kept up to date as runs finish, the figures, and study.json last."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from ..atomic import atomic_write_text
from . import executors, folder as layout
from .point_run import DONE, INTERRUPTED, PointTask, complete_summary
from .spec import Study
from .table import TABLE_FILE, result_row, row, write_table


@dataclass(frozen=True)
class StudyOutcome:
    """How the study ended: runs complete, failed and interrupted (none of either: complete)."""

    folder: Path
    complete: int
    failed: list[str]
    interrupted: list[str]

    @property
    def finished(self) -> bool:
        return not self.failed and not self.interrupted


def tasks_of(study: Study, folder: Path, point_plots: bool) -> list[PointTask]:
    folder = folder.resolve()
    return [PointTask(f"{p.label}-s{s}", layout.point_file(folder, p.label), layout.run_folder(folder, p.label, s),
                      s, study.profile, study.generations, point_plots) for p, s in study.runs]


def _outcomes(tasks: list[PointTask], workers: int, scheduler: str | None,
              local: int | None) -> Iterator[executors.Outcome]:
    if scheduler is not None or local is not None:
        return executors.run_dask(tasks, scheduler, local)
    if workers > 1 and len(tasks) > 1:
        return executors.run_pool(tasks, min(workers, len(tasks)))
    return executors.run_serial(tasks)


def run_study(study: Study, out: Path, *, workers: int = 1, dask_scheduler: str | None = None,
              dask_local: int | None = None, resume: bool = False, plots: bool = True, point_plots: bool = False,
              progress: Callable[[int, int], None] | None = None) -> StudyOutcome:
    """Run (or resume) ``study`` into folder ``out``; returns how it ended.  Complete run folders
    are not run again; an interrupted run continues from its checkpoint."""
    start = time.perf_counter()
    layout.prepare(study, out, resume)
    tasks = tasks_of(study, out, point_plots)
    points = {p.index: p for p in study.points}
    rows: dict[tuple[int, int], list[str]] = {}
    todo = []
    for (p, seed), task in zip(study.runs, tasks):
        summary = complete_summary(task.run_dir)
        if summary is None:
            todo.append((p, seed, task))
        else:
            rows[(p.index, seed)] = row(study, p, seed, result_row(summary), DONE, "", _rel(task.run_dir, out))
    write_table(out / TABLE_FILE, study, rows)
    by_key = {task.key: (p, seed) for p, seed, task in todo}
    failed: list[str] = []
    interrupted: list[str] = []
    done = len(rows)
    if progress:
        progress(done, len(tasks))
    for task, status, message in _outcomes([t for _, _, t in todo], workers, dask_scheduler, dask_local):
        p, seed = by_key[task.key]
        summary = complete_summary(task.run_dir) if status == DONE else None
        (interrupted if status == INTERRUPTED else failed if status != DONE else []).append(task.key)
        rows[(p.index, seed)] = row(study, points[p.index], seed, result_row(summary), status,
                                    "" if status == DONE else message, _rel(task.run_dir, out))
        write_table(out / TABLE_FILE, study, rows)
        done += status == DONE
        if progress:
            progress(done, len(tasks))
    outcome = StudyOutcome(out, done, failed, interrupted)
    if outcome.finished:
        _finish(study, out, plots, time.perf_counter() - start)
    return outcome


def _rel(path: Path, base: Path) -> str:
    try:
        return str(path.resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path)


def _finish(study: Study, out: Path, plots: bool, wall: float) -> None:
    """The figures, then study.json: the folder is complete."""
    from .table import read_table

    _, table = read_table(out / TABLE_FILE)
    figures: list[str] = []
    if plots:
        from .plots import plot_study

        figures = [p.name for p in plot_study(out)]
    summary: dict[str, Any] = {
        "study": study.name, "source": study.source, "profile": study.profile, "generations": study.generations,
        "seeds": list(study.seeds), "points": len(study.points), "runs": len(table),
        "skipped_starts": len(study.skipped),
        "successes": sum(r["success"] == "true" for r in table),
        "collision_free": sum(r["collision_free"] == "true" for r in table),
        "converged": sum(r["converged"] == "true" for r in table),
        "wall_time_s_this_call": wall, "figures": figures, "table": TABLE_FILE,
    }
    atomic_write_text(out / layout.STUDY_SUMMARY, json.dumps(summary, indent=1) + "\n")
