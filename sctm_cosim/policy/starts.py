"""Start poses for training and evaluation: drawn uniformly from a box with their own seed, at
rest, leaving out poses whose checked links touch an obstacle (the exact check)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..scenario import Scenario

DEFAULT_LOW = (-0.5, -0.5, -math.pi)
DEFAULT_HIGH = (0.5, 0.5, math.pi)
MAX_DRAWS = 100
"""Draws per start kept before a region that is mostly inside obstacles is refused."""


@dataclass(frozen=True)
class Region:
    """The box of start poses (x [m], y [m], theta [rad]), low to high."""

    low: tuple[float, float, float] = DEFAULT_LOW
    high: tuple[float, float, float] = DEFAULT_HIGH

    def __post_init__(self) -> None:
        for name, v in (("low", self.low), ("high", self.high)):
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"start region {name} = {v!r}: give 3 finite numbers x, y, theta")
        if any(a > b for a, b in zip(self.low, self.high)):
            raise ValueError(f"start region low {self.low} is above high {self.high} in some coordinate")


def collides(scenario: Scenario, q: npt.ArrayLike) -> bool:
    """Whether a checked link overlaps an obstacle at pose q (x, y, theta), by the exact check."""
    from ..geometry import clearance

    if not scenario.obstacles:
        return False
    return not clearance([0.0], [[*np.asarray(q, dtype=float), 0.0, 0.0, 0.0]], scenario).collision_free


def draw_starts(scenario: Scenario, n: int, seed: int, region: Region = Region()) -> npt.NDArray[np.float64]:
    """``n`` collision-free start poses, rows (x, y, theta), reproducible from ``seed``."""
    if n < 1:
        raise ValueError(f"starts = {n}: draw at least one start pose")
    rng = np.random.default_rng(seed)
    low, high = np.array(region.low), np.array(region.high)
    kept: list[npt.NDArray[np.float64]] = []
    for _ in range(MAX_DRAWS * n):
        q = low + (high - low) * rng.random(3)
        if not collides(scenario, q):
            kept.append(q)
            if len(kept) == n:
                return np.array(kept)
    raise ValueError(f"only {len(kept)} of {MAX_DRAWS * n} start poses drawn in {region} are clear of the "
                     f"obstacles of {scenario.source}: widen the region or move the obstacles")
