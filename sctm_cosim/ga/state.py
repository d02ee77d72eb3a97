"""A run's state, its snapshots after each complete generation, and their encoding as the
plain data of a checkpoint (``checkpoint.py`` writes and verifies the file)."""

from __future__ import annotations

import dataclasses
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from deap import tools

from ..checkpoint import CheckpointData, CheckpointError, fingerprint_of, normalised_toml
from ..evaluation import Evaluation
from ..scenario import GASettings, Scenario
from ..scores import fitness_of
from .records import new_hall_of_fame, new_logbook
from .seeds import Seed, seeds_data
from .toolbox import individual


@dataclass
class RunState:
    """Everything a run has reached: what its checkpoints store and resume from."""

    rng: random.Random
    seed: int
    population: list[Any]
    hall_of_fame: tools.HallOfFame
    logbook: tools.Logbook
    generation: int | None  # last complete generation (logbook row)
    evaluations: int = 0
    failed: int = 0
    wall_time: float = 0.0
    best: Any = None           # set by a final phase (the "sctm" refinement) once it is complete
    refined: bool = False      # whether that phase is complete
    ga_generation: int | None = None   # the GA's last generation when a final phase followed it
    refine_evaluations: int = 0

    @classmethod
    def fresh(cls, seed: int) -> RunState:
        return cls(rng=random.Random(seed), seed=seed, population=[], hall_of_fame=new_hall_of_fame(),
                   logbook=new_logbook(), generation=None)

    def advance(self, gen: int, nevals: int, failed: int, wall: float) -> None:
        """Count a recorded logbook row."""
        self.generation = gen
        self.evaluations += nevals
        self.failed += failed
        self.wall_time += wall


_EVALUATION_FIELDS = tuple(f.name for f in dataclasses.fields(Evaluation) if f.compare)   # not ``reused``


def pack(ind: Any) -> tuple[bytes, dict[str, Any]]:
    """An individual as plain data: int8 gene bytes and its evaluation's fields."""
    ev = ind.evaluation
    return np.asarray(ind, dtype=np.int8).tobytes(), {k: getattr(ev, k) for k in _EVALUATION_FIELDS}


def unpack(item: tuple[bytes, dict[str, Any]], score: Callable[[Evaluation], float] = fitness_of) -> Any:
    genes, ev = item
    ev = dict(ev)
    ev["final_state"] = tuple(ev["final_state"])
    return individual(np.frombuffer(genes, dtype=np.int8), Evaluation(**ev), score)


@dataclass(frozen=True)
class Snapshot:
    """The state after a complete generation, by reference: cheap enough to take every
    generation (individuals are never changed in place, each generation makes a new population
    list, and the logbook only grows); turned into CheckpointData only to be written."""

    generation: int
    population: list[Any]
    hall_of_fame: list[Any]
    logbook_length: int
    rng_state: tuple[Any, ...]
    evaluations: int
    failed: int
    wall_time: float
    best: Any = None  # after a final phase: the run's best, stored first in hall_of_fame

    @classmethod
    def take(cls, state: RunState, rng_state: tuple[Any, ...] | None = None) -> Snapshot:
        """``rng_state``: the generator's state at the generation's end, if it has since drawn
        ahead (the elitist GA draws the next generation's plan early)."""
        return cls(int(state.generation), state.population, list(state.hall_of_fame.items),  # type: ignore[arg-type]
                   len(state.logbook), state.rng.getstate() if rng_state is None else rng_state,
                   state.evaluations, state.failed, state.wall_time, state.best if state.refined else None)

    def data(self, state: RunState, identity: dict[str, Any]) -> CheckpointData:
        return CheckpointData(
            **identity,
            seed=state.seed,
            generation=self.generation,
            rng_state=self.rng_state,
            population=[pack(ind) for ind in self.population],
            hall_of_fame=[pack(ind) for ind in ([self.best] if self.best is not None else [])
                          + self.hall_of_fame],
            logbook=[dict(rec) for rec in state.logbook[: self.logbook_length]],
            evaluations=self.evaluations,
            failed=self.failed,
            wall_time=self.wall_time,
        )


def identity(scenario: Scenario, profile: str, settings: GASettings, target: int,
             init_from: Sequence[Seed] = ()) -> dict[str, Any]:
    """The checkpoint fields that name the run's scenario and settings; ``target``: the
    generations the run was started with (a resume without generations runs to them; a
    fixed-budget run's resume needs the same); ``init_from``: its seed schedules, recorded
    only if there are some (``seeds.seeds_data``)."""
    toml = normalised_toml(scenario)
    return dict(
        fingerprint=fingerprint_of(toml),
        scenario_toml=toml,
        scenario_name=scenario.name,
        profile=profile,
        settings=dataclasses.asdict(settings) | {"target_generations": target} | seeds_data(init_from),
    )


def restore(data: CheckpointData, path: Path, score: Callable[[Evaluation], float] = fitness_of) -> RunState:
    """The run state of a checkpoint.  One written after a final phase (its logbook has
    ``phase`` "refine" rows) stores the run's best first in hall_of_fame."""
    try:
        rng = random.Random()
        rng.setstate(data.rng_state)
        population = [unpack(item, score) for item in data.population]
        hof_items = [unpack(item, score) for item in data.hall_of_fame]
        refine_rows = [rec for rec in data.logbook if rec.get("phase") == "refine"]
        best = hof_items.pop(0) if refine_rows else None
        hof = new_hall_of_fame()
        hof.items = hof_items
        hof.keys = [ind.fitness for ind in reversed(hof.items)]
        logbook = new_logbook()
        for rec in data.logbook:
            logbook.record(**rec)
        ga_rows = [rec["gen"] for rec in data.logbook if rec.get("phase") != "refine"]
    except (TypeError, ValueError, KeyError, IndexError) as exc:
        raise CheckpointError(path, f"corrupt: the saved GA state is malformed ({exc})") from None
    return RunState(rng=rng, seed=data.seed, population=population, hall_of_fame=hof, logbook=logbook,
                    generation=data.generation, evaluations=data.evaluations, failed=data.failed,
                    wall_time=data.wall_time, best=best, refined=bool(refine_rows),
                    ga_generation=ga_rows[-1] if ga_rows else None,
                    refine_evaluations=sum(int(rec["nevals"]) for rec in refine_rows))
