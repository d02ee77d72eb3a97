"""The named GA profiles, and the one place a run's configuration is resolved (``resolve_run``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from ..checkpoint import CheckpointData, CheckpointError
from ..scenario import GASettings, Scenario
from .algorithm import Algorithm, RunConfig
from .elitist import ElitistGA
from .pareto import ParetoGA
from .sctm import SCTMGA
from .seeds import SeedLike, check_seeds, stored_seeds


@dataclass(frozen=True)
class GAProfile:
    """A named algorithm with settings applied over the scenario's ``[ga]`` table (None = keep)."""

    name: str
    description: str
    algorithm: type[Algorithm] = ElitistGA
    population: int | None = None
    elite: int | None = None
    generations: int | None = None

    def __str__(self) -> str:
        return self.description

    def apply(self, ga: GASettings) -> GASettings:
        """The scenario's settings with this profile's values put in."""
        changes = {k: v for k in ("population", "elite", "generations") if (v := getattr(self, k)) is not None}
        return dataclasses.replace(ga, **changes)


PROFILES: dict[str, GAProfile] = {
    "paper": GAProfile("paper", "the scenario's [ga] table as it is: Table 2 of the paper in the "
                                "shipped scenarios (population 100, uniform crossover 0.6, mutation "
                                "1/1000, best 10)"),
    "quick": GAProfile("quick", "population 20, elite 4, 20 generations, other settings from the "
                                "scenario: for trying a scenario out", population=20, elite=4, generations=20),
    "sctm": GAProfile("sctm", "(mu + lambda) GA ranked by eq. 30 + 1e7 per penalised sample and 1e8 per unit of "
                              "their depth (+ the scenario's robustness measures): 3-tournaments, uniform "
                              "crossover, gene-wise + run-level mutation (switch shift/flip/insert/delete; after 20 % "
                              "of the generations also: hold one law to the end), duplicates not re-evaluated, a fresh "
                              "population when the best's collisions stall;\n"
                              "      for 6/7 of the population x generations budget, then a compass search on the "
                              "best one's switch times that also steers the final state to within 5e-4; the "
                              "result: the best that passes the convergence check's final-state test, if any",
                      algorithm=SCTMGA),
    "pareto": GAProfile("pareto", "NSGA-II over eq. 30, law switches and mechanical energy (PPRSCTM's energy_sum), "
                                  "collision-free by constrained domination, at the scenario's population x "
                                  "generations budget; writes the first front to front.csv and front.png",
                        algorithm=ParetoGA),
}

DEFAULT_PROFILE = "sctm"
"""The profile of ``run_ga`` and ``sctm-cosim run`` when none is named (docs/REPRODUCTION.md
says why); "paper" is the reference reproduction of the publication."""


def profile_named(name: str) -> GAProfile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown GA profile {name!r}: choose one of {', '.join(PROFILES)}") from None


def resolve_run(scenario: Scenario, profile: str | None = None, generations: int | None = None,
                stored: CheckpointData | None = None, path: Path | None = None,
                init_from: Iterable[SeedLike] = ()) -> RunConfig:
    """A run's configuration: the profile (default: the checkpoint's when resuming from
    ``stored``, else DEFAULT_PROFILE), its settings over the scenario's, the generations
    (default: the checkpoint's target, else the profile's or scenario's; a fixed-budget run
    cannot change them, another can be extended) and the seed schedules (``init_from``, checked
    by ``seeds.check_seeds``; when resuming: the checkpoint's, and others are refused).  Raises
    ValueError for impossible settings or seeds and CheckpointError for generations the
    checkpoint's budget forbids."""
    name = profile if profile is not None else stored.profile if stored is not None else DEFAULT_PROFILE
    prof = profile_named(name)
    settings = prof.apply(scenario.ga)
    algorithm = prof.algorithm
    stored_target = stored.settings.get("target_generations") if stored is not None else None
    target = int(generations) if generations is not None else \
        stored_target if stored_target is not None else settings.generations
    budget = stored_target if algorithm.fixed_budget else None   # only a fixed budget forbids others
    if target < 0:
        raise ValueError(f"generations must be >= 0, got {generations}")
    if settings.elite >= settings.population:
        raise ValueError(f"elite = {settings.elite} must be < population = {settings.population}")
    if budget is not None and budget != target:
        raise CheckpointError(path or "<checkpoint>", f"holds an '{name}' run of {budget} generations, "
                                                      f"not {target}",
                              f"resume with generations={budget} (or without generations): an "
                              f"'{name}' run's budget, hold schedule and refinement are fixed when it starts")
    init_from = tuple(init_from)
    if stored is not None and init_from:
        raise ValueError(f"init_from seeds a fresh run's initial population, but the run resumed from "
                         f"{path or '<checkpoint>'} has its population already: resume without init_from, "
                         f"or start a fresh run")
    seeds = stored_seeds(stored.settings, path or "<checkpoint>") if stored is not None else \
        check_seeds(init_from, scenario.gene_count, settings.population)
    return RunConfig(name, algorithm, settings, target, algorithm.last_ga_generation(settings, target), seeds)
