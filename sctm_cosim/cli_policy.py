"""The `train-policy` and `evaluate-policy` commands (``sctm_cosim.policy``)."""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Callable

from .cli_output import EXIT_INTERRUPTED, CLIError

log = logging.getLogger("sctm_cosim")


def _region_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--start-low", type=float, nargs=3, metavar=("X", "Y", "THETA"),
                   help="the start poses' box, low corner (default: the scenario's [policy] start_low; "
                        "evaluate-policy: else the training's; else -0.5 -0.5 -pi)")
    p.add_argument("--start-high", type=float, nargs=3, metavar=("X", "Y", "THETA"),
                   help="the start poses' box, high corner (default: the scenario's [policy] start_high; "
                        "evaluate-policy: else the training's; else 0.5 0.5 pi)")


def train_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path, help="the robot, goal, obstacles, weights and time (start pose ignored)")
    p.add_argument("--starts", type=int, default=40, help="training start poses (default 40)")
    p.add_argument("--generations", type=int, default=100, help="CMA-ES generations (default 100)")
    p.add_argument("--seed", type=int, default=1, help="the training's seed: start poses and CMA-ES draws")
    p.add_argument("--popsize", type=int, default=16, help="candidates per generation (default 16)")
    p.add_argument("--sigma", type=float, default=0.3, help="CMA-ES's initial step in input scales (default 0.3)")
    p.add_argument("--init", type=Path, help="a policy.toml to start from (its laws, inputs and inference are "
                                             "kept; default: the built-in rule base)")
    p.add_argument("--workers", type=int, default=1, help="processes evaluating candidates (default 1; 0: one per CPU)")
    p.add_argument("--out", type=Path, help="the training folder (default: runs/<scenario>-policy-<date>-<time>)")
    p.add_argument("--resume", action="store_true", help="continue the interrupted training in --out")
    p.add_argument("--no-plots", action="store_true", help="(kept for symmetry with run; the figures are small)")
    _region_arguments(p)


def evaluate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path, help="the scenario (its start pose is replaced by each drawn start)")
    p.add_argument("--policy", type=Path, required=True, help="a policy.toml (train-policy)")
    p.add_argument("--starts", type=int, default=200, help="held-out start poses (default 200)")
    p.add_argument("--seed", type=int, default=1001, help="the start poses' seed (use one the training did not)")
    p.add_argument("--perturb", type=float, default=0.0, metavar="REL",
                   help="robustness: move masses, inertia and damping by a uniform factor in [1-REL, 1+REL] per start")
    p.add_argument("--perturb-seed", type=int, default=7, help="the perturbations' seed")
    p.add_argument("--schedule", type=Path, help="an open-loop best_sequence.csv replayed from the scenario's own "
                                                 "start on the same perturbed robots, reported beside")
    p.add_argument("--compare-ga", type=int, default=0, metavar="K",
                   help="also run the per-start GA (profile sctm) on the first K starts and compare")
    p.add_argument("--ga-generations", type=int, help="the per-start GA's generations (default: the profile's)")
    p.add_argument("--workers", type=int, default=1, help="starts at a time (default 1; 0: one per CPU)")
    p.add_argument("--out", type=Path, help="the folder (default: runs/<scenario>-policy-eval-<date>-<time>)")
    _region_arguments(p)


def _region(args: argparse.Namespace, scenario: Any, trained: dict[str, Any] | None = None) -> Any:
    """The start box: --start-low/--start-high, else the scenario's [policy] table, else the
    training's (evaluate-policy), else the default."""
    from .policy.starts import DEFAULT_HIGH, DEFAULT_LOW, Region

    own = scenario.start_region or (None, None)
    saved = (trained or {}).get("region", {})
    low = args.start_low or own[0] or saved.get("low") or DEFAULT_LOW
    high = args.start_high or own[1] or saved.get("high") or DEFAULT_HIGH
    try:
        return Region((low[0], low[1], low[2]), (high[0], high[1], high[2]))
    except ValueError as exc:
        raise CLIError(f"--start-low/--start-high: {exc}") from None


def _workers(n: int) -> int:
    import os

    if n < 0:
        raise CLIError(f"--workers {n}: give 1 or more processes (0: one per CPU)")
    return n or (os.cpu_count() or 1)


def _folder(out: Path | None, name: str, resume: bool) -> Path:
    from .results import RunDirError, new_run_dir

    if resume:
        if out is None or not out.is_dir():
            raise CLIError("--resume needs --out DIR: the folder of the interrupted training")
        return out
    try:
        if out is None:
            return new_run_dir(Path("runs"), name)
        if out.exists() and any(out.iterdir()):
            raise CLIError(f"{out} is not empty: choose another --out (or --resume an interrupted training there)")
        out.mkdir(parents=True, exist_ok=True)
        return out
    except (FileExistsError, RunDirError) as exc:
        raise CLIError(str(exc)) from None


def _progress(total: int, quiet: bool) -> Callable[[int, float], None]:
    last = [0.0]

    def progress(gen: int, best: float) -> None:
        if not quiet and (time.monotonic() - last[0] > 10.0 or gen == total):
            last[0] = time.monotonic()
            log.info("train-policy: generation %d/%d, best score %.4f", gen, total, best)

    return progress


def cmd_train_policy(args: argparse.Namespace) -> int:
    from .policy import load_policy, usable_with
    from .policy.default import default_policy
    from .policy.training import TrainSettings, TrainingError, train
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    init = load_policy(args.init) if args.init is not None else default_policy()
    usable_with(init, scenario)
    try:
        settings = TrainSettings(args.starts, args.generations, args.seed, args.popsize, args.sigma, _region(args, scenario))
    except TrainingError as exc:
        raise CLIError(str(exc)) from None
    workers = _workers(args.workers)
    folder = _folder(args.out, f"{scenario.name}-policy", args.resume)
    try:
        result = train(scenario, settings, folder, init, workers=workers, resume=args.resume,
                       progress=_progress(settings.generations, args.quiet))
    except TrainingError as exc:
        raise CLIError(str(exc)) from None
    except KeyboardInterrupt:
        print(f"\ninterrupted; continue with: sctm-cosim train-policy {args.scenario} --out {folder} --resume "
              "(and the same settings)", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"{folder / 'policy.toml'}: score {result.score:.4f}, {result.successes} of {settings.starts} training "
          "starts reach the goal")
    return 0


def _task(job: tuple[Any, ...]) -> Any:
    from .policy.assess import run_start, with_start

    scenario, q, robot, policy, genes = job   # q None: the scenario's own start
    if q is not None or robot:
        scenario = with_start(scenario, scenario.q0 if q is None else q, robot)
    return run_start(scenario, policy, genes, robot)


def _map(jobs: list[tuple[Any, ...]], workers: int) -> list[Any]:
    if workers <= 1 or len(jobs) <= 1:
        return [_task(j) for j in jobs]
    ctx = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx) as pool:
        return list(pool.map(_task, jobs, chunksize=4))


def _rate(results: list[Any]) -> dict[str, Any]:
    n = len(results)
    ok = sum(r.success for r in results)
    return {"starts": n, "successes": ok, "success_rate": ok / n if n else 0.0,
            "collision_free": sum(r.collision_free for r in results),
            "converged": sum(r.converged for r in results),
            "median_fitness": sorted(r.fitness for r in results)[n // 2] if n else None}


def _ga_compare(folder: Path, scenario: Any, starts: Any, results: list[Any], k: int,
                generations: int | None) -> list[dict[str, Any]]:
    """The per-start GA (profile sctm, seed 1) on the first k starts: each one `run` in ga/sNNN."""
    from . import cli
    from .policy.assess import with_start
    from .policy.episodes import final_errors

    rows = []
    for i in range(min(k, len(starts))):
        sc = with_start(scenario, starts[i])
        point = folder / "ga" / f"s{i:03d}.toml"
        point.parent.mkdir(parents=True, exist_ok=True)
        point.write_text(sc.to_toml(), encoding="utf-8")
        run_dir = folder / "ga" / f"s{i:03d}"
        argv = ["run", str(point), "--out", str(run_dir), "--workers", "1", "--no-plots", "-q"]
        if generations:
            argv += ["--generations", str(generations)]
        status = cli.main(argv)
        summary = json.loads((run_dir / "summary.json").read_text()) if status == 0 else {}
        final = summary.get("final_state")
        pos, vel = final_errors(sc, list(final.values()) if isinstance(final, dict) else final) if final else (None, None)
        rows.append({"start": i, "policy_fitness": results[i].fitness, "ga_fitness": summary.get("fitness", {}).get("total"),
                     "policy_position_error": results[i].position_error, "ga_position_error": pos,
                     "policy_velocity_error": results[i].velocity_error, "ga_velocity_error": vel,
                     "policy_success": results[i].success,
                     "ga_converged": summary.get("convergence", {}).get("converged"), "ga_exit": status})
    return rows


def cmd_evaluate_policy(args: argparse.Namespace) -> int:
    from .atomic import atomic_write_text
    from .cli import read_sequence
    from .policy import load_policy, usable_with
    from .policy.assess import perturbed_robots
    from .policy.starts import draw_starts
    from .results import csv_text, json_safe
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    policy = load_policy(args.policy)
    usable_with(policy, scenario)
    if args.starts < 1:
        raise CLIError(f"--starts {args.starts}: evaluate on at least one start pose")
    if not 0.0 <= args.perturb < 1.0:
        raise CLIError(f"--perturb {args.perturb}: give a relative change in [0, 1), e.g. 0.1 for +-10 %")
    if args.schedule is not None and not args.perturb:
        raise CLIError("--schedule replays the schedule on the perturbed robots: give --perturb too")
    genes = read_sequence(args.schedule, scenario.gene_count) if args.schedule is not None else None
    workers = _workers(args.workers)
    starts = draw_starts(scenario, args.starts, args.seed, _region(args, scenario, policy.trained))
    robots = (perturbed_robots(scenario, args.starts, args.perturb, args.perturb_seed) if args.perturb
              else [None] * args.starts)
    folder = _folder(args.out, f"{scenario.name}-policy-eval", False)
    t0 = time.monotonic()
    results = _map([(scenario, q, r, policy, None) for q, r in zip(starts, robots)], workers)
    rows = [r.row() for r in results]
    summary: dict[str, Any] = {"policy": str(args.policy), "scenario": scenario.name, "seed": args.seed,
                               "perturb": args.perturb, "perturb_seed": args.perturb_seed, **_rate(results)}
    if genes is not None:
        replays = _map([(scenario, None, r, None, genes) for r in robots], workers)
        summary["schedule"] = {"file": str(args.schedule), **_rate(replays)}
        atomic_write_text(folder / "schedule.csv", csv_text(list(replays[0].row()), [list(r.row().values())
                                                                                     for r in replays]))
    if args.compare_ga:
        ga = _ga_compare(folder, scenario, starts, results, args.compare_ga, args.ga_generations)
        summary["ga"] = ga
        atomic_write_text(folder / "ga.csv", csv_text(list(ga[0]), [list(r.values()) for r in ga]))
    summary["wall_s"] = time.monotonic() - t0
    atomic_write_text(folder / "evaluation.csv", csv_text(list(rows[0]), [list(r.values()) for r in rows]))
    from .policy.plots import plot_start_outcomes

    plot_start_outcomes(scenario, results, folder / "starts.png")
    atomic_write_text(folder / "evaluation.json", json.dumps(json_safe(summary), indent=2))   # last: complete
    line = f"{folder}: {summary['successes']} of {summary['starts']} starts succeed"
    if genes is not None:
        line += f"; the schedule on the same robots: {summary['schedule']['successes']} of {summary['starts']}"
    print(line)
    return 0
