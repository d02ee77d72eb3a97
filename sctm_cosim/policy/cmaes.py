"""CMA-ES (DEAP's ``cma.Strategy``) with an ask/tell interface and its own random generator, so
a training run is reproducible and its state (strategy and generator) is one picklable object."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from deap import base, cma


class _Fitness(base.Fitness):   # type: ignore[misc]
    weights = (-1.0,)


class _Candidate(list):   # type: ignore[type-arg]
    fitness: _Fitness


class CMAES:
    """Minimises over real vectors: ``ask()`` a population, ``tell(fitnesses)`` its values."""

    def __init__(self, x0: npt.ArrayLike, sigma: float, popsize: int, rng: np.random.Generator) -> None:
        if popsize < 4:
            raise ValueError(f"popsize = {popsize}: CMA-ES needs at least 4 candidates a generation")
        if not sigma > 0:
            raise ValueError(f"sigma = {sigma}: the initial step size must be > 0")
        self.strategy = cma.Strategy(centroid=list(np.asarray(x0, dtype=float)), sigma=float(sigma),
                                     lambda_=int(popsize))
        self.rng = rng
        self._asked: npt.NDArray[np.float64] | None = None

    def ask(self) -> npt.NDArray[np.float64]:
        """The next population, one row per candidate (Strategy.generate's draw, from ``rng``)."""
        s = self.strategy
        z = self.rng.standard_normal((s.lambda_, s.dim))
        self._asked = np.asarray(s.centroid + s.sigma * z @ s.BD.T)
        return self._asked

    def tell(self, fitnesses: npt.ArrayLike) -> None:
        """Update the strategy with the values (lower is better) of the last ``ask``."""
        if self._asked is None:
            raise RuntimeError("tell() without ask(): ask for a population first")
        values = np.asarray(fitnesses, dtype=float)
        if values.shape != (len(self._asked),):
            raise ValueError(f"tell() needs {len(self._asked)} fitness values, got shape {values.shape}")
        population = []
        for row, value in zip(self._asked, values):
            c = _Candidate(row.tolist())
            c.fitness = _Fitness((float(value) if np.isfinite(value) else 1e300,))
            population.append(c)
        self.strategy.update(population)
        self._asked = None

    def state(self) -> dict[str, Any]:
        return {"strategy": self.strategy, "rng": self.rng.bit_generator.state}

    @classmethod
    def restore(cls, state: dict[str, Any]) -> "CMAES":
        self = cls.__new__(cls)
        self.strategy = state["strategy"]
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = state["rng"]
        self._asked = None
        return self
