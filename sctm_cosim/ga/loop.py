"""``run_ga``: the one loop that drives every algorithm, with its back-end, signals and checkpoints.

Checkpoints: with ``checkpoint=path`` the state after every ``checkpoint_every``-th generation
(generation 0 included), after any step the algorithm marks, after the last one, and when an
error stops the run, is written atomically (``checkpoint.py``).  Signals: see ``signals.py``.
``resume=True`` continues from the checkpoint to exactly the result an uninterrupted run gives.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from ..backends import make_mapper
from ..backends.counting import ReuseCounter
from ..checkpoint import CheckpointData, check_checkpoint, read_checkpoint, save_checkpoint
from ..scenario import Scenario, valid_seed
from ..scores import fitness_of
from .algorithm import Algorithm, Hooks, RunConfig
from .profiles import resolve_run
from .result import GAResult
from .seeds import SeedLike
from .signals import Abandon, GAInterrupted, SignalGuard
from .state import RunState, Snapshot, identity, restore


log = logging.getLogger(__name__)


class AllCandidatesFailed(ValueError):
    """Every candidate of the initial population failed: the scenario cannot run, and the run
    stops after generation 0 instead of evolving failures (the CLI's exit status 2)."""


def _check_not_all_failed(state: RunState, scenario: Scenario) -> None:
    """Raise AllCandidatesFailed, with the FMU's reason, if all of generation 0 failed."""
    if state.generation != 0 or state.evaluations == 0 or state.failed < state.evaluations:
        return
    reasons = [ind.evaluation.error for ind in state.population if ind.evaluation.error]
    why = (f"the first failure: {reasons[0]}" if reasons else
           "none failed in the FMU: every fitness is inf, so the weights ([weights], penalty.zeta) "
           "turn the errors into overflow; use smaller weights")
    raise AllCandidatesFailed(f"{scenario.source}: every one of the {state.evaluations} candidates of "
                              f"generation 0 failed, so the scenario cannot run; {why}")


def _check_seeded(algorithm: Algorithm, generation: int) -> None:
    """Refuse (RuntimeError) an algorithm whose generation 0 left out the run's seed schedules:
    it must start from ``Algorithm.initial_population``."""
    if generation != 0 or not algorithm.config.init_from:
        return
    members = {tuple(ind) for ind in algorithm.state.population}
    if any(seed.genes not in members for seed in algorithm.config.init_from):
        raise RuntimeError(f"profile '{algorithm.config.profile}' ({type(algorithm).__name__}) did not seed its "
                           "initial population: its generation 0 must start from Algorithm.initial_population()")


def _lap_timer() -> Callable[[], float]:
    """``lap()``: seconds since the last call (or since this timer was made)."""
    last = [time.perf_counter()]

    def lap() -> float:
        now = time.perf_counter()
        wall, last[0] = now - last[0], now
        return wall
    return lap


def _initial_state(config: RunConfig, scenario: Scenario, stored: CheckpointData | None, path: Path | None,
                   seed: int | None) -> RunState:
    """A fresh run's state, or the checkpoint's after checking that this run may continue it."""
    if stored is None:
        return RunState.fresh(config.settings.seed if seed is None else int(seed))
    assert path is not None
    data = check_checkpoint(stored, path, scenario, profile=config.profile, seed=seed)
    state = restore(data, path, config.algorithm.score)
    config.algorithm.check_resume(state, config, path)
    return state


class _Run:
    """One call of ``run_ga``: the algorithm, the last complete snapshot and what is written."""

    def __init__(self, algorithm: Algorithm, guard: SignalGuard, path: Path | None, identity: dict[str, Any],
                 resumed: bool) -> None:
        self.algorithm, self.state, self.guard = algorithm, algorithm.state, guard
        self.path, self.identity = path, identity
        self.initial = Snapshot.take(self.state) if self.state.generation is not None else None
        self.written = self.state.generation if resumed else None

    @property
    def snapshot(self) -> Snapshot | None:
        """The last complete state: the algorithm's last recorded step, else the one started from."""
        return self.algorithm.last.snapshot if self.algorithm.last is not None else self.initial

    def save(self, snapshot: Snapshot) -> None:
        if self.path is None:
            return
        self.guard.critical = True
        try:
            save_checkpoint(self.path, snapshot.data(self.state, self.identity))
        finally:
            self.guard.critical = False
        self.written = snapshot.generation
        log.debug("checkpoint of generation %s written to %s", snapshot.generation, self.path)

    def save_last(self) -> None:
        if self.snapshot is not None and self.written != self.snapshot.generation:
            self.save(self.snapshot)

    def loop(self, mapper: Any, every: int) -> None:
        """Step the algorithm until it is finished or a signal came (a generation in flight is
        finished and kept); checkpoint and report each step."""
        algorithm, guard, state = self.algorithm, self.guard, self.state
        progress = algorithm.hooks.progress
        algorithm.hooks.lap()   # the first row's wall starts here
        while not algorithm.finished() and (not guard.stop_requested() or algorithm.in_flight):
            step = algorithm.step(mapper)
            if step is None:
                return
            _check_not_all_failed(state, self.algorithm.scenario)
            _check_seeded(algorithm, step.generation)
            if step.save or step.generation % every == 0:
                self.save(step.snapshot)
            if progress is not None:
                best = state.best if state.refined else state.hall_of_fame[0]
                progress(step.generation, fitness_of(best.evaluation))


@contextlib.contextmanager
def _mapper(algorithm: Algorithm, workers: int, dask_scheduler: str | None, dask_local_workers: int | None,
            prefix_reuse: bool) -> Iterator[ReuseCounter | None]:
    """The run's back-end (``make_mapper``), counting what prefix reuse saved; None if the run
    has nothing left to evaluate."""
    if algorithm.finished():
        yield None
        return
    with make_mapper(algorithm.evaluated(algorithm.scenario), workers, dask_scheduler, dask_local_workers,
                     energy=algorithm.energy, prefix_reuse=prefix_reuse) as mapper:
        yield ReuseCounter(mapper, algorithm.scenario.timing.t_end)


def _start(scenario: Scenario, generations: int | None, seed: int | None, checkpoint: Path | None, resume: bool,
           progress: Callable[[int, float], None] | None, profile: str | None,
           init_from: Iterable[SeedLike]) -> _Run:
    """``run_ga``'s set-up: the run's configuration, its algorithm on the fresh or restored
    state, and the ``_Run`` that steps and checkpoints it (nothing is evaluated yet)."""
    if seed is not None:
        seed = valid_seed(seed)
    path = Path(checkpoint) if checkpoint is not None else None
    if resume and path is None:
        raise ValueError("resume=True needs the checkpoint path to resume from")
    stored = read_checkpoint(path) if resume else None  # type: ignore[arg-type]
    config = resolve_run(scenario, profile, generations, stored, path, init_from)
    state = _initial_state(config, scenario, stored, path, seed)
    guard = SignalGuard()
    algorithm = config.algorithm(config, scenario, state, Hooks(progress, guard.stop_requested, _lap_timer()))
    return _Run(algorithm, guard, path, identity(scenario, config.profile, config.settings, config.target,
                                                 config.init_from) if path is not None else {}, resumed=resume)


def run_ga(scenario: Scenario, *, generations: int | None = None, seed: int | None = None,
           workers: int = 1, dask_scheduler: str | None = None, dask_local_workers: int | None = None,
           checkpoint: Path | None = None, resume: bool = False,
           progress: Callable[[int, float], None] | None = None,
           profile: str | None = None, prefix_reuse: bool = True,
           init_from: Iterable[SeedLike] = ()) -> GAResult:
    """Evolve switching sequences for ``scenario``; returns the best one and the run's records.

    ``profile`` (``PROFILES``; default: the checkpoint's when resuming, else DEFAULT_PROFILE)
    names the algorithm and its settings; ``generations`` (default: the profile's or
    scenario's; a fixed-budget profile's checkpoint keeps its own) is the last logbook row to
    reach, generation 0 being the random initial population.  ``seed`` defaults to the
    scenario's; the same seed gives the same logbook (except ``wall``) and best sequence on every
    back-end: ``workers`` processes (1 = in this process, 0 = one per CPU), or Dask with
    ``dask_scheduler`` or ``dask_local_workers`` (``backends.make_mapper``).  ``checkpoint``: the
    file written as the module docstring says (a fresh run overwrites it); ``resume=True``
    continues from it (``CheckpointError`` if it is missing, damaged, of another scenario,
    profile or seed, or beyond ``generations``).  ``progress(gen, best_fitness)`` is called after
    every logbook row.  ``prefix_reuse=False`` simulates every candidate from t = 0 (the same
    results bit for bit; ``GAResult.reused_share`` says what reuse saved).  ``init_from``: seed
    schedules (``seeds.Seed``s or laws) that replace the first members of the random initial
    population, for every profile (``seeds.py``; not with ``resume``).  Raises
    ``GAInterrupted`` (a KeyboardInterrupt) on SIGINT/SIGTERM after writing the checkpoint of the
    last complete generation."""
    run = _start(scenario, generations, seed, checkpoint, resume, progress, profile, init_from)
    algorithm, state, guard, path, config = run.algorithm, run.state, run.guard, run.path, run.algorithm.config
    abandoned = False
    counter: ReuseCounter | None = None
    with guard:
        try:
            with _mapper(algorithm, workers, dask_scheduler, dask_local_workers, prefix_reuse) as counter:
                guard.abandonable = True
                try:
                    run.loop(counter, config.settings.checkpoint_every)
                finally:
                    guard.abandonable = False
        except AllCandidatesFailed:
            raise   # nothing to resume: no checkpoint
        except Abandon:
            abandoned = True  # the current generation is dropped; run.snapshot is the last complete one
        except BaseException:
            # an error (a crashed worker pool, a failing progress callback, ...): keep what is
            # complete, so the run can be resumed after fixing the cause
            with contextlib.suppress(Exception):
                run.save_last()
            raise
        run.save_last()
        if (abandoned or not algorithm.finished()) and guard.received is not None:
            raise GAInterrupted(guard.received, None if run.snapshot is None else run.snapshot.generation,
                                path if run.snapshot is not None else None)
    return dataclasses.replace(GAResult.of(state, config.profile, scenario.min_dwell_genes),
                               reused_share=counter.share if counter is not None else None,
                               init_from=config.init_from)
