"""The `study` and `plot-study` commands (``sctm_cosim.study``)."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import Callable

from .cli_output import EXIT_FAILED, EXIT_INTERRUPTED, CLIError

log = logging.getLogger("sctm_cosim")


def study_arguments(s: argparse.ArgumentParser) -> None:
    s.add_argument("study", type=Path, help="a study file (studies/*.toml)")
    s.add_argument("--out", type=Path, help="the study folder (default: runs/<study>-<date>-<time>)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=1,
                   help="runs at a time in a process pool (default 1: serial; 0: one per CPU)")
    g.add_argument("--dask-local", type=int, metavar="N", help="start a local Dask cluster of N workers")
    g.add_argument("--dask-scheduler", metavar="ADDRESS",
                   help="run on a running Dask cluster (`dask scheduler` and `dask worker` processes)")
    s.add_argument("--resume", action="store_true",
                   help="continue the study in --out: complete runs are kept, interrupted ones resume")
    s.add_argument("--no-plots", action="store_true", help="skip the study's figures")
    s.add_argument("--point-plots", action="store_true", help="also draw every run's own figures (slower)")


def plot_study_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("study_dir", type=Path)


def _progress(total_hint: str, quiet: bool) -> tuple[Callable[[int, int], None], Callable[[], None]]:
    bar = None
    last = [0.0]

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if quiet:
            return
        if sys.stderr.isatty():
            if bar is None:
                from tqdm import tqdm

                bar = tqdm(total=total, desc=total_hint, unit="run", file=sys.stderr)
            bar.update(done - bar.n)
        elif time.monotonic() - last[0] > 10.0 or done == total:
            last[0] = time.monotonic()
            log.info("%s: %d of %d runs complete", total_hint, done, total)

    return progress, lambda: bar.close() if bar is not None else None


def cmd_study(args: argparse.Namespace) -> int:
    from .backends import check_backend
    from .results import RunDirError, new_run_dir
    from .study import load_study, run_study

    study = load_study(args.study)   # every point checked before anything is made
    workers = check_backend(args.workers, args.dask_scheduler, args.dask_local)   # 0: one per CPU
    if args.resume and args.out is None:
        raise CLIError("--resume needs --out STUDY_DIR: the folder of the interrupted study")
    out = args.out
    if out is None:
        try:
            out = new_run_dir(Path("runs"), study.name)
        except RunDirError as exc:
            raise CLIError(str(exc)) from None
    progress, close = _progress(study.name, args.quiet)
    resume_hint = f"sctm-cosim study {args.study} --out {out} --resume"
    try:
        outcome = run_study(study, out, workers=workers, dask_scheduler=args.dask_scheduler,
                            dask_local=args.dask_local, resume=args.resume, plots=not args.no_plots,
                            point_plots=args.point_plots, progress=progress)
    except OSError as exc:   # an unreachable scheduler, a full disk: what is done stays done
        from .cli_output import os_error_text

        raise CLIError(f"the study stopped: {os_error_text(exc)}; its folder {out} keeps every complete run: "
                       f"fix the cause and continue with: {resume_hint}") from None
    except KeyboardInterrupt:
        close()
        print(f"\ninterrupted; complete runs are in {out}/study.csv and interrupted ones keep their "
              f"checkpoints. resume with: {resume_hint}", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        close()
    if outcome.interrupted:
        print(f"interrupted: {len(outcome.interrupted)} runs ({', '.join(outcome.interrupted[:5])}"
              f"{', ...' if len(outcome.interrupted) > 5 else ''}) keep their checkpoints. resume with: "
              f"{resume_hint}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if outcome.failed:
        print(f"{len(outcome.failed)} runs failed ({', '.join(outcome.failed[:5])}"
              f"{', ...' if len(outcome.failed) > 5 else ''}); study.csv's message column says why. "
              f"fix the cause and run them again with: {resume_hint}", file=sys.stderr)
        return EXIT_FAILED
    print(f"{out}: {outcome.complete} runs complete; table {out / 'study.csv'}")
    return 0


def cmd_plot_study(args: argparse.Namespace) -> int:
    from .study.folder import SETTINGS_FILE
    from .study.plots import plot_study

    if not (args.study_dir / SETTINGS_FILE).is_file() or not (args.study_dir / "study.csv").is_file():
        raise CLIError(f"{args.study_dir} is not a study folder (it needs {SETTINGS_FILE} and study.csv)")
    for path in plot_study(args.study_dir):
        print(path)
    return 0
