"""`sctm-cosim run --init-from FILE`: the seed schedules, read and checked before the run folder
is made (``ga.seeds`` says what a seed does), and their record in summary.json."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Sequence

from .cli_output import CLIError
from .ga.seeds import Seed
from .scenario import Scenario


def read_seeds(paths: Sequence[Path], scenario: Scenario, population: int) -> tuple[Seed, ...]:
    """The schedules of ``paths`` (best_sequence.csv files, read by ``cli.read_sequence``), checked
    against ``scenario`` and ``population``; CLIError naming the file, the problem and the fix."""
    from .cli import read_sequence
    from .ga.seeds import check_seeds

    fix = (f"--init-from takes a schedule of this scenario: a best_sequence.csv (gene, t_start, t_end, law) "
           f"of its {scenario.gene_count} genes, with laws 1, 2, 3")
    seeds = []
    for path in paths:
        if not path.exists():
            raise CLIError(f"--init-from {path}: no such file; {fix}")
        try:
            genes = read_sequence(path, scenario.gene_count)
        except CLIError as exc:
            raise CLIError(f"--init-from: {exc}; {fix}") from None
        seeds.append(Seed(tuple(int(g) for g in genes), str(path.resolve())))
    try:
        return check_seeds(seeds, scenario.gene_count, population)
    except ValueError as exc:
        raise CLIError(f"--init-from: {exc}") from None


def seeds_of_args(args: argparse.Namespace, scenario: Scenario) -> tuple[Seed, ...]:
    """`run`'s seeds: none without --init-from; refused with --resume (a resumed run continues
    the population of its checkpoint)."""
    if not args.init_from:
        return ()
    if args.resume:
        raise CLIError("--init-from seeds a new run's initial population, but --resume continues the "
                       "population saved in the run's checkpoint: resume without --init-from, or start a "
                       "new run (another --out, or --force to replace this one's results)")
    from .ga import resolve_run

    population = resolve_run(scenario, args.profile, args.generations).settings.population
    return read_seeds(args.init_from, scenario, population)


def seeds_summary(seeds: Sequence[Seed]) -> list[dict[str, Any]] | None:
    """summary.json's ``init_from``: each seed's file and laws_sha256 (None: not seeded)."""
    return [seed.record() for seed in seeds] or None
