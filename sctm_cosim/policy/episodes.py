"""The training objective: one candidate policy run from every training start by the native
driver (PPRSCTM's own loop, bit for bit), scored by the mean over the starts of
log10(1 + eq. (30)) (a geometric mean, so that a few starts that fail by orders of magnitude
do not drown the others), with the collision penalty inside eq. (30)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..scenario import Scenario
from .encoding import Encoding

FAILED = 30.0
"""The score of a start whose run failed or overflowed (log10 of 1e30)."""
GOAL_TOL = 1e-2
"""Success: final max |q - q_d| and max |q'| at most this (issue #16), and no penalised sample."""


def start_score(fitness: float) -> float:
    """log10(1 + eq. (30)) of one start, FAILED where it is not finite."""
    return math.log10(1.0 + fitness) if math.isfinite(fitness) and fitness < 1e30 else FAILED


def wrap_angle(angle: float) -> float:
    """``angle`` in [-pi, pi): an arm at theta_d + 2 pi is at the goal's pose."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def final_errors(scenario: Scenario, final: npt.ArrayLike) -> tuple[float, float]:
    """(max |q - q_d| with theta's error wrapped, max |q' - q'_d|) of a final state; inf, inf if
    it is not finite."""
    z = np.asarray(final, dtype=float) - np.array([*scenario.goal_q, *scenario.goal_qd])
    if not np.all(np.isfinite(z)):
        return math.inf, math.inf
    z[2] = wrap_angle(z[2])
    return float(np.max(np.abs(z[:3]))), float(np.max(np.abs(z[3:])))


def reached(scenario: Scenario, final: npt.ArrayLike, collisions: int) -> bool:
    """Whether a run's final state meets the goal within GOAL_TOL (``final_errors``) with no
    penalised sample."""
    return collisions == 0 and max(final_errors(scenario, final)) <= GOAL_TOL


@dataclass
class Episodes:
    """A scenario, its training starts and the encoding: ``score(genes)`` is the objective."""

    scenario: Scenario
    starts: npt.NDArray[np.float64]
    encoding: Encoding

    def __post_init__(self) -> None:
        from ..native import NativeEvaluator, SCTMPolicy

        self._native = NativeEvaluator(self.scenario)
        self._c_policy = SCTMPolicy.of
        self._qd0 = tuple(self.scenario.qd0)

    def __getstate__(self) -> dict[str, Any]:   # to a worker process: the inputs, not the library
        return {"scenario": self.scenario, "starts": self.starts, "encoding": self.encoding}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.__post_init__()

    def runs(self, genes: npt.ArrayLike) -> list[tuple[float, int, int, list[float]]]:
        """(eq. 30, penalised samples, switches, final state) from each start."""
        policy = self._c_policy(self.encoding.decode(genes))
        return [self._native.policy_episode(policy, (*q, *self._qd0)) for q in self.starts]

    def score(self, genes: npt.ArrayLike) -> float:
        return float(np.mean([start_score(r[0]) for r in self.runs(genes)]))

    def successes(self, genes: npt.ArrayLike) -> int:
        return sum(reached(self.scenario, r[3], r[1]) for r in self.runs(genes))


_WORKER: dict[str, Episodes] = {}   # one per worker process (set by the pool's initializer)


def init_worker(episodes: Episodes) -> None:
    _WORKER["episodes"] = episodes


def worker_score(genes: Any) -> float:
    return _WORKER["episodes"].score(genes)
