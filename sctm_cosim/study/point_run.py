"""One study point and seed as one `sctm-cosim run` in its own run folder: started fresh, resumed
from its checkpoint after an interruption or a lost worker, or left alone when its summary.json
(written last) says it is complete.  Runs in whatever process executes it (serial, a pool
worker, a Dask worker), each run's evaluation serial inside it."""

from __future__ import annotations

import contextlib
import io
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..results import SUMMARY_FILE

DONE, FAILED, INTERRUPTED = "done", "failed", "interrupted"


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to run one point with one seed (paths absolute: a worker's current
    folder may be another)."""

    key: str   # "p007-s2"
    scenario_file: Path
    run_dir: Path
    seed: int
    profile: str
    generations: int | None
    plots: bool

    def argv(self) -> list[str]:
        """The `sctm-cosim run` arguments of a fresh start (a user can rerun the point with them)."""
        args = ["run", str(self.scenario_file), "--out", str(self.run_dir), "--seed", str(self.seed),
                "--profile", self.profile, "--workers", "1"]
        if self.generations is not None:
            args += ["--generations", str(self.generations)]
        return args + ([] if self.plots else ["--no-plots"])


def complete_summary(run_dir: Path) -> dict[str, Any] | None:
    """The run folder's summary.json if the folder is complete, else None."""
    try:
        data = json.loads((run_dir / SUMMARY_FILE).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def run_point(task: PointTask) -> tuple[str, str]:
    """(status, message): run ``task`` to a complete folder; "interrupted" keeps its checkpoint."""
    from ..cli import main
    from ..cli_output import EXIT_INTERRUPTED

    if complete_summary(task.run_dir) is not None:
        return DONE, "complete before"
    argv = task.argv()
    if (task.run_dir / "checkpoint.pkl").is_file():
        argv.append("--resume")
    elif task.run_dir.exists():
        argv.append("--force")   # a start killed before its first checkpoint: only its own files
    err = io.StringIO()
    logger = logging.getLogger("sctm_cosim")
    saved = (list(logger.handlers), logger.level, logger.propagate)   # `run` sets its own; a serial study keeps its
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            status = main([*argv, "-q"])
    finally:
        logger.handlers[:] = saved[0]
        logger.setLevel(saved[1])
        logger.propagate = saved[2]
    if status == 0 and complete_summary(task.run_dir) is not None:
        return DONE, ""
    text = err.getvalue().strip().splitlines()
    why = text[-1] if text else f"exit status {status}"
    return (INTERRUPTED if status == EXIT_INTERRUPTED else FAILED), why
