"""Seed schedules: switching sequences that replace the first members of a fresh run's random
initial population (``run_ga(init_from=...)``, ``sctm-cosim run --init-from FILE``), e.g. a
schedule rounded from a relaxed optimum or an earlier run's ``best_sequence.csv``.

The random population is drawn whole and its first members are then replaced, so the run's
generator makes the same draws with or without seeds: a run without seeds is the run it was
before seeds existed, and the same seed with the same seed schedules gives the same run.  A
restart of the "sctm" profile draws a random population again, without the seeds (its hall of
fame keeps them if they rank there).  A run's checkpoint stores its seeds (``settings
["init_from"]``, only when there are some), so a resumed run still says it was seeded.
"""

from __future__ import annotations

import hashlib
import operator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence, Union

import numpy as np

from ..checkpoint import CheckpointError
from ..evaluation import LAWS


@dataclass(frozen=True)
class Seed:
    """One seed schedule: a law (``LAWS``) per gene, and where it came from (a file, or None)."""

    genes: tuple[int, ...]
    source: str | None = None

    @property
    def laws_sha256(self) -> str:
        """sha256 (hex) of the laws as one digit per gene (the `law` column of best_sequence.csv
        joined): what a run's records name the schedule by, whatever file it was read from."""
        return hashlib.sha256(self.text.encode("ascii")).hexdigest()

    @property
    def text(self) -> str:
        """The laws as one digit per gene (how a checkpoint stores them)."""
        return "".join(str(law) for law in self.genes)

    def record(self) -> dict[str, Any]:
        """summary.json's entry of this seed."""
        return {"file": self.source, "laws_sha256": self.laws_sha256}


SeedLike = Union[Seed, Sequence[int], np.ndarray]
"""What ``init_from`` takes: a ``Seed``, or the laws of one (a sequence or a numpy array of ints)."""


def _seed_of(item: SeedLike, name: str) -> Seed:
    """``item`` as a Seed of Python ints."""
    genes, source = (item.genes, item.source) if isinstance(item, Seed) else (item, None)
    try:
        return Seed(tuple(operator.index(law) for law in genes), source)
    except TypeError:
        raise ValueError(f"{name}: a seed schedule is a sequence of whole law numbers "
                         f"({', '.join(map(str, LAWS))}), got {type(item).__name__}") from None


def check_seeds(init_from: Iterable[SeedLike], gene_count: int, population: int) -> tuple[Seed, ...]:
    """The seed schedules of a fresh run, checked against its scenario's ``gene_count`` and its
    ``population`` (ValueError naming the schedule, by its source, else ``init_from[k]``, the
    problem and what to give instead)."""
    seeds = tuple(_seed_of(item, f"init_from[{k}]") for k, item in enumerate(init_from))
    if len(seeds) > population:
        raise ValueError(f"{len(seeds)} seed schedules for a population of {population}: give at most "
                         f"{population}, or a larger population ([ga] population, or another profile)")
    for k, seed in enumerate(seeds):
        name = seed.source or f"init_from[{k}]"
        if len(seed.genes) != gene_count:
            raise ValueError(f"{name}: {len(seed.genes)} genes, but the scenario has {gene_count}: give a "
                             f"schedule of this scenario (a best_sequence.csv of a run of it)")
        bad = next((i for i, law in enumerate(seed.genes) if law not in LAWS), None)
        if bad is not None:
            raise ValueError(f"{name}: gene {bad} has law {seed.genes[bad]}, not one of the GA's laws "
                             f"{', '.join(map(str, LAWS))} (0 = off is not searched): give a schedule of "
                             f"those laws only")
    return seeds


def seeds_data(seeds: Sequence[Seed]) -> dict[str, Any]:
    """The checkpoint settings that record ``seeds`` (none without seeds: such a checkpoint is
    the one a run wrote before seeds existed)."""
    if not seeds:
        return {}
    return {"init_from": [{"genes": seed.text, "source": seed.source} for seed in seeds]}


def stored_seeds(settings: dict[str, Any], path: str | Path) -> tuple[Seed, ...]:
    """The seeds a checkpoint's ``settings`` record (CheckpointError if they are malformed)."""
    try:
        return tuple(Seed(tuple(int(c) for c in item["genes"]), item["source"])
                     for item in settings.get("init_from", ()))
    except (TypeError, ValueError, KeyError) as exc:
        raise CheckpointError(path, f"corrupt: the run's seed schedules are malformed ({exc})") from None
