"""The interface between a search algorithm and the run loop that drives it.

An ``Algorithm`` owns how generations are made and evaluated; the loop (``loop.run_ga``) owns
everything else: the back-end's lifetime, signals, checkpoints and progress.  The loop calls
``step`` until ``finished``; each step records one or more logbook rows in the run state and
returns the ``Step`` of the last one, whose snapshot the loop checkpoints.  A new algorithm is
a module with a subclass and a profile in ``profiles.py``; the loop does not change.  Its
generation 0 comes from ``Algorithm.initial_population`` (the run's seed schedules in place,
``seeds.py``); the loop refuses one that leaves them out.
"""

from __future__ import annotations

import random
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from deap import base

from ..backends import Mapper
from ..checkpoint import CheckpointError
from ..evaluation import Evaluation
from ..scenario import GASettings, Scenario
from ..scores import fitness_of
from .seeds import Seed
from .state import RunState, Snapshot
from .toolbox import Individual, make_toolbox


@dataclass(frozen=True)
class RunConfig:
    """A run's settings, resolved once (``profiles.resolve_run``) from the scenario's ``[ga]``
    table, the profile and the requested generations (or a checkpoint's)."""

    profile: str
    algorithm: type[Algorithm]
    settings: GASettings
    target: int
    """The run's last generation (logbook row)."""
    last_ga: int
    """The last generation of the GA itself (less than ``target`` if a final phase follows)."""
    init_from: tuple[Seed, ...] = ()
    """The seed schedules of the initial population (``seeds.py``); a resumed run's: those its
    checkpoint records."""


@dataclass(frozen=True)
class Hooks:
    """What the loop lends an algorithm: ``progress(gen, best)`` after a row (None: nobody
    listens), ``stop_requested()``, true once a signal has come, and ``lap()``, the seconds
    since the last lap (or since the loop started): a logbook row's ``wall``."""

    progress: Callable[[int, float], None] | None
    stop_requested: Callable[[], bool]
    lap: Callable[[], float]


@dataclass(frozen=True)
class Step:
    """The outcome of one ``Algorithm.step``: the last generation recorded, the state after it
    and whether the loop must checkpoint it whatever ``checkpoint_every`` says."""

    generation: int
    snapshot: Snapshot
    save: bool = False


class Algorithm(ABC):
    """A search driven by ``run_ga``; subclasses set the class attributes and ``step``."""

    score: Callable[[Evaluation], float] = staticmethod(fitness_of)
    """The fitness value individuals get (their DEAP ``fitness.values``)."""
    energy = False
    """Whether the evaluations must carry the FMU's energy sums (``Evaluator(energy=True)``)."""
    fixed_budget = False
    """Whether a run's generations are fixed when it starts (stored in, and checked against, its
    checkpoint) rather than extendable on resume."""

    def __init__(self, config: RunConfig, scenario: Scenario, state: RunState, hooks: Hooks) -> None:
        self.config = config
        self.scenario = scenario
        self.state = state
        self.hooks = hooks
        self.toolbox = self.make_toolbox(config.settings, scenario.gene_count, state.rng)
        self.last: Step | None = None
        """The last step recorded, set as soon as it is (``recorded``): the loop keeps it even when
        the step then fails, e.g. while sending the next generation."""

    @classmethod
    def evaluated(cls, scenario: Scenario) -> Scenario:
        """The scenario the back-end evaluates candidates in (the robustness measures of
        ``[penalty]`` cost evaluation time: an algorithm whose score ignores them turns them off)."""
        return scenario

    @classmethod
    def make_toolbox(cls, settings: GASettings, gene_count: int, rng: random.Random) -> base.Toolbox:
        return make_toolbox(settings, gene_count, rng)

    @classmethod
    def last_ga_generation(cls, settings: GASettings, target: int) -> int:
        """The GA's last generation in a run of ``target`` generations."""
        return target

    @classmethod
    def check_resume(cls, state: RunState, config: RunConfig, path: Path) -> None:
        """Refuse (CheckpointError) a restored state this run cannot continue."""
        if state.generation is not None and state.generation > config.last_ga:
            raise CheckpointError(path, f"is at generation {state.generation}, beyond the requested "
                                        f"generations = {config.target}",
                                  f"ask for generations >= {state.generation}")

    @property
    def in_flight(self) -> bool:
        """Whether a generation has been sent and not yet recorded (the loop then lets it finish)."""
        return False

    def finished(self) -> bool:
        """Whether the run is complete."""
        return self.state.generation is not None and self.state.generation >= self.config.last_ga

    def initial_population(self) -> list[Any]:
        """Generation 0's unevaluated individuals, what every algorithm starts from: the
        toolbox's random population with its first members replaced by the seed schedules
        (``config.init_from``); the generator's draws are the same with or without them."""
        population: list[Any] = self.toolbox.population(n=self.config.settings.population)
        for k, seed in enumerate(self.config.init_from):
            population[k] = Individual(seed.genes)
        return population

    def recorded(self, step: Step) -> Step:
        self.last = step
        return step

    @abstractmethod
    def step(self, mapper: Mapper) -> Step | None:
        """Make, evaluate and record the next generation (or phase), and return ``recorded(Step)``.
        None: stopped early by a signal (``hooks.stop_requested()``), nothing recorded."""
