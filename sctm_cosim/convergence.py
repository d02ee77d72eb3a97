"""Convergence check: does a schedule's outcome survive a finer integrator step and tiny perturbations?

A switching sequence is re-simulated in these variants of its scenario (``variants``):

* ``nominal``  the scenario as it is (integrator step h);
* ``h/5``, ``h/10``  ``[time] integrator_step`` divided by 5 and by 10.  The FMU cuts its RK4
  step to land on every communication point and sample instant, so any smaller step is valid
  (scenario validation only asks step <= sample_period);
* ``start+``, ``start-``  every start value (q0 and q'0) moved by +-1e-6 in the fixed sign
  pattern (+, -, +, -, +, -) and its negation;
* ``params+``, ``params-``  every robot parameter (m_x, m_y, m, l_g, I, d_x, d_y, d_theta)
  scaled by (1 +- 1e-6) in the same alternating sign pattern and its negation.  Mixed signs,
  because scaling every mass, inertia and damping alike leaves the computed-torque closed loop
  unchanged wherever no force saturates.  The controller's model and the plant are the same
  parameters in PPRSCTM.fmu, so this perturbs both.

Each variant is evaluated (eq. 30 through ``Evaluator.evaluate``) and simulated
(``Evaluator.simulate``; the exact clearance of ``geometry.clearance`` on that trajectory).

Verdict: ``converged`` when every variant simulates, every variant's final state (x, y, theta,
vx, vy, omega) is within ``TOLERANCE`` (max norm) of the nominal one, the step variants are also
within it of each other, and collision-free status is the same in every variant.
``meets_targets`` is per variant: collision-free, final max|q - q_d| <= 1e-3 and max|q'| <= 1e-3.

TOLERANCE = 1e-4 (docs/FIDELITY.md has the measurements): 10 times tighter than the 1e-3
targets, so a converged schedule cannot cross a target between variants by more than a tenth of
it; and above what converged schedules show (the fixed-step RK4 error of schedules that switch
and saturate reaches a few 1e-5 at h = 0.01: up to 6e-5 measured), while step-sensitive
schedules differ by 1e-3 to metres.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import numpy.typing as npt

from .scenario import Scenario

if TYPE_CHECKING:   # imported where used: the FMU side is loaded only to simulate
    from .evaluation import Evaluation, Genes, Trajectory

TOLERANCE = 1e-4
"""Max-norm distance between final states (m, rad, m/s, rad/s) that still counts as the same outcome."""
TARGET = 1e-3
"""The product's targets: final max|q - q_d| and max|q'| at most this, collision-free."""
STEP_DIVISORS = (5, 10)
STATE_EPS = 1e-6
PARAM_REL = 1e-6
SIGNS = (1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0)
ROBOT_PARAMS = ("m_x", "m_y", "m", "l_g", "I", "d_x", "d_y", "d_theta")


@dataclass(frozen=True)
class VariantResult:
    """One variant's outcome."""

    name: str
    description: str
    integrator_step: float
    total: float                    # eq. (30)
    tracking: float
    penalty: float
    collisions: int                 # penalised sample instants
    final_state: tuple[float, ...]  # x, y, theta, vx, vy, omega at t_end
    position_error: float           # max |q - q_d| at t_end (theta not wrapped, as in summary.json)
    velocity_error: float           # max |q'| at t_end
    min_clearance: float            # exact, over checked links (inf without obstacles)
    collision_free: bool | None     # None if the simulation failed
    meets_targets: bool
    deviation: float                # max |final state - nominal final state|
    max_deviation: float            # max over the trajectory rows of |state - nominal state|
    diverges_at: float | None       # first time the trajectory is more than the tolerance off nominal
    error: str | None = None        # the failure, if the simulation failed

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class ConvergenceReport:
    """The variants' outcomes and the verdict; ``to_json()`` is what summary.json stores."""

    tolerance: float
    target: float
    converged: bool
    reasons: tuple[str, ...]        # why not converged (empty when converged)
    step_spread: float              # max |final(h/5) - final(h/10)| over the step variants
    variants: tuple[VariantResult, ...]

    @property
    def nominal(self) -> VariantResult:
        return self.variants[0]

    @property
    def meets_targets(self) -> bool:
        """Every variant meets the targets."""
        return all(v.meets_targets for v in self.variants)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: tolerance, target, converged, meets_targets, reasons, step_spread, variants."""
        from .results import json_safe

        variants = []
        for v in self.variants:
            d = dataclasses.asdict(v)
            fitness = {k: d.pop(k) for k in ("total", "tracking", "penalty")}
            head = {k: d.pop(k) for k in ("name", "description", "integrator_step")}
            d["final_state"] = dict(zip(("x", "y", "theta", "vx", "vy", "omega"), v.final_state))
            variants.append({**head, "fitness": fitness, **d})
        out: dict[str, Any] = json_safe({
            "tolerance": self.tolerance, "target": self.target, "converged": self.converged,
            "meets_targets": self.meets_targets, "reasons": list(self.reasons),
            "step_spread": self.step_spread, "variants": variants,
        })
        return out


def _signed(values: Sequence[float], signs: Sequence[float], eps: float, relative: bool) -> tuple[float, ...]:
    return tuple(float(v) * (1.0 + s * eps) if relative else float(v) + s * eps
                 for v, s in zip(values, signs))


def variants(scenario: Scenario, step_divisors: Sequence[int] = STEP_DIVISORS,
             state_eps: float = STATE_EPS, param_rel: float = PARAM_REL) -> list[tuple[str, str, Scenario]]:
    """(name, description, scenario) of every variant, nominal first (see the module docstring)."""
    h = scenario.timing.integrator_step
    out = [("nominal", f"as found (step {h:g} s)", scenario)]
    for d in step_divisors:
        timing = dataclasses.replace(scenario.timing, integrator_step=h / d)
        out.append((f"h/{d}", f"integrator step {h:g}/{d} s", scenario.with_overrides(timing=timing)))
    start = (*scenario.q0, *scenario.qd0)
    for sign, tag in ((1.0, "+"), (-1.0, "-")):
        signs = [sign * s for s in SIGNS[:6]]
        z = _signed(start, signs, state_eps, relative=False)
        out.append((f"start{tag}", f"start state {tag}{state_eps:g} in signs {_pattern(signs)}",
                    scenario.with_overrides(q0=z[:3], qd0=z[3:])))
    robot = [getattr(scenario.robot, n) for n in ROBOT_PARAMS]
    for sign, tag in ((1.0, "+"), (-1.0, "-")):
        signs = [sign * s for s in SIGNS]
        p = dict(zip(ROBOT_PARAMS, _signed(robot, signs, param_rel, relative=True)))
        out.append((f"params{tag}", f"robot parameters x(1 {tag} {param_rel:g}) in signs {_pattern(signs)}",
                    scenario.with_overrides(robot=dataclasses.replace(scenario.robot, **p))))
    return out


def _pattern(signs: Sequence[float]) -> str:
    return "(" + " ".join("+" if s > 0 else "-" for s in signs) + ")"


def _simulate(scenario: Scenario, genes: Genes, policy: Any = None) -> tuple[Evaluation, Trajectory | None, str | None]:
    """(evaluation, trajectory or None, error or None) of one variant (under ``policy`` if given)."""
    from .evaluation import Evaluator
    from .fmus import FMUError

    with Evaluator(scenario, policy=policy) as ev:
        evaluation = ev.evaluate(genes)
        if not evaluation.ok:
            return evaluation, None, evaluation.error
        try:
            trajectory = ev.simulate(genes)
        except FMUError as exc:
            return evaluation, None, str(exc)
    return evaluation, trajectory, None


def _given(evaluation: Any, trajectory: Any) -> tuple[Any, Any, str | None]:
    """``_simulate``'s result from an evaluation and trajectory the caller already has."""
    return evaluation, trajectory if evaluation.ok else None, evaluation.error


def _variant_result(name: str, description: str, sc: Scenario, ev: Any, tr: Any, error: str | None,
                    base: tuple[np.ndarray, Any], goal: np.ndarray, tolerance: float) -> VariantResult:
    """One variant's outcome, compared with the nominal ``base`` (final state, trajectory)."""
    from .geometry import clearance

    nominal_final, nominal_traj = base
    final = np.array(ev.final_state, dtype=float) if error is None else np.full(6, math.nan)
    if tr is not None:
        clr = clearance(tr.time, tr.states, sc)
        min_clr, free = float(clr.min_clearance), bool(clr.collision_free)
    else:
        min_clr, free = math.nan, None
    pos = float(np.max(np.abs(final[:3] - goal[:3])))
    vel = float(np.max(np.abs(final[3:])))
    max_dev, diverges_at = math.nan, None
    if tr is not None and nominal_traj is not None and tr.states.shape == nominal_traj.states.shape:
        row_dev = np.max(np.abs(tr.states - nominal_traj.states), axis=1)
        max_dev = float(np.max(row_dev))
        off = np.flatnonzero(~(row_dev <= tolerance))
        diverges_at = float(tr.time[off[0]]) if off.size else None
    return VariantResult(
        name=name, description=description, integrator_step=sc.timing.integrator_step,
        total=ev.total, tracking=ev.tracking, penalty=ev.penalty, collisions=ev.collisions,
        final_state=tuple(float(v) for v in final), position_error=pos, velocity_error=vel,
        min_clearance=min_clr, collision_free=free,
        meets_targets=bool(free) and pos <= TARGET and vel <= TARGET,
        deviation=_max_abs(final - nominal_final), max_deviation=max_dev, diverges_at=diverges_at, error=error)


def check_convergence(scenario: Scenario, genes: Genes, tolerance: float = TOLERANCE,
                      step_divisors: Sequence[int] = STEP_DIVISORS, state_eps: float = STATE_EPS,
                      param_rel: float = PARAM_REL, nominal: tuple[Any, Any] | None = None,
                      policy: Any = None) -> ConvergenceReport:
    """Re-simulate ``genes`` in every variant of ``scenario`` and judge whether the outcome converged;
    ``nominal``: the (evaluation, trajectory) of the scenario as it is, if the caller has them already;
    ``policy``: the switching policy (``policy.Policy``) that chooses the laws instead of ``genes``."""
    g = np.asarray(genes).astype(np.int64).reshape(-1)
    goal = np.array([*scenario.goal_q, *scenario.goal_qd], dtype=float)
    results: list[VariantResult] = []
    base: tuple[np.ndarray, Any] | None = None   # the nominal final state and trajectory
    for k, (name, description, sc) in enumerate(variants(scenario, step_divisors, state_eps, param_rel)):
        ev, tr, error = _given(*nominal) if k == 0 and nominal is not None else _simulate(sc, g, policy)
        if base is None:
            base = (np.array(ev.final_state, dtype=float), tr)
        results.append(_variant_result(name, description, sc, ev, tr, error, base, goal, tolerance))
        del tr   # one variant's trajectory at a time besides the nominal one: a long run's are large

    reasons = []
    for v in results:
        if not v.ok:
            reasons.append(f"{v.name}: the simulation failed ({v.error})")
        elif not v.deviation <= tolerance:
            reasons.append(f"{v.name}: final state {v.deviation:.3g} from nominal (tolerance {tolerance:g})")
    steps = [v for v in results if v.name.startswith("h/")]
    spread = _spread([v.final_state for v in steps])
    if not spread <= tolerance:
        reasons.append(f"step variants: final states {spread:.3g} apart (tolerance {tolerance:g})")
    free_flags = {v.collision_free for v in results}
    if len(free_flags) > 1:
        reasons.append("collision-free in " + ", ".join(v.name for v in results if v.collision_free)
                       + " but not in " + ", ".join(v.name for v in results if not v.collision_free))
    return ConvergenceReport(tolerance=tolerance, target=TARGET, converged=not reasons,
                             reasons=tuple(reasons), step_spread=spread, variants=tuple(results))


class FinalStateCheck:
    """The check's final-state test alone, on Evaluators kept open (about 20 evaluations' worth
    a sequence, no trajectory): ``passes(genes)`` when every variant evaluates, every final state
    is within ``tolerance`` of nominal's, the step variants within it of each other, and every
    variant has nominal's penalised samples.  The screen before the full check; close() it."""

    def __init__(self, scenario: Scenario, tolerance: float = TOLERANCE) -> None:
        from .evaluation import Evaluator

        self.tolerance = tolerance
        self._evaluators = [(name, Evaluator(sc.without_robustness()))
                            for name, _, sc in variants(scenario)]

    def passes(self, genes: Genes) -> bool:
        finals, steps, collisions = [], [], set()
        for name, ev in self._evaluators:
            e = ev.evaluate(genes)
            if not e.ok:
                return False
            finals.append(np.asarray(e.final_state, dtype=float))
            collisions.add(e.collisions)
            if name.startswith("h/"):
                steps.append(finals[-1])
        spread = _spread(steps)
        return (len(collisions) == 1 and spread <= self.tolerance
                and all(_max_abs(f - finals[0]) <= self.tolerance for f in finals))

    def close(self) -> None:
        for _, ev in self._evaluators:
            ev.close()

    def __enter__(self) -> "FinalStateCheck":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _spread(finals: Sequence[npt.ArrayLike]) -> float:
    """The largest max-norm distance between any two of the final states (0 for fewer than two)."""
    return max((_max_abs(np.subtract(a, b)) for i, a in enumerate(finals) for b in finals[i + 1:]), default=0.0)


def _max_abs(values: npt.ArrayLike) -> float:
    a = np.abs(np.asarray(values, dtype=float))
    return math.nan if np.isnan(a).any() else float(np.max(a, initial=0.0))


def format_report(report: ConvergenceReport) -> str:
    """The report as a table (variant, step, eq. 30, final errors, clearance, collision-free) and verdict."""
    head = (f"{'variant':<9} {'step':>8} {'eq. 30':>14} {'max|q-q_d|':>11} {'max|q`|':>10} "
            f"{'vs nominal':>10} {'clearance':>10} {'coll.-free':>10} {'targets':>7}")
    lines = [head]
    for v in report.variants:
        lines.append(
            f"{v.name:<9} {v.integrator_step:>8.3g} {v.total:>14.8g} {v.position_error:>11.3g} "
            f"{v.velocity_error:>10.3g} {v.deviation:>10.2g} {v.min_clearance:>10.4g} "
            f"{'-' if v.collision_free is None else ('yes' if v.collision_free else 'NO'):>10} "
            f"{'yes' if v.meets_targets else 'no':>7}"
            + (f"  failed: {v.error}" if v.error else ""))
    if report.converged:
        lines.append(f"converged: every variant's final state within {report.tolerance:g} of nominal "
                     f"(step variants {report.step_spread:.2g} apart), same collision status; "
                     f"meets the {report.target:g} targets in every variant: "
                     f"{'yes' if report.meets_targets else 'no'}")
    else:
        lines.append(f"NOT converged (tolerance {report.tolerance:g}):")
        lines.extend(f"  {r}" for r in report.reasons)
    return "\n".join(lines)
