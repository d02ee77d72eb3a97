"""sctm-cosim: the switching computed torque method (Udawatta et al. 2002) for
the underactuated PPR manipulator, as FMI 2.0 co-simulation FMUs driven by a
DEAP genetic algorithm through fmpy.

The public API is small:

- ``load_scenario(path) -> Scenario``: a validated scenario file.
- ``Evaluator(scenario)``: one PPRSCTM.fmu instance; ``evaluate(genes)`` gives
  the fitness of eq. (30) as an ``Evaluation``, ``simulate(genes)`` a
  ``Trajectory``.
- ``run_ga(scenario, ...) -> GAResult``: the DEAP evolution of a sequence.

A gene is a law number exactly as the FMU's ``controller`` input takes it:
1 = (x, y), 2 = (y, theta), 3 = (x, theta).
"""

from importlib.metadata import PackageNotFoundError, version as _version
from typing import Any

from .evaluation import Evaluation, Evaluator, Trajectory
from .scenario import Scenario, ScenarioError, load_scenario

try:
    __version__ = _version("sctm-cosim")   # the one version string: pyproject.toml's
except PackageNotFoundError:   # a checkout that was never installed
    __version__ = "0+unknown"

__all__ = [
    "__version__",
    "Evaluation",
    "Evaluator",
    "GAResult",
    "PROFILES",
    "Scenario",
    "ScenarioError",
    "Trajectory",
    "load_scenario",
    "run_ga",
]


def __getattr__(name: str) -> Any:
    # The GA pulls in DEAP and the back-ends; import it on first use.
    if name in ("run_ga", "GAResult", "PROFILES"):
        from . import ga

        return getattr(ga, name)
    raise AttributeError(f"module 'sctm_cosim' has no attribute {name!r}")
