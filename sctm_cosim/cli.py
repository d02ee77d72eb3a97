"""The `sctm-cosim` command line: run, simulate, plot, export-fmu."""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from .scenario import Scenario, ScenarioError, load_scenario

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sctm-cosim", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="search a switching sequence with the genetic algorithm")
    r.add_argument("scenario", type=Path)
    r.add_argument("--generations", type=int, help="override the scenario's generation count")
    r.add_argument("--seed", type=int, help="override the scenario's seed")
    r.add_argument("--workers", type=int, default=None,
                   help="processes evaluating candidates (default: all cores; 1 = serial)")
    r.add_argument("--out", type=Path, help="run folder (default: runs/<scenario>-<date>-<time>)")
    r.add_argument("--resume", action="store_true", help="continue the interrupted run in --out from its checkpoint")
    r.add_argument("--force", action="store_true", help="replace the results in an existing --out folder")
    r.add_argument("--profile", default=None,
                   help="GA profile (default: sctm; `--profile paper` for the paper's Table 2; see `sctm-cosim profiles`)")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--dask-scheduler", metavar="ADDRESS", help="evaluate on a running Dask cluster")
    g.add_argument("--dask-local", type=int, metavar="N", help="start a local Dask cluster of N workers")
    r.add_argument("--no-plots", action="store_true", help="skip the figures")
    r.add_argument("--quiet", action="store_true", help="no progress bar")

    s = sub.add_parser("simulate", help="simulate one switching sequence (e.g. one law alone, Fig. 3)")
    s.add_argument("scenario", type=Path)
    src = s.add_mutually_exclusive_group(required=True)
    src.add_argument("--law", help="a law number 1, 2, 3 (or 0 = off) held all the time; 'all' = each alone")
    src.add_argument("--sequence", type=Path, help="a CSV with a `law` column (best_sequence.csv) or one law per line")
    s.add_argument("--out", type=Path, help="output folder (default: runs/<scenario>-sim-<date>-<time>)")
    s.add_argument("--force", action="store_true", help="replace the results in an existing --out folder")

    pl = sub.add_parser("plot", help="redraw the figures of a run folder")
    pl.add_argument("run_dir", type=Path)

    e = sub.add_parser("export-fmu", help="write PPRPlant.fmu and PPRSCTM.fmu into a folder")
    e.add_argument("directory", type=Path)
    e.add_argument("--force", action="store_true", help="overwrite existing .fmu files")

    sub.add_parser("profiles", help="list the GA profiles")
    return p


def read_sequence(path: Path, count: int) -> np.ndarray:
    """Genes from a CSV with a `law` column, or one law number per line."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise CLIError(f"cannot read the sequence file {path}: {exc.strerror}") from None
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if lines and "law" in lines[0].split(","):
        rows = list(csv.DictReader(lines))
        values = [row.get("law", "") for row in rows]
    else:
        values = lines
    try:
        genes = np.array([int(v) for v in values], dtype=np.int64)
    except ValueError:
        raise CLIError(f"{path}: every law must be a whole number 0..3") from None
    if genes.size != count:
        raise CLIError(f"{path}: {genes.size} genes, but the scenario has {count}")
    return genes


def _run_dir(out: Path | None, default_base: Path, name: str, force: bool) -> Path:
    from .results import new_run_dir

    try:
        if out is None:
            return new_run_dir(default_base, name)
        return new_run_dir(out.parent, name, force=force, name=out.name)
    except FileExistsError as exc:
        raise CLIError(str(exc)) from None


def _finish(run_dir: Path, scenario: Scenario, genes: np.ndarray, logbook_rows, extra: dict,
            plots: bool) -> dict:
    """Simulate the sequence, check clearance exactly, write results and figures."""
    from .evaluation import Evaluator
    from .geometry import clearance
    from .results import write_run

    with Evaluator(scenario) as ev:
        evaluation = ev.evaluate(genes)
        trajectory = ev.simulate(genes)
    clr = clearance(trajectory.time, trajectory.states, scenario)
    summary = write_run(run_dir, scenario, genes, evaluation, trajectory, logbook_rows, extra, clr)
    if plots:
        from .plotting import plot_run

        plot_run(run_dir)
    return summary


def cmd_run(args: argparse.Namespace) -> int:
    from .ga import GAInterrupted, run_ga
    from .backends import WorkerCrashed

    scenario = load_scenario(args.scenario)
    if args.resume:
        if args.out is None:
            raise CLIError("--resume needs --out RUN_DIR: the folder of the interrupted run")
        run_dir = args.out
        if not (run_dir / "checkpoint.pkl").is_file():
            raise CLIError(f"{run_dir} has no checkpoint.pkl to resume from")
    else:
        run_dir = _run_dir(args.out, Path("runs"), scenario.name, args.force)
    checkpoint = run_dir / "checkpoint.pkl"
    generations = args.generations if args.generations is not None else scenario.ga.generations
    bar = None
    last_line = [0.0]
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=generations, desc=scenario.name, unit="gen", file=sys.stderr)

    def progress(gen: int, best: float) -> None:
        if bar is not None:
            bar.set_postfix_str(f"best {best:.6g}", refresh=False)
            bar.update(gen - bar.n)
        elif not args.quiet and (time.monotonic() - last_line[0] > 10.0 or gen == generations):
            # not a terminal (a log file, CI): a plain line now and then
            last_line[0] = time.monotonic()
            print(f"{scenario.name}: generation {gen}/{generations}, best fitness {best:.6g}",
                  file=sys.stderr, flush=True)

    workers = args.workers
    start = time.perf_counter()
    try:
        result = run_ga(scenario, generations=args.generations, seed=args.seed,
                        workers=workers if workers is not None else 0,
                        dask_scheduler=args.dask_scheduler, dask_local_workers=args.dask_local,
                        checkpoint=checkpoint, resume=args.resume, progress=progress,
                        **({"profile": args.profile} if args.profile else {}))
    except (KeyboardInterrupt, GAInterrupted, WorkerCrashed) as exc:
        if bar is not None:
            bar.close()
        what = "interrupted" if not isinstance(exc, WorkerCrashed) else f"stopped: {exc}"
        print(f"\n{what}; the last complete generation is saved in {checkpoint} (no results were written).\n"
              f"resume with: sctm-cosim run {args.scenario} --out {run_dir} --resume", file=sys.stderr)
        return EXIT_INTERRUPTED if not isinstance(exc, WorkerCrashed) else EXIT_FAILED
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start
    rows = [dict(r) for r in result.logbook]
    extra = {
        "seed": result.seed,
        "generations": result.generations,
        "evaluations": result.evaluations,
        "failed_evaluations": result.failed,
        "wall_time_s": wall,
        "evaluations_per_second": result.evaluations / wall if wall > 0 else None,
        "profile": result.profile,
        "workers": workers,
    }
    summary = _finish(run_dir, scenario, result.best_genes, rows, extra, not args.no_plots)
    _print_summary(run_dir, summary)
    return 0


def _print_summary(run_dir: Path, summary: dict) -> None:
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
    if summary.get("wall_time_s") is not None:
        print(f"  wall time {summary['wall_time_s']:.1f} s, "
              f"{summary.get('evaluations_per_second') or 0:.0f} evaluations/s")


def cmd_simulate(args: argparse.Namespace) -> int:
    from .evaluation import Evaluator

    scenario = load_scenario(args.scenario)
    if args.sequence is not None:
        genes = read_sequence(args.sequence, scenario.gene_count)
        laws: list[int] = []
    elif args.law == "all":
        laws = [1, 2, 3]
        genes = None
    else:
        try:
            k = int(args.law)
        except ValueError:
            raise CLIError(f"--law {args.law}: give a law number 1, 2, 3 (0 = off) or 'all'") from None
        if k not in (0, 1, 2, 3):
            raise CLIError(f"--law {k}: the laws are 1 = (x, y), 2 = (y, theta), 3 = (x, theta), 0 = off")
        genes = np.full(scenario.gene_count, k, dtype=np.int64)
        laws = []
    run_dir = _run_dir(args.out, Path("runs"), f"{scenario.name}-sim", args.force)
    if genes is not None:
        summary = _finish(run_dir, scenario, genes, None, {}, True)
        _print_summary(run_dir, summary)
        return 0
    from .plotting import plot_single_laws
    from .atomic import atomic_write_text

    trajectories = {}
    with Evaluator(scenario) as ev:
        for k in laws:
            trajectories[k] = ev.simulate(np.full(scenario.gene_count, k, dtype=np.int64))
    lines = ["law,x_end,y_end,theta_end,vx_end,vy_end,omega_end"]
    for k, tr in trajectories.items():
        lines.append(",".join([str(k), *(repr(float(v)) for v in tr.states[-1])]))
    atomic_write_text(run_dir / "single_laws.csv", "\n".join(lines) + "\n")
    plot_single_laws(trajectories, scenario, run_dir / "single_laws.png")
    print(f"results in {run_dir}")
    for line in lines[1:]:
        print("  " + line)
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from .plotting import plot_run

    for p in plot_run(args.run_dir):
        print(p)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .fmus import export_fmus

    try:
        for p in export_fmus(args.directory, overwrite=args.force):
            print(p)
    except FileExistsError as exc:
        raise CLIError(str(exc)) from None
    return 0


def cmd_profiles(args: argparse.Namespace) -> int:
    from .ga import DEFAULT_PROFILE, PROFILES

    for name, doc in PROFILES.items():
        print(f"{name}{' (default)' if name == DEFAULT_PROFILE else ''}: {doc}")
    return 0


COMMANDS = {"run": cmd_run, "simulate": cmd_simulate, "plot": cmd_plot, "export-fmu": cmd_export,
            "profiles": cmd_profiles}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 1 failed, 2 bad input, 130 interrupted)."""
    from .checkpoint import CheckpointError
    from .backends import WorkerCrashed

    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except (CLIError, ScenarioError, CheckpointError, FileNotFoundError, FileExistsError, ValueError) as exc:
        print(f"sctm-cosim {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except WorkerCrashed as exc:
        print(f"sctm-cosim {args.command}: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"sctm-cosim {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
