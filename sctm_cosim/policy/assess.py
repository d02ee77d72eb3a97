"""A policy judged on start poses it was not trained on, through PPRSCTM.fmu: per start, eq. (30),
the final errors (theta's wrapped), switches, the exact clearance and the convergence check
(h/5, h/10, 1e-6 perturbations); success = collision-free by the exact check, final
max |q - q_d| <= 1e-2 and max |q'| <= 1e-2, and converged.  Optionally on a perturbed robot per
start (robustness), and an open-loop schedule replayed on the same robots beside it."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..scenario import Scenario
from .episodes import GOAL_TOL, final_errors, wrap_angle
from .spec import Policy

PERTURBED = ("m_x", "m_y", "m", "I", "d_x", "d_y", "d_theta")
"""The robot parameters a robustness draw moves: the masses, the inertia and the damping."""


@dataclass(frozen=True)
class StartResult:
    """One start's outcome (``robot``: the parameters moved for it, empty if none)."""

    start: tuple[float, float, float]
    fitness: float
    position_error: float
    velocity_error: float
    switches: int
    min_clearance: float
    collision_free: bool
    converged: bool
    robot: dict[str, float]
    error: str | None = None
    final: tuple[float, ...] = ()
    """The final state (x, y, theta, vx, vy, omega); empty when the run failed."""
    balance: float = math.nan
    """The passive joint's balance P at the end, relative to the goal's (``joint_balance``)."""

    @property
    def success(self) -> bool:
        return (self.error is None and self.collision_free and self.converged
                and self.position_error <= GOAL_TOL and self.velocity_error <= GOAL_TOL)

    def row(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d.update(x0=self.start[0], y0=self.start[1], theta0=self.start[2], success=self.success)
        final = d.pop("final") or [math.nan] * 6
        d.update({f"{k}_final": v for k, v in zip(("x", "y", "theta", "vx", "vy", "omega"), final)})
        del d["start"]
        return {**{k: d.pop(k) for k in ("x0", "y0", "theta0", "success")}, **d}


def joint_balance(scenario: Scenario, z: npt.ArrayLike) -> float:
    """P = J w + d_theta e_theta + m l_g (cos(theta) vy - sin(theta) vx) of state z, minus the
    goal state's (theta's error wrapped): the quantity the carriage forces change only by
    dP/dt = -m l_g w (cos(theta) vx + sin(theta) vy). At rest theta relaxes to the goal's angle
    plus P / d_theta, so a run that ends at rest with P != 0 misses theta (docs/POLICY.md)."""
    r = scenario.robot
    x = np.asarray(z, dtype=float)
    g = np.array([*scenario.goal_q, *scenario.goal_qd])
    e_theta = wrap_angle(x[2] - g[2])
    c, j = r.m * r.l_g, r.I + r.m * r.l_g ** 2

    def moving(v: npt.NDArray[np.float64]) -> float:
        return float(j * v[5] + c * (math.cos(v[2]) * v[4] - math.sin(v[2]) * v[3]))

    return moving(x) - moving(g) + r.d_theta * float(e_theta)


def perturbed_robots(scenario: Scenario, n: int, rel: float, seed: int) -> list[dict[str, float]]:
    """``n`` robots with each PERTURBED parameter off by a uniform factor in [1 - rel, 1 + rel]."""
    rng = np.random.default_rng(seed)
    base = dataclasses.asdict(scenario.robot)
    return [{k: float(base[k] * (1.0 + rel * (2.0 * rng.random() - 1.0))) for k in PERTURBED} for _ in range(n)]


def with_start(scenario: Scenario, q: npt.ArrayLike, robot: dict[str, float] | None = None) -> Scenario:
    """The scenario from pose q at rest (and with the robot's parameters replaced, if given)."""
    kw: dict[str, Any] = {"q0": tuple(np.asarray(q, dtype=float).tolist()), "qd0": (0.0, 0.0, 0.0)}
    if robot:
        kw["robot"] = dataclasses.replace(scenario.robot, **robot)
    return scenario.with_overrides(**kw)


def run_start(scenario: Scenario, policy: Policy | None, genes: npt.ArrayLike | None = None,
              robot: dict[str, float] | None = None) -> StartResult:
    """One start through the FMU under ``policy`` (or the open-loop ``genes`` if policy is None)."""
    from ..convergence import check_convergence
    from ..evaluation import Evaluator
    from ..fmus import FMUError
    from ..geometry import clearance

    g = np.ones(scenario.gene_count, dtype=np.int64) if genes is None else np.asarray(genes, dtype=np.int64)
    start = (scenario.q0[0], scenario.q0[1], scenario.q0[2])
    try:
        with Evaluator(scenario, policy=policy) as ev:
            evaluation = ev.evaluate(g)
            trajectory = ev.simulate(g)
    except FMUError as exc:
        return StartResult(start, math.inf, math.inf, math.inf, 0, math.nan, False, False, robot or {}, str(exc))
    if not evaluation.ok:
        return StartResult(start, math.inf, math.inf, math.inf, 0, math.nan, False, False, robot or {},
                           evaluation.error)
    clr = clearance(trajectory.time, trajectory.states, scenario)
    report = check_convergence(scenario, g, nominal=(evaluation, trajectory), policy=policy)
    pos, vel = final_errors(scenario, evaluation.final_state)
    final = tuple(float(v) for v in evaluation.final_state)
    return StartResult(start, evaluation.total, pos, vel, evaluation.switches, clr.min_clearance,
                       clr.collision_free, report.converged, robot or {}, None, final,
                       joint_balance(scenario, final))
