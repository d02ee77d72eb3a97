"""Scenario files: the robot, controller, task, obstacles and GA settings of one SCTM run.

A scenario is a TOML file (see ``scenarios/case1.toml``) read into frozen dataclasses.
Every value is checked on load; a bad file raises ``ScenarioError`` whose message names
the file, the dotted field, what is wrong and what is expected.

Link geometry convention (used by ``geometry.py`` and the fitness penalty, eq. 28-31):

* link 1, ``x_carriage``: a box centred at (x, 0), axis-aligned (ellipse angle 0);
* link 2, ``y_carriage``: a box centred at (x, y), axis-aligned (ellipse angle 0);
* link 3, ``arm``: a bar from the pivot (x, y) along the angle theta.  Its ellipse and
  rectangle are centred on the bar's midpoint (x + L/2 cos theta, y + L/2 sin theta)
  and rotated by theta.

For every link ``length`` is measured along the link's own X axis (global X for both
carriages, the bar's axis for the arm) and ``width`` across it.  ``a_hat = length/2``,
``b_hat = width/2`` and the inflated semi-axes are (eq. 28 plus the paper's margin d)
``a = a_hat (1 + alpha) + d`` and ``b = b_hat (1 + beta) + d``.
"""

from __future__ import annotations

import dataclasses
import math
import stat
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from .obstacles import AnyObstacle, Obstacle, PolygonObstacle, RectangleObstacle

__all__ = [   # the obstacle shapes live in obstacles.py and are re-exported here
    "LINK_NAMES", "MAX_SCENARIO_BYTES", "MAX_SEED", "AnyObstacle", "Controller", "GASettings", "Link", "Obstacle",
    "Penalty", "PolygonObstacle", "RectangleObstacle", "Robot", "Scenario", "ScenarioError", "Timing", "Vec3", "Vec6",
    "Weights", "load_scenario", "parse_scenario", "valid_seed",
]

LINK_NAMES = ("x_carriage", "y_carriage", "arm")

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


class ScenarioError(ValueError):
    """A scenario file or dictionary that cannot be used; the message says where and why."""

    def __init__(self, source: str, field_path: str, message: str):
        self.source = source
        self.field = field_path
        prefix = f"{source}: {field_path}: " if field_path else f"{source}: "
        super().__init__(prefix + message)


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class Robot:
    """Table 1 parameters of the PPR manipulator."""

    m_x: float
    m_y: float
    m: float
    l_g: float
    I: float  # noqa: E741 - the paper's name
    d_x: float
    d_y: float
    d_theta: float


@dataclass(frozen=True)
class Controller:
    """PD gains of eq. (7) per coordinate (x, y, theta), force limit and singularity guard."""

    Kp: Vec3
    Kv: Vec3
    f_max: float
    det_min: float
    dls_lambda: Vec3 = (0.0, 0.0, 0.0)   # per law; > 0: damped least squares at every state
    dls_sigma: float = 0.0    # > 0: the damping fades with Mc's smaller singular value
    smooth_limit: bool = False   # True: forces limited by F / sqrt(1 + (F / f_max)^2), not clipped


@dataclass(frozen=True)
class Timing:
    """Time frame t_N, sampling period of the fitness sum and integrator step."""

    t_end: float
    sample_period: float
    integrator_step: float

    @property
    def n_samples(self) -> int:
        """N, the number of samples k = 1..N (t = k * sample_period)."""
        return round(self.t_end / self.sample_period)


@dataclass(frozen=True)
class Weights:
    """Eq. (32): ``w`` for samples 1..switch_sample-1, ``w_star`` for switch_sample..N."""

    switch_sample: int
    w: Vec6
    w_star: Vec6


@dataclass(frozen=True)
class Penalty:
    """Eq. (30) penalty factor zeta and the ellipse margin d; the fragile-use guards of the
    "sctm" ranking (docs/FIDELITY.md), 0 = off."""

    zeta: float
    margin: float
    det_guard: float = 0.0
    swing_guard: float = 0.0
    twin_eps: float = 0.0


@dataclass(frozen=True)
class Link:
    """One link's rectangle (length x width) and its ellipse inflation factors (eq. 28)."""

    name: str
    length: float
    width: float
    alpha: float
    beta: float
    checked: bool

    @property
    def a_hat(self) -> float:
        """Half the link's length."""
        return self.length / 2

    @property
    def b_hat(self) -> float:
        """Half the link's width."""
        return self.width / 2

    def semi_axes(self, margin: float) -> tuple[float, float]:
        """Ellipse semi-axes (a, b) = (a_hat(1+alpha)+d, b_hat(1+beta)+d), eq. (28) plus margin d."""
        return (
            self.a_hat + self.alpha * self.a_hat + margin,
            self.b_hat + self.beta * self.b_hat + margin,
        )


MAX_SEED = 2**63 - 1
"""The largest seed: the largest integer a TOML file (a run folder's scenario.toml) holds."""


def valid_seed(value: object, where: str = "seed") -> int:
    """``value`` as a seed, or ValueError naming ``where``: a whole number 0..MAX_SEED (a negative
    seed would silently repeat its absolute value's run: Python's generator takes abs())."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise ValueError(f"{where} = {value!r} is invalid: use a whole number from 0 to 2**63 - 1 "
                         "(negative seeds would repeat another seed's run; a run folder's scenario.toml "
                         "cannot hold more)")
    return value


@dataclass(frozen=True)
class GASettings:
    """Table 2 GA settings plus reproducibility and checkpointing."""

    population: int
    crossover_rate: float
    swap_probability: float
    mutation_rate: float
    elite: int
    generations: int
    seed: int
    checkpoint_every: int


@dataclass(frozen=True)
class Scenario:
    """A complete, validated SCTM scenario; ``source`` is where it came from (not compared)."""

    name: str
    description: str
    robot: Robot
    controller: Controller
    q0: Vec3
    qd0: Vec3
    goal_q: Vec3
    goal_qd: Vec3
    timing: Timing
    gene_count: int
    weights: Weights
    penalty: Penalty
    links: tuple[Link, Link, Link]
    obstacles: tuple[AnyObstacle, ...]   # discs, rectangles, convex polygons (obstacles.py)
    ga: GASettings
    min_dwell: float = 0.0   # [genes] min_dwell: the shortest time a law holds between switches (0: any)
    start_region: tuple[Vec3, Vec3] | None = None
    """[policy] start_low, start_high: the box of start poses (x, y, theta) that train-policy and
    evaluate-policy draw from (None: their default, docs/POLICY.md)."""
    source: str = field(default="<string>", compare=False)

    @property
    def gene_duration(self) -> float:
        """Time each gene's controller index is held: t_end / gene_count."""
        return self.timing.t_end / self.gene_count

    @property
    def min_dwell_genes(self) -> int:
        """min_dwell in whole genes (rounded up): the shortest run of equal genes before a switch."""
        return max(1, math.ceil(self.min_dwell / self.gene_duration - 1e-9)) if self.min_dwell > 0 else 1

    def link(self, name: str) -> Link:
        """The link called ``name`` (one of LINK_NAMES)."""
        for link in self.links:
            if link.name == name:
                return link
        raise KeyError(name)

    def without_robustness(self) -> "Scenario":
        """This scenario with the ``[penalty]`` robustness measures (det_guard, swing_guard,
        twin_eps) off: the same eq. (30), less evaluation time (not validated again: turning them
        off cannot make a scenario invalid)."""
        return dataclasses.replace(self, penalty=dataclasses.replace(self.penalty, det_guard=0.0, swing_guard=0.0,
                                                                     twin_eps=0.0))

    def with_exact_law(self) -> "Scenario":
        """This scenario with the exact law of eq. (6) and the clip instead of the smooth closed
        loop (no dls_lambda, no smooth_limit; docs/FIDELITY.md)."""
        return self.with_overrides(controller=dataclasses.replace(self.controller, dls_lambda=(0.0, 0.0, 0.0),
                                                                  dls_sigma=0.0, smooth_limit=False))

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a plain dictionary in the TOML layout (inverse of parse_scenario)."""
        data: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "robot": dataclasses.asdict(self.robot),
            "controller": {
                "Kp": list(self.controller.Kp),
                "Kv": list(self.controller.Kv),
                "f_max": self.controller.f_max,
                "det_min": self.controller.det_min,
            },
            "initial": {"q": list(self.q0), "qd": list(self.qd0)},
            "goal": {"q": list(self.goal_q), "qd": list(self.goal_qd)},
            "time": dataclasses.asdict(self.timing),
            "genes": {"count": self.gene_count, **({"min_dwell": self.min_dwell} if self.min_dwell else {})},
            "weights": {
                "switch_sample": self.weights.switch_sample,
                "w": list(self.weights.w),
                "w_star": list(self.weights.w_star),
            },
            "penalty": dataclasses.asdict(self.penalty),
            "links": [dataclasses.asdict(link) for link in self.links],
            "ga": dataclasses.asdict(self.ga),
        }
        if any(self.controller.dls_lambda):
            data["controller"]["dls_lambda"] = list(self.controller.dls_lambda)
        if self.controller.dls_sigma:
            data["controller"]["dls_sigma"] = self.controller.dls_sigma
        if self.controller.smooth_limit:
            data["controller"]["smooth_limit"] = True
        if self.obstacles:
            data["obstacles"] = [o.to_dict() for o in self.obstacles]
        if self.start_region is not None:
            data["policy"] = {"start_low": list(self.start_region[0]), "start_high": list(self.start_region[1])}
        return data

    def to_toml(self) -> str:
        """The scenario as TOML text; ``parse_scenario(tomllib.loads(text))`` gives it back."""
        return tomli_w.dumps(self.to_dict())

    def with_overrides(self, **kwargs: Any) -> "Scenario":
        """A copy with top-level fields replaced, validated again like a loaded file."""
        changed = dataclasses.replace(self, **kwargs)
        return parse_scenario(changed.to_dict(), self.source)


# --------------------------------------------------------------------------- loading


MAX_SCENARIO_BYTES = 1 << 20
"""The largest scenario file read (1 MiB): anything bigger is not one, and is not read into memory."""


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file; raises ScenarioError naming the file on any problem."""
    source = str(path)
    try:
        info = Path(path).stat()
        if not stat.S_ISREG(info.st_mode):   # a device or a pipe would be read forever
            raise ScenarioError(source, "", "not a regular file (expected a scenario .toml file)")
        if info.st_size > MAX_SCENARIO_BYTES:
            raise ScenarioError(source, "", f"{info.st_size:,} bytes is not a scenario file (at most "
                                            f"{MAX_SCENARIO_BYTES:,}; the shipped ones have about 6,000)")
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise ScenarioError(source, "", "file not found (expected a scenario .toml file)") from None
    except OSError as exc:
        raise ScenarioError(source, "", f"cannot read file: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8-sig"))   # a byte-order mark (some editors write one) is fine
    except UnicodeDecodeError as exc:
        raise ScenarioError(source, "", f"not UTF-8 text ({exc.reason}); TOML must be UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "", f"TOML syntax error: {exc}") from None
    return parse_scenario(data, source)


def parse_scenario(data: dict[str, Any], source: str = "<string>") -> Scenario:
    """Validate a dictionary in the TOML layout and build a Scenario; ``source`` names it in errors.
    The values the FMU takes are checked by the FMU itself (``scenario_fmu.check_with_fmu``)."""
    from .scenario_fmu import check_with_fmu
    from .scenario_parser import ScenarioParser   # it builds this module's dataclasses

    scenario = ScenarioParser(source).scenario(data)
    check_with_fmu(scenario)
    return scenario
