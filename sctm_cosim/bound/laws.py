"""The three partly stable laws of eq. (4)-(7) as CasADi expressions, built on the Modelica plant.

The plant's accelerations are affine in the forces, q'' = a0(z) + B(z) F, so eq. (6) needs only
the compiled plant function: for the controlled coordinates c, Mc = B[c, :] and N h = -a0[c], and
F = Mc^-1 (s*'' - a0[c]) (or damped least squares, as the scenario says), then limited like the
FMU (clip, or F / sqrt(1 + (F / f_max)^2)). Nothing here is transcribed from the C laws.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from ..scenario import Scenario

LAW_COORDS = {1: (0, 1), 2: (1, 2), 3: (0, 2)}
"""The coordinates (of x, y, theta) each law servoes, as in the paper's Fig. 2."""
LAWS = (1, 2, 3)


def robot_parameters(s: Scenario) -> list[float]:
    """The plant function's parameter vector, in its order (``modelica.PARAMETER_NAMES``)."""
    from ..modelica import PARAMETER_NAMES

    return [float(getattr(s.robot, name)) for name in PARAMETER_NAMES]


def _solve2(A: Any, b: Any) -> Any:
    """A^-1 b for a 2 x 2 A (Cramer's rule) and its determinant."""
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    x = ca.vertcat(A[1, 1] * b[0] - A[0, 1] * b[1], A[0, 0] * b[1] - A[1, 0] * b[0]) / det
    return x, det


def _dls(Mc: Any, rhs: Any, lam: Any) -> Any:
    """Damped least squares, F = Mc^T (Mc Mc^T + lam^2 I)^-1 rhs: finite at a singular Mc."""
    y, _ = _solve2(Mc @ Mc.T + lam**2 * ca.DM.eye(2), rhs)
    return Mc.T @ y


def _sigma_min2(Mc: Any) -> Any:
    """The square of Mc's smaller singular value, 2 det^2 / (T + sqrt(T^2 - 4 det^2))."""
    T = ca.sumsqr(Mc)
    D = Mc[0, 0] * Mc[1, 1] - Mc[0, 1] * Mc[1, 0]
    return 2 * D**2 / (T + ca.sqrt(ca.fmax(T**2 - 4 * D**2, 0)))


def law_force(s: Scenario, law: int, z: Any, a0: Any, B: Any) -> Any:
    """The limited force (2 x 1) of ``law`` at state z, from the plant's a0 and B at z."""
    c = s.controller
    idx = list(LAW_COORDS[law])
    goal = [*s.goal_q, *s.goal_qd]
    sdd = ca.vertcat(*[c.Kv[i] * (goal[3 + i] - z[3 + i]) + c.Kp[i] * (goal[i] - z[i]) for i in idx])
    Mc = ca.vertcat(B[idx[0], :], B[idx[1], :])
    rhs = sdd - ca.vertcat(a0[idx[0]], a0[idx[1]])
    lam = c.dls_lambda[law - 1]
    if lam > 0:
        if c.dls_sigma > 0:
            lam = lam * ca.exp(-0.5 * _sigma_min2(Mc) / c.dls_sigma**2)
        F = _dls(Mc, rhs, lam)
    else:
        exact, det = _solve2(Mc, rhs)
        F = ca.if_else(ca.fabs(det) >= c.det_min, exact, _dls(Mc, rhs, c.det_min**0.5))
    if c.smooth_limit:
        return F / ca.sqrt(1 + (F / c.f_max) ** 2)
    return ca.fmin(ca.fmax(F, -c.f_max), c.f_max)


def _affine(dz: Any, u: Any) -> tuple[Any, Any]:
    """q'' = a0 + B u of the plant's derivative dz(u): a0 and B, free of u."""
    zero = ca.DM.zeros(2)
    return ca.substitute(dz[3:6], u, zero), ca.substitute(ca.jacobian(dz[3:6], u), u, zero)


def relaxed_rhs(s: Scenario, plant: ca.Function) -> ca.Function:
    """rhs(z[6], alpha[3]) -> z'[6] of the closed loop under the convex combination
    sum_i alpha_i F_i(z) of the three laws' forces (each limited as in the FMU)."""
    z, alpha = ca.SX.sym("z", 6), ca.SX.sym("alpha", 3)
    u = ca.SX.sym("u", 2)
    p = ca.DM(robot_parameters(s))
    dz = plant(z, u, p)
    a0, B = _affine(dz, u)
    forces = [law_force(s, law, z, a0, B) for law in LAWS]
    F = sum((alpha[i] * forces[i] for i in range(3)), ca.SX.zeros(2))
    return ca.Function("relaxed_rhs", [z, alpha], [plant(z, F, p)], ["z", "alpha"], ["dz"])


def law_forces(s: Scenario, plant: ca.Function) -> ca.Function:
    """forces(z[6]) -> F[2 x 3], each law's limited force at z (for tests and figures)."""
    z, u = ca.SX.sym("z", 6), ca.SX.sym("u", 2)
    dz = plant(z, u, ca.DM(robot_parameters(s)))
    a0, B = _affine(dz, u)
    return ca.Function("law_forces", [z], [ca.horzcat(*[law_force(s, k, z, a0, B) for k in LAWS])])
