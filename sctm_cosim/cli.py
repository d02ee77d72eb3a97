# PYTHON_ARGCOMPLETE_OK
"""The `sctm-cosim` command line: run, simulate, check, plot, export-fmu, study, ..."""

from __future__ import annotations

import argparse
import csv
import functools
import logging
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .cli_bound import bound_arguments, cmd_bound
from .cli_folders import (animate_arguments, check_arguments, cmd_animate, cmd_check, cmd_export, cmd_plot,
                          cmd_profiles, cmd_report, export_arguments)
from .cli_policy import cmd_evaluate_policy, cmd_train_policy, evaluate_arguments, train_arguments
from .cli_study import cmd_plot_study, cmd_study, plot_study_arguments, study_arguments
from .cli_output import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_STATUSES,
                         CLIError, VersionAction, os_error_text, report, silence_stdout)
from .scenario import Scenario, ScenarioError, load_scenario, valid_seed
from .scenario_parser import MAX_GENES

__all__ = ["main", "CLIError", "EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_NOT_CONVERGED"]

log = logging.getLogger("sctm_cosim")

def _remove_if_empty(folder: Path) -> None:
    """Remove the run folder this command created if nothing was written into it."""
    try:
        folder.rmdir()   # only succeeds on an empty folder
    except OSError:
        pass


def _run_time(evaluations: int, wall: float, before: dict[str, Any] | None) -> dict[str, Any]:
    """summary.json's time of the whole run (the generations before a resume counted by their
    logbook wall time, the rest by this call's) and, after a resume, of the resumed part alone."""
    total = wall + (before["wall_time_s"] if before else 0.0)
    out: dict[str, Any] = {"wall_time_s": total,
                           "evaluations_per_second": evaluations / total if total > 0 else None, "resumed": None}
    if before is not None:
        n = evaluations - before["evaluations"]
        out["resumed"] = {"from_generation": before["from_generation"], "evaluations": n, "wall_time_s": wall,
                          "evaluations_per_second": n / wall if wall > 0 else None}
    return out


def _seed(text: str) -> int:
    """--seed: the same rule as the scenario's ga.seed (``scenario.valid_seed``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed {text!r} is not a whole number") from None
    try:
        return valid_seed(value, "--seed")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _profile_names(**_: object) -> list[str]:
    """--profile's shell completions."""
    from .ga import PROFILES

    return list(PROFILES)


def _run_arguments(r: argparse.ArgumentParser) -> None:
    """The `run` command's arguments."""
    r.add_argument("scenario", type=Path)
    r.add_argument("--generations", type=int, help="override the scenario's generation count")
    r.add_argument("--seed", type=_seed, help="override the scenario's seed (0 to 2**63 - 1)")
    r.add_argument("--workers", type=int, default=None,
                   help="processes evaluating candidates (default: all cores; 1 = serial)")
    r.add_argument("--out", type=Path, help="run folder (default: runs/<scenario>-<date>-<time>)")
    r.add_argument("--resume", action="store_true", help="continue the interrupted run in --out from its checkpoint")
    r.add_argument("--force", action="store_true", help="replace the results in an existing --out folder")
    r.add_argument("--init-from", type=Path, action="append", metavar="FILE",
                   help="a schedule (a best_sequence.csv) that replaces a member of the random initial "
                        "population, for every profile; repeat for several (not with --resume)")
    r.add_argument("--profile", default=None,
                   help="GA profile (default: sctm; `--profile paper` for the paper's Table 2; see `sctm-cosim profiles`)"
                   ).completer = _profile_names  # type: ignore[attr-defined]
    g = r.add_mutually_exclusive_group()
    g.add_argument("--dask-scheduler", metavar="ADDRESS", help="evaluate on a running Dask cluster")
    g.add_argument("--dask-local", type=int, metavar="N", help="start a local Dask cluster of N workers")
    r.add_argument("--no-plots", action="store_true", help="skip the figures")
    r.add_argument("--no-prefix-reuse", action="store_true", help="simulate every candidate from t = 0, not from "
                   "a kept state of its longest prefix simulated before (same results; to measure or debug)")
    r.add_argument("--json", action="store_true", help="print the summary as one JSON object (the lines go to stderr)")


def _parser(prog: str = "sctm-cosim") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=__doc__, epilog=EXIT_STATUSES)
    p.add_argument("--version", action=VersionAction, nargs=0,
                   help="the versions of sctm-cosim, its libraries and its FMUs, and exit")
    sub = p.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)   # every command's: how much it says on stderr
    talk = common.add_mutually_exclusive_group()
    talk.add_argument("-q", "--quiet", action="store_true", help="only errors on stderr (no progress)")
    talk.add_argument("-v", "--verbose", action="store_true", help="also the details (pool restarts, checkpoints)")
    add = functools.partial(sub.add_parser, parents=[common])

    _run_arguments(add("run", help="search a switching sequence with the genetic algorithm"))

    s = add("simulate", help="simulate one switching sequence (e.g. one law alone, Fig. 3)")
    s.add_argument("scenario", type=Path)
    src = s.add_mutually_exclusive_group(required=True)
    src.add_argument("--law", help="a law number 1, 2, 3 (or 0 = off) held all the time; 'all' = each alone")
    src.add_argument("--sequence", type=Path, help="a CSV with a `law` column (best_sequence.csv) or one law per line")
    src.add_argument("--policy", type=Path, help="a policy.toml (train-policy): the trained rule base switches the "
                                                 "laws online, inside PPRSCTM.fmu, from the scenario's start pose")
    s.add_argument("--out", type=Path, help="output folder (default: runs/<scenario>-sim-<date>-<time>)")
    s.add_argument("--force", action="store_true", help="replace the results in an existing --out folder")
    s.add_argument("--json", action="store_true", help="print the summary as one JSON object (the lines go to stderr)")

    check_arguments(add("check", help="re-simulate a run folder's best sequence at finer steps and under tiny "
                              "perturbations; exit 0 converged, 3 not converged, 2 bad input"))

    add("plot", help="redraw the figures of a run folder").add_argument("run_dir", type=Path)

    export_arguments(add("export-fmu", help="write PPRPlant.fmu, PPRSCTM.fmu, PPRController.fmu and PPRSystem.ssp "
                                            "into a folder"))

    study_arguments(add("study", help="many runs over axes of scenario fields (start poses, obstacles, weights)"))
    plot_study_arguments(add("plot-study", help="redraw the figures of a study folder"))

    train_arguments(add("train-policy", help="train the online switching policy (fuzzy rules, CMA-ES) over start poses"))
    evaluate_arguments(add("evaluate-policy", help="a policy on held-out start poses (and perturbed robots) through the FMU"))

    bound_arguments(add("bound", help="the relaxed optimal-control bound (CasADi, IPOPT) and its rounding to schedules"))

    animate_arguments(add("animate", help="an animation of a run folder's robot (GIF, or MP4 with ffmpeg)"))
    add("report", help="rewrite a run folder's report.html (summary, figures, animation, command)").add_argument(
        "run_dir", type=Path)
    add("profiles", help="list the GA profiles")
    return p


def read_sequence(path: Path, count: int) -> np.ndarray:
    """Genes from a CSV with a `law` column, or one law number per line."""
    try:
        if not path.is_file():   # a device or a pipe would be read forever
            raise CLIError(f"the sequence file {path} is not a regular file")
        if path.stat().st_size > 64 * (MAX_GENES + 1):
            raise CLIError(f"the sequence file {path} is far larger than {MAX_GENES:,} genes can be")
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise CLIError(f"cannot read the sequence file {path}: {getattr(exc, 'strerror', None) or exc}") from None
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    index = None
    if lines and "law" in lines[0].split(","):
        rows = list(csv.DictReader(lines))
        values = [row.get("law", "") for row in rows]
        if "gene" in lines[0].split(","):
            index = [row.get("gene", "") for row in rows]
    else:
        values = lines
    try:
        genes = np.array([int(v) for v in values], dtype=np.int64)
    except (ValueError, OverflowError):   # OverflowError: a number too large for an integer
        raise CLIError(f"{path}: every law must be a whole number 0..3") from None
    if genes.size != count:
        raise CLIError(f"{path}: {genes.size} genes, but the scenario has {count}")
    if index is not None:   # a `gene` column says where each law goes: it must be 0, 1, ..., in order
        expected = [str(i) for i in range(count)]
        bad = next((k for k, (got, want) in enumerate(zip(index, expected)) if got.strip() != want), None)
        if bad is not None:
            raise CLIError(f"{path}: row {bad + 1} has gene {index[bad]!r}, expected {bad}: the rows must "
                           "be in gene order 0, 1, 2, ... (a re-sorted file would change the sequence)")
    return genes


def _run_dir(out: Path | None, default_base: Path, name: str, force: bool, inputs: tuple[Path, ...] = ()) -> Path:
    """The command's run folder; ``inputs``: the files it reads, which --force must not delete."""
    from .results import RunDirError, new_run_dir

    try:
        if out is None:
            return new_run_dir(default_base, name)
        return new_run_dir(out.parent, name, force=force, name=out.name, inputs=inputs)
    except (FileExistsError, RunDirError) as exc:
        raise CLIError(str(exc)) from None


def _finish(run_dir: Path, scenario: Scenario, genes: np.ndarray, logbook_rows: list[dict[str, Any]] | None,
            extra: dict[str, Any], plots: bool, policy: Any = None) -> dict[str, Any]:
    """Simulate the sequence (or ``policy``), check clearance exactly and convergence, write results
    and figures.  Under a policy, best_sequence.csv holds the law it had in force at each gene's
    first sample instant (the policy switches at sample instants, not at gene boundaries)."""
    from .convergence import check_convergence
    from .evaluation import Evaluator
    from .geometry import clearance
    from .results import write_run

    with Evaluator(scenario, energy=True, policy=policy) as ev:   # summary.json reports effort and energy too
        evaluation = ev.evaluate(genes)
        trajectory = ev.simulate(genes)
    if policy is not None:
        first = np.searchsorted(trajectory.time, np.arange(scenario.gene_count) * scenario.gene_duration
                                + scenario.timing.sample_period - 1e-9)
        genes = trajectory.law[np.minimum(first, len(trajectory.law) - 1)].astype(np.int64)
    clr = clearance(trajectory.time, trajectory.states, scenario)
    report = check_convergence(scenario, genes, nominal=(evaluation, trajectory), policy=policy).to_json()
    summary = write_run(run_dir, scenario, genes, evaluation, trajectory, logbook_rows, extra, clr,
                        convergence=report)
    if plots:
        from .plotting import plot_run

        plot_run(run_dir)
    from .report import write_report

    write_report(run_dir)   # after the figures: it embeds them
    return summary


def _progress(name: str, total: int, quiet: bool) -> tuple[Callable[[int, float], None], Callable[[], None]]:
    """(progress, close): a progress bar on a terminal, else a plain line every 10 s and at the end."""
    bar = None
    last_line = [0.0]
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, desc=name, unit="gen", file=sys.stderr)

    def progress(gen: int, best: float) -> None:
        if bar is not None:
            bar.set_postfix_str(f"best {best:.6g}", refresh=False)
            bar.update(gen - bar.n)
        elif not quiet and (time.monotonic() - last_line[0] > 10.0 or gen == total):
            last_line[0] = time.monotonic()
            log.info("%s: generation %d/%d, best fitness %.6g", name, gen, total, best)

    return progress, (bar.close if bar is not None else lambda: None)


def _write_front(run_dir: Path, scenario: Scenario, result: Any, extra: dict[str, Any]) -> None:
    """A "pareto" run's first front (front.csv, front.png) with each member's final-state test,
    before summary.json marks the folder complete; its size and passes go into the summary."""
    if result.profile != "pareto":
        return
    from .convergence import FinalStateCheck
    from .front import write_front
    from .ga.pareto import front

    members = front(result.population)
    check = FinalStateCheck(scenario)   # about 20 evaluations a member: a result must be step-converged
    try:
        converged = [check.passes(list(ind)) for ind in members]
    finally:
        check.close()
    write_front(run_dir, members, (*scenario.goal_q, *scenario.goal_qd), converged)
    extra["front_members"] = len(members)
    extra["front_step_converged"] = sum(converged)


def _run_folder(args: argparse.Namespace, scenario: Scenario) -> tuple[Path, int, dict[str, Any] | None]:
    """`run`'s folder, its target generation and, on --resume, what the checkpoint had reached;
    every setting is checked before a new folder is made."""
    from .checkpoint import read_checkpoint
    from .ga import resolve_run

    if not args.resume:
        generations = resolve_run(scenario, args.profile, args.generations).target
        inputs = (args.scenario, *(args.init_from or ()))   # --force must not delete a seed file
        return _run_dir(args.out, Path("runs"), scenario.name, args.force, inputs=inputs), generations, None
    if args.out is None:
        raise CLIError("--resume needs --out RUN_DIR: the folder of the interrupted run")
    if not (args.out / "checkpoint.pkl").is_file():
        raise CLIError(f"{args.out} has no checkpoint.pkl to resume from")
    stored = read_checkpoint(args.out / "checkpoint.pkl")
    generations = resolve_run(scenario, args.profile, args.generations, stored, args.out / "checkpoint.pkl").target
    return args.out, generations, {"from_generation": stored.generation, "evaluations": stored.evaluations,
                                   "wall_time_s": stored.wall_time}


def _run_record(args: argparse.Namespace, result: Any, wall: float, before: dict[str, Any] | None) -> dict[str, Any]:
    """What `run` adds to summary.json (``write_run``'s ``summary_extra``)."""
    from .cli_seeds import seeds_summary

    return {
        "seed": result.seed,
        "generations": result.generations,
        "evaluations": result.evaluations,
        "failed_evaluations": result.failed,
        "profile": result.profile,
        "workers": args.workers,
        "prefix_reuse": {"enabled": not args.no_prefix_reuse, "reused_share": result.reused_share},
        "init_from": seeds_summary(result.init_from),
        **_run_time(result.evaluations, wall, before),
    }


def cmd_run(args: argparse.Namespace) -> int:
    from .backends import WorkerCrashed, check_backend
    from .ga import GAInterrupted, run_ga

    scenario = load_scenario(args.scenario)
    check_backend(args.workers if args.workers is not None else 0, args.dask_scheduler, args.dask_local)
    from .cli_seeds import seeds_of_args

    seeds = seeds_of_args(args, scenario)   # checked before the run folder is made
    run_dir, generations, before = _run_folder(args, scenario)
    checkpoint = run_dir / "checkpoint.pkl"
    progress, close_progress = _progress(scenario.name, generations, args.quiet)
    workers = args.workers
    start = time.perf_counter()
    try:
        result = run_ga(scenario, generations=args.generations, seed=args.seed,
                        workers=workers if workers is not None else 0,
                        dask_scheduler=args.dask_scheduler, dask_local_workers=args.dask_local,
                        checkpoint=checkpoint, resume=args.resume, progress=progress, profile=args.profile,
                        prefix_reuse=not args.no_prefix_reuse, init_from=seeds)
    except (KeyboardInterrupt, GAInterrupted, WorkerCrashed) as exc:
        close_progress()
        if not args.resume:
            _remove_if_empty(run_dir)
        what = "interrupted" if not isinstance(exc, WorkerCrashed) else f"stopped: {exc}"
        print(f"\n{what}; the last complete generation is saved in {checkpoint} (no results were written).\n"
              f"resume with: sctm-cosim run {args.scenario} --out {run_dir} --resume", file=sys.stderr)
        return EXIT_INTERRUPTED if not isinstance(exc, WorkerCrashed) else EXIT_FAILED
    except OSError as exc:   # the environment: an unreachable Dask scheduler, a full disk, ...
        if not args.resume:
            _remove_if_empty(run_dir)
        saved = checkpoint.is_file()
        raise CLIError(f"the run stopped: {os_error_text(exc)}" + (
            f"; the last complete generation is in {checkpoint}: fix the cause and resume with: "
            f"sctm-cosim run {args.scenario} --out {run_dir} --resume" if saved else "")) from None
    except BaseException:
        if not args.resume:
            _remove_if_empty(run_dir)   # a refused or failed start leaves no folder that blocks the next
        raise
    finally:
        close_progress()
    rows = [dict(r) for r in result.logbook]
    extra = _run_record(args, result, time.perf_counter() - start, before)
    try:
        _write_front(run_dir, scenario, result, extra)
        summary = _finish(run_dir, scenario, result.best_genes, rows, extra, not args.no_plots)
    except OSError as exc:   # the GA's result is in the checkpoint: say how to write it again
        raise CLIError(f"cannot write the results: {os_error_text(exc)}; the finished run is kept in "
                       f"{checkpoint}: fix the cause and write them with: sctm-cosim run {args.scenario} "
                       f"--out {run_dir} --resume") from None
    report(run_dir, summary, args.json)
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    policy = None
    laws: list[int]
    if args.policy is not None:
        from .policy import load_policy, usable_with

        policy = load_policy(args.policy)
        usable_with(policy, scenario)
        genes = np.ones(scenario.gene_count, dtype=np.int64)   # the FMU's policy chooses instead
        laws = []
    elif args.sequence is not None:
        genes = read_sequence(args.sequence, scenario.gene_count)
        laws = []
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
    inputs = (args.scenario,) + tuple(p for p in (args.sequence, args.policy) if p is not None)
    run_dir = _run_dir(args.out, Path("runs"), f"{scenario.name}-sim", args.force, inputs=inputs)
    try:
        return _simulate_into(run_dir, scenario, genes, laws, args.json, policy, args.policy)
    except BaseException:
        _remove_partial(run_dir)
        raise


def _remove_partial(run_dir: Path) -> None:
    """Remove what a failed `simulate` wrote into its new folder (it is not complete without
    summary.json, and would block the corrected command)."""
    import shutil

    from .results import SUMMARY_FILE

    if not (run_dir / SUMMARY_FILE).exists():
        shutil.rmtree(run_dir, ignore_errors=True)


def _simulate_into(run_dir: Path, scenario: Scenario, genes: np.ndarray | None, laws: list[int],
                   as_json: bool = False, policy: Any = None, policy_file: Path | None = None) -> int:
    """`simulate`'s work once its folder exists: the sequence's (or policy's) results, or each held law's."""
    from .evaluation import Evaluator
    from .fmus import FMUError

    if genes is not None:
        extra = {} if policy is None else {"policy": {"file": str(policy_file), "rules": len(policy.rules),
                                                      "trained_on": policy.trained.get("scenario")}}
        try:
            summary = _finish(run_dir, scenario, genes, None, extra, True, policy)
        except FMUError as exc:
            raise CLIError(f"the sequence cannot be simulated: {exc}") from None
        report(run_dir, summary, as_json)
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
    out = sys.stderr if as_json else sys.stdout
    print(f"results in {run_dir}", file=out)
    for line in lines[1:]:
        print("  " + line, file=out)
    if as_json:
        import json

        names = lines[0].split(",")[1:]
        print(json.dumps({"run_dir": str(run_dir), "laws": {
            str(k): dict(zip(names, (float(v) for v in tr.states[-1]))) for k, tr in trajectories.items()}},
            allow_nan=False))
    return 0


COMMANDS = {"run": cmd_run, "simulate": cmd_simulate, "check": cmd_check, "plot": cmd_plot, "export-fmu": cmd_export,
            "animate": cmd_animate, "report": cmd_report, "profiles": cmd_profiles, "bound": cmd_bound,
            "study": cmd_study, "plot-study": cmd_plot_study, "train-policy": cmd_train_policy,
            "evaluate-policy": cmd_evaluate_policy}


def _configure_logging(quiet: bool, verbose: bool) -> None:
    """The package's log on stderr: warnings and progress by default, errors only with --quiet,
    everything with --verbose (library code logs, it never prints)."""
    logger = logging.getLogger("sctm_cosim")
    for handler in list(logger.handlers):
        if getattr(handler, "sctm_cli", False):
            logger.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.sctm_cli = True  # type: ignore[attr-defined]
    handler.setFormatter(logging.Formatter("sctm-cosim: %(message)s" if not verbose else
                                           "sctm-cosim [%(name)s] %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(logging.ERROR if quiet else logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False


def main(argv: Sequence[str] | None = None, prog: str = "sctm-cosim") -> int:
    """Entry point; returns the exit status (EXIT_STATUSES: 0 ok, 1 failed, 2 bad input, 3 `check`:
    not converged, 130 interrupted)."""
    from .backends import WorkerCrashed
    from .checkpoint import CheckpointError
    from .fmus import FMUError

    parser = _parser(prog)
    import argcomplete   # shell completion: answers and exits when the shell asks, else nothing

    argcomplete.autocomplete(parser)
    args = parser.parse_args(argv)
    _configure_logging(args.quiet, args.verbose)
    try:
        return COMMANDS[args.command](args)
    except (CLIError, ScenarioError, CheckpointError, FileNotFoundError, FileExistsError, ValueError,
            FMUError) as exc:
        print(f"sctm-cosim {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:   # stdout closed early (`sctm-cosim profiles | true`)
        silence_stdout()
        print(f"sctm-cosim {args.command}: error: stdout was closed before the output was written",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:   # the environment: a read-only or full disk, a name too long, ...
        print(f"sctm-cosim {args.command}: error: {os_error_text(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except WorkerCrashed as exc:
        print(f"sctm-cosim {args.command}: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"sctm-cosim {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
