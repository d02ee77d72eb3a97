"""What the command line prints: a run's summary (lines, or one JSON object with --json),
--version, the exit statuses, and operating-system errors as one line."""

from __future__ import annotations

import argparse
import builtins
import functools
import sys
from pathlib import Path
from typing import Any

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1
EXIT_NOT_CONVERGED = 3
"""`check`: the folder's best sequence did not pass the convergence check."""
EXIT_INTERRUPTED = 130


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


EXIT_STATUSES = ("exit status, the same for every command: 0 done, 1 failed (a crashed worker pool: the run "
                 "says how to resume), 2 bad input or environment, 3 check: not converged, 130 interrupted")


def version_text() -> str:
    """`--version`: this package's version, the libraries' and the FMUs' FMI version and GUID."""
    from importlib.metadata import PackageNotFoundError, version

    from fmpy import read_model_description

    from . import __version__
    from .fmus import FMU_NAMES, fmu_path

    def of(dist: str) -> str:
        try:
            return version(dist)
        except PackageNotFoundError:
            return "not installed"

    lines = [f"sctm-cosim {__version__}",
             f"fmpy {of('fmpy')}, DEAP {of('deap')}, numpy {of('numpy')}, Python {sys.version.split()[0]}"]
    for name in FMU_NAMES:
        try:
            md = read_model_description(str(fmu_path(name)))
            lines.append(f"{name}.fmu: FMI {md.fmiVersion} co-simulation, GUID {md.guid}")
        except Exception as exc:   # noqa: BLE001 - --version must print what it can
            lines.append(f"{name}.fmu: not readable ({exc})")
    return "\n".join(lines)


class VersionAction(argparse.Action):
    """`--version`: print version_text() and exit 0."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        print(version_text())
        parser.exit(0)


def os_error_text(exc: OSError) -> str:
    """An operating-system error as one line: the path and the cause."""
    cause = exc.strerror or str(exc)
    paths = [p for p in (exc.filename, exc.filename2) if p is not None]
    return f"{' -> '.join(map(str, paths))}: {cause}" if paths else cause


def silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush does not fail again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def report(run_dir: Path, summary: dict[str, Any], as_json: bool) -> None:
    """A command's result: the summary's lines on stdout, or with --json the summary as one JSON
    object on stdout and the lines on stderr (scripts read the object, people the lines)."""
    import json

    from .results import json_safe

    print_summary(run_dir, summary, sys.stderr if as_json else sys.stdout)
    if as_json:
        print(json.dumps(json_safe({"run_dir": str(run_dir), **summary}), allow_nan=False))


def print_summary(run_dir: Path, summary: dict[str, Any], out: Any = None) -> None:
    print = functools.partial(builtins.print, file=out or sys.stdout)  # noqa: A001 - every line to ``out``
    fit = summary.get("fitness", {})
    print(f"results in {run_dir}")
    print(f"  fitness {fit.get('total')} (tracking {fit.get('tracking')}, penalty {fit.get('penalty')}), "
          f"{summary.get('collisions')} penalised samples, {summary.get('switches')} switches")
    pos = summary.get("final_position_error", {})
    vel = summary.get("final_velocity", {})
    if pos:
        print(f"  final |q - q_d| max {max(pos.values()):.3g}, |q'| max {max(vel.values()):.3g}")
    print(f"  exact minimum clearance {summary.get('min_clearance')} m, collision-free: "
          f"{summary.get('collision_free')}")
    conv = summary.get("convergence")
    if conv:
        verdict = "converged" if conv.get("converged") else "NOT converged"
        print(f"  convergence check (steps h/5, h/10, start and parameters +-1e-6): {verdict} "
              f"at tolerance {conv.get('tolerance')}; meets the targets in every variant: "
              f"{conv.get('meets_targets')} (details: sctm-cosim check {run_dir})")
    if summary.get("wall_time_s") is not None:
        print(f"  wall time {summary['wall_time_s']:.1f} s, "
              f"{summary.get('evaluations_per_second') or 0:.0f} evaluations/s")
