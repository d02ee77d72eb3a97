"""The commands that work on what is already there: a run folder (check, plot, animate, report),
the FMUs (export-fmu) and the profiles."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import Any, Callable

from .cli_output import EXIT_NOT_CONVERGED, CLIError

log = logging.getLogger("sctm_cosim")


def check_arguments(c: argparse.ArgumentParser) -> None:
    c.add_argument("run_dir", type=Path)
    c.add_argument("--json", action="store_true", help="print the report as JSON instead of a table")
    c.add_argument("--member", type=int, metavar="K",
                   help="check member K of a pareto run's front.csv instead (report: convergence-member-K.json)")


def export_arguments(e: argparse.ArgumentParser) -> None:
    e.add_argument("directory", type=Path)
    e.add_argument("--force", action="store_true", help="overwrite existing .fmu and .ssp files")
    e.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                   help="the FMI version of the FMUs: 2 (default) or 3 (the same models, FMI 3.0 Co-Simulation)")
    e.add_argument("--policy", type=Path, metavar="FILE",
                   help="a policy.toml: PPRSCTM.fmu starts with this switching policy (its start values)")
    e.add_argument("--scenario", type=Path, metavar="FILE",
                   help="a scenario: PPRSCTM.fmu starts with its parameters (with --policy: then the policy's)")


def animate_arguments(an: argparse.ArgumentParser) -> None:
    an.add_argument("run_dir", type=Path)
    an.add_argument("--out", type=Path, help="the animation file, .gif or .mp4 (default: RUN_DIR/animation.gif)")
    an.add_argument("--fps", type=float, default=20.0, help="frames per second of the animation (default 20)")
    an.add_argument("--speed", type=float, default=1.0,
                    help="simulated seconds per second of animation (default 1: real time)")


def _frame_progress(name: str, quiet: bool) -> tuple[Callable[[int, int], None], Callable[[], None]]:
    """`_progress` for frames drawn: (progress(done, total), close)."""
    state: dict[str, Any] = {"bar": None, "last": 0.0}

    def progress(done: int, total: int) -> None:
        if quiet:
            return
        if state["bar"] is None and sys.stderr.isatty():
            from tqdm import tqdm

            state["bar"] = tqdm(total=total, desc=name, unit="frame", file=sys.stderr)
        if state["bar"] is not None:
            state["bar"].update(done - state["bar"].n)
        elif time.monotonic() - state["last"] > 10.0 or done == total:
            state["last"] = time.monotonic()
            log.info("%s: frame %d/%d", name, done, total)

    return progress, lambda: state["bar"].close() if state["bar"] is not None else None


def cmd_check(args: argparse.Namespace) -> int:
    """Exit 0 converged, 3 (EXIT_NOT_CONVERGED) not converged; bad folders are CLIErrors (exit 2)."""
    import datetime as _dt
    import json

    from .convergence import check_convergence, format_report
    from .results import CONVERGENCE_FILE, RunDirError, read_run, write_convergence

    try:
        data = read_run(args.run_dir)
    except RunDirError as exc:
        raise CLIError(str(exc)) from None
    except (OSError, ValueError) as exc:
        raise CLIError(f"{args.run_dir}: not a readable run folder ({exc})") from None
    genes, name = data.genes, CONVERGENCE_FILE
    if args.member is not None:
        genes, name = _front_member(data.run_dir, args.member, len(data.genes)), f"convergence-member-{args.member}.json"
    try:
        report = check_convergence(data.scenario, genes)
    except ValueError as exc:   # a sequence or scenario the evaluator refuses
        raise CLIError(f"{args.run_dir}: {exc}") from None
    doc = {"run_dir": str(data.run_dir), "scenario": data.scenario.name,
           "summary_created": data.summary.get("created") if isinstance(data.summary, dict) else None,
           "checked": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
           **report.to_json(),
           "member": args.member,
           "genes": "".join(str(int(g)) for g in genes)}   # the sequence checked, one digit per gene
    try:
        path = write_convergence(data.run_dir, doc, name)
    except OSError as exc:
        raise CLIError(f"{data.run_dir}: cannot write {name} ({exc.strerror or exc})") from None
    if args.json:
        print(json.dumps(doc, indent=2, allow_nan=False))
    else:
        print(f"{data.run_dir} ({data.scenario.name}, {len(genes)} genes"
              f"{'' if args.member is None else f', front member {args.member}'})")
        print(format_report(report))
        print(f"report in {path}")
    return 0 if report.converged else EXIT_NOT_CONVERGED


def _front_member(run_dir: Any, member: int, count: int) -> Any:
    """The genes of row ``member`` of a pareto run's front.csv (CLIError naming what is wrong)."""
    import csv

    import numpy as np

    from .front import FRONT_CSV

    path = run_dir / FRONT_CSV
    try:
        with path.open(newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as exc:
        raise CLIError(f"{path}: cannot read it ({exc.strerror or exc}): --member needs a pareto run's folder") from None
    if not 0 <= member < len(rows):
        raise CLIError(f"--member {member}: {path} has members 0 to {len(rows) - 1}")
    text = rows[member].get("genes") or ""
    if len(text) != count or not set(text) <= set("0123"):
        raise CLIError(f"{path}: row {member + 1}'s genes are not {count} law numbers 0..3: the file is damaged")
    return np.array([int(c) for c in text], dtype=np.int64)


def cmd_plot(args: argparse.Namespace) -> int:
    from .plotting import plot_run

    for p in plot_run(args.run_dir):
        print(p)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """The FMUs (of --fmi-version), then PPRSystem.ssp built from the exported PPRPlant.fmu and
    PPRController.fmu. With --scenario and/or --policy, PPRSCTM.fmu carries their values as its
    start values (the scenario's, then the policy's). Existing files, a bad policy or scenario and
    values PPRSCTM refuses are refused before anything is written."""
    from .fmu_start import StartValueError, export_start_values
    from .fmus import export_fmus
    from .ssp import SSP_NAME, write_system_ssp

    out = Path(args.directory)
    values = None
    if args.policy is not None or args.scenario is not None:
        from .policy import PolicyError, load_policy
        from .scenario import load_scenario

        try:
            scenario = load_scenario(args.scenario) if args.scenario is not None else None
            policy = load_policy(args.policy) if args.policy is not None else None
            values = export_start_values(scenario, policy)
        except (PolicyError, StartValueError) as exc:
            raise CLIError(str(exc)) from None
    origin = " ".join(f"--{k} {getattr(args, k)}" for k in ("scenario", "policy") if getattr(args, k) is not None)
    try:
        if (out / SSP_NAME).exists() and not args.force:
            raise FileExistsError(f"{out / SSP_NAME} already exists; pass --force to overwrite")
        for p in export_fmus(out, overwrite=args.force, fmi_version=args.fmi_version, sctm_start_values=values,
                             origin=origin):
            print(p)
        print(write_system_ssp(out, out / "PPRPlant.fmu", out / "PPRController.fmu", overwrite=args.force))
    except (FileExistsError, StartValueError) as exc:
        raise CLIError(str(exc)) from None
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    """The animation, with the progress bar of `run`; the folder's report is rewritten to embed it
    when it is written to the folder's animation.gif."""
    from .animation import animate
    from .report import write_report
    from .results import ANIMATION_FILE, RunDirError

    out = args.out if args.out is not None else args.run_dir / ANIMATION_FILE
    progress, close = _frame_progress(str(out), args.quiet)
    try:
        result = animate(args.run_dir, out, fps=args.fps, speed=args.speed, progress=progress)
    except RunDirError as exc:
        raise CLIError(str(exc)) from None
    finally:
        close()
    print(f"{result.path} ({result.frames} frames)")
    if result.path.resolve() == (args.run_dir / ANIMATION_FILE).resolve():
        print(write_report(args.run_dir))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from .report import write_report
    from .results import RunDirError

    try:
        print(write_report(args.run_dir))
    except RunDirError as exc:
        raise CLIError(str(exc)) from None
    return 0


def cmd_profiles(args: argparse.Namespace) -> int:
    from .ga import DEFAULT_PROFILE, PROFILES

    for name, doc in PROFILES.items():
        print(f"{name}{' (default)' if name == DEFAULT_PROFILE else ''}: {doc}")
    return 0
