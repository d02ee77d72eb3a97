"""The `bound` command's arguments and its driver (the work is in ``sctm_cosim.bound``)."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np

from .cli_output import CLIError

BOUND_OUTPUTS = ("bound.json", "relaxed_alpha.csv", "bound.png")
"""bound.json first: removed first, written last."""


def bound_arguments(b: argparse.ArgumentParser) -> None:
    b.add_argument("scenario", type=Path)
    b.add_argument("--starts", type=int, default=3, metavar="K",
                   help="IPOPT starts: the --from schedule, uniform weights, random schedules (default 3)")
    b.add_argument("--seed", type=int, default=1, help="seed of the random starts (default 1)")
    b.add_argument("--from", dest="from_run", type=Path, metavar="RUN_DIR",
                   help="a run folder whose best sequence is a start and the GA result to compare with")
    b.add_argument("--max-switches", type=int, action="append", metavar="M",
                   help="a switch limit of the CIA rounding; repeat for several (default 10, 20, 40, 80)")
    b.add_argument("--no-jit", action="store_true",
                   help="interpret the NLP's functions instead of compiling them (no C compiler; ~10x slower)")
    b.add_argument("--out", type=Path, help="output folder (default: runs/<scenario>-bound-<date>-<time>)")
    b.add_argument("--force", action="store_true", help="replace the bound results in an existing --out")


def _folder(out: Path | None, name: str, force: bool) -> Path:
    from .results import new_run_dir

    if out is None:
        return new_run_dir(Path("runs"), name)
    if out.exists() and not out.is_dir():
        raise CLIError(f"{out} exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise CLIError(f"{out} already exists; pass --force to replace its bound results or choose another --out")
        for f in BOUND_OUTPUTS + tuple(p.name for p in out.glob("rounded-*.csv")):
            (out / f).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    return out


def cmd_bound(args: argparse.Namespace) -> int:
    from .bound.command import BoundSettings
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    from .bound.grid import extended_obstacles_message

    refusal = extended_obstacles_message(scenario)
    if refusal is not None:
        raise CLIError(refusal)
    if args.starts < 1:
        raise CLIError(f"--starts {args.starts}: give at least 1")
    limits = tuple(args.max_switches or (10, 20, 40, 80))
    if any(m < 0 for m in limits):
        raise CLIError(f"--max-switches {min(limits)}: a switch limit is >= 0")
    if not args.no_jit and shutil.which("cc") is None and shutil.which("gcc") is None:
        raise CLIError("no C compiler (cc/gcc) on PATH to compile the NLP: install one, or pass --no-jit")
    ga_genes, ga_fitness = None, None
    if args.from_run is not None:
        from .results import RunDirError, read_run

        try:
            data = read_run(args.from_run)
        except RunDirError as exc:
            raise CLIError(f"--from: {exc}") from None
        if data.genes.shape[0] != scenario.gene_count:
            raise CLIError(f"--from {args.from_run}: {data.genes.shape[0]} genes, but {args.scenario} has "
                           f"{scenario.gene_count}: give a run of the same scenario")
        ga_genes = np.asarray(data.genes)
        ga_fitness = float(data.summary["fitness"]["total"])
    settings = BoundSettings(starts=args.starts, seed=args.seed, max_switches=limits, jit=not args.no_jit)
    folder = _folder(args.out, f"{scenario.name}-bound", args.force)
    from .bound.run import run_bound

    record = run_bound(scenario, folder, settings, ga_genes, ga_fitness)
    state = "" if record["converged"] else " (NOT converged: no bound; see bound.json)"
    print(f"{folder}: relaxed value {record['relaxed_value']:.6g} ({record['best_start']} start){state}; "
          f"best rounded: {record['best_rounded']}")
    for r in record["rounded"]:
        print(f"  {r['file']}: eq. (30) {r['fitness']:.6g}, {r['switches']} switches, "
              f"{'collision-free' if r['collision_free'] else 'collides'}")
    return 0
