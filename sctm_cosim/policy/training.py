"""``train``: the policy's offline training (CMA-ES over the rule shapes, ``cmaes.py``) on a set
of start poses, reproducible from its seed, resumable from its checkpoint and parallel over
candidates (DEAP's ``toolbox.map`` on a process pool; the values do not depend on the workers).

A training folder holds ``policy.toml`` (the best policy found, with the settings and the
scenario it came from), ``logbook.csv``, ``checkpoint.pkl`` (after every generation), the
figures, and ``summary.json``, written last, so a folder with it is complete."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import multiprocessing
import pickle
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
from deap import base

from ..atomic import atomic_write_bytes, atomic_write_text
from ..results import csv_text, json_safe, package_versions
from ..scenario import Scenario
from .cmaes import CMAES
from .encoding import Encoding
from .episodes import Episodes, init_worker, worker_score
from .spec import Policy
from .starts import Region, draw_starts

log = logging.getLogger(__name__)

CHECKPOINT = "checkpoint.pkl"
SUMMARY = "summary.json"
POLICY = "policy.toml"
LOGBOOK = "logbook.csv"
FORMAT = 1


class TrainingError(ValueError):
    """A training that cannot start or resume; the message says why and what to do."""


@dataclass(frozen=True)
class TrainSettings:
    """One training's settings (all recorded in policy.toml and checked on resume)."""

    starts: int = 40
    generations: int = 100
    seed: int = 1
    popsize: int = 16
    sigma: float = 0.3
    region: Region = field(default_factory=Region)

    def __post_init__(self) -> None:
        for name in ("starts", "generations", "popsize"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise TrainingError(f"{name} = {v!r} must be a whole number >= 1")
        if not self.sigma > 0:
            raise TrainingError(f"sigma = {self.sigma!r} must be > 0 (CMA-ES's initial step, in input scales)")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["region"] = {"low": list(self.region.low), "high": list(self.region.high)}
        return d


@dataclass
class TrainResult:
    policy: Policy
    score: float
    successes: int
    generations: int
    folder: Path


@contextlib.contextmanager
def _mapper(episodes: Episodes, workers: int) -> Iterator[Callable[..., Any]]:
    """DEAP's toolbox.map over the candidates: built-in map, or a forkserver process pool."""
    toolbox = base.Toolbox()
    if workers <= 1:
        toolbox.register("map", map)
        yield toolbox.map
        return
    ctx = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=init_worker, initargs=(episodes,)) as pool:
        toolbox.register("map", pool.map)
        yield toolbox.map


def _scenario_sha(scenario: Scenario) -> str:
    return hashlib.sha256(scenario.to_toml().encode()).hexdigest()


def _identity(scenario: Scenario, settings: TrainSettings, init: Policy) -> dict[str, Any]:
    fixed = {k: v for k, v in settings.to_dict().items() if k != "generations"}   # a resume may extend
    return {"format": FORMAT, "scenario_sha256": _scenario_sha(scenario), "settings": fixed, "init": init.to_dict()}


def train(scenario: Scenario, settings: TrainSettings, folder: Path, init: Policy, workers: int = 1,
          resume: bool = False, progress: Callable[[int, float], None] | None = None) -> TrainResult:
    """Train from ``init`` (its laws, inputs and inference are kept) into ``folder``."""
    encoding = Encoding(init)
    ident = _identity(scenario, settings, init)
    ckpt = folder / CHECKPOINT
    if resume:
        if not ckpt.is_file():
            raise TrainingError(f"{folder} has no {CHECKPOINT} to resume from: start a new training without --resume")
        state = pickle.loads(ckpt.read_bytes())
        if state.get("identity") != ident:
            raise TrainingError(f"{folder} was trained with other settings, scenario or initial policy: resume "
                                "with the same command, or start a new training in another --out")
        es, rows, best = CMAES.restore(state["es"]), state["rows"], state["best"]
    else:
        folder.mkdir(parents=True, exist_ok=True)
        rng = np.random.default_rng(settings.seed)
        es, rows, best = CMAES(encoding.encode(), settings.sigma, settings.popsize, rng), [], None
    starts = draw_starts(scenario, settings.starts, settings.seed, settings.region)
    episodes = Episodes(scenario, starts, encoding)
    t0 = time.monotonic()
    with _mapper(episodes, workers) as map_:
        for gen in range(len(rows) + 1, settings.generations + 1):
            lap = time.monotonic()
            population = es.ask()
            scores = np.array(list(map_(worker_score if workers > 1 else episodes.score, list(population))))
            es.tell(scores)
            i = int(np.argmin(scores))
            if best is None or scores[i] < best[0]:
                best = (float(scores[i]), population[i].tolist())
            rows.append({"generation": gen, "best": float(scores[i]), "median": float(np.median(scores)),
                         "best_so_far": best[0], "sigma": float(es.strategy.sigma),
                         "wall": time.monotonic() - lap})
            atomic_write_bytes(ckpt, pickle.dumps({"identity": ident, "es": es.state(), "rows": rows, "best": best}))
            if progress is not None:
                progress(gen, best[0])
    if best is None:
        raise TrainingError("no generation ran: raise --generations")
    successes = episodes.successes(best[1])
    trained = {"scenario": scenario.name, "scenario_source": str(scenario.source),
               "scenario_sha256": ident["scenario_sha256"], "robot": dataclasses.asdict(scenario.robot), "algorithm": "CMA-ES (DEAP)",
               "objective": "mean over the training starts of log10(1 + eq. (30))", "score": best[0],
               "train_successes": successes, **settings.to_dict()}
    policy = dataclasses.replace(encoding.decode(best[1]), trained=json_safe(trained))
    atomic_write_text(folder / POLICY, policy.to_toml())
    atomic_write_text(folder / LOGBOOK, csv_text(list(rows[0]), [list(r.values()) for r in rows]))
    atomic_write_text(folder / "starts.csv", csv_text(["x0", "y0", "theta0"], starts.tolist()))
    from .plots import plot_training

    figures = plot_training(folder, scenario, policy, rows)
    summary = {"score": best[0], "train_successes": successes, "starts": settings.starts,
               "generations": settings.generations, "wall_s": time.monotonic() - t0, "workers": workers,
               "figures": [p.name for p in figures], "settings": settings.to_dict(),
               "scenario": scenario.name, "versions": package_versions()}
    atomic_write_text(folder / SUMMARY, json.dumps(json_safe(summary), indent=2))
    return TrainResult(policy, best[0], successes, settings.generations, folder)
