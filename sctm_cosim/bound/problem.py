"""The relaxed switching problem (partial outer convexification) as a CasADi NLP, and IPOPT on it.

Each gene interval g holds a convex combination alpha_g of the three laws (alpha_g >= 0, sum 1):
the force is sum_i alpha_g,i F_i(z), each F_i limited as in the FMU. Direct multiple shooting on
the gene grid: the state at every gene boundary is a variable, one CasADi function integrates a
gene (RK4 on the FMU's grid, ``grid.py``) and adds eq. (30)'s weighted squared errors at its
sample instants; mapped over the genes, it gives the continuity constraints. Obstacles are
constraints at every sample instant: no obstacle centre inside a checked link's ellipse (eq. 28
plus the margin d), so P_Total = 0 and the objective is eq. (30)'s tracking part. Every
collision-free schedule is a feasible point (alpha one-hot), so the global optimum bounds eq. (30)
from below; IPOPT is a local solver, so what it returns is a local value.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..scenario import Scenario
from .grid import GeneGrid, extended_obstacles_message, gene_grid
from .laws import relaxed_rhs


@dataclass(frozen=True)
class Solution:
    """One IPOPT solve from one start."""

    start: str
    value: float                  # eq. (30) of the relaxed optimum found (tracking; P_Total = 0)
    status: str
    success: bool
    iterations: int
    seconds: float
    alpha: np.ndarray             # (genes, 3)
    states: np.ndarray            # (genes + 1, 6) at the gene boundaries
    max_violation: float          # of the continuity, simplex and obstacle constraints


def _rk4(f: ca.Function, z: Any, a: Any, h: Any) -> Any:
    k1 = f(z, a)
    k2 = f(z + h / 2 * k1, a)
    k3 = f(z + h / 2 * k2, a)
    k4 = f(z + h * k3, a)
    return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _clearances(s: Scenario, z: Any) -> list[Any]:
    """Eq. (29)'s f of every obstacle centre in every checked link's ellipse at state z: >= 0 is
    outside (the FMU's ellipse_value: the X carriage at (x, 0), the Y carriage at (x, y), both
    axis-aligned; the arm's ellipse at the bar's midpoint, along theta)."""
    out = []
    half = 0.5 * s.links[2].length
    for i, link in enumerate(s.links):
        if not link.checked:
            continue
        a, b = link.semi_axes(s.penalty.margin)
        if i < 2:
            xc, yc, sn, cs = z[0], (0 if i == 0 else z[1]), 0, 1
        else:
            sn, cs = ca.sin(z[2]), ca.cos(z[2])
            xc, yc = z[0] + half * cs, z[1] + half * sn
        for o in s.obstacles:   # discs only (extended_obstacles_message)
            dx, dy = o.centre[0] - xc, o.centre[1] - yc
            out.append(((dx * cs + dy * sn) / a) ** 2 + ((dy * cs - dx * sn) / b) ** 2 - 1)
    return out


def gene_function(s: Scenario, grid: GeneGrid, rhs: ca.Function) -> ca.Function:
    """gene(z, alpha, h[J], W[6 x J], on[J]) -> (z_end, cost, clearance[J * C]) over one gene."""
    J = grid.substeps
    z0, a = ca.SX.sym("z", 6), ca.SX.sym("alpha", 3)
    h, W, on = ca.SX.sym("h", J), ca.SX.sym("W", 6, J), ca.SX.sym("on", J)
    goal = ca.DM([*s.goal_q, *s.goal_qd])
    z, cost, clear = z0, ca.SX(0), []
    for j in range(J):
        z = _rk4(rhs, z, a, h[j])
        cost += ca.dot(W[:, j], (z - goal) ** 2)
        clear += [on[j] * c for c in _clearances(s, z)]
    return ca.Function("gene", [z0, a, h, W, on], [z, cost, ca.vertcat(*clear)])


@dataclass
class RelaxedProblem:
    """The NLP of scenario ``s`` on its gene grid, built once and solved from several starts."""

    scenario: Scenario
    plant: ca.Function
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        s = self.scenario
        refusal = extended_obstacles_message(s)
        if refusal is not None:
            raise ValueError(refusal)
        self.grid = gene_grid(s)
        self.rhs = relaxed_rhs(s, self.plant)
        self.gene = gene_function(s, self.grid, self.rhs)
        J = self.grid.substeps
        self.n_clear = int(self.gene.size1_out(2)) // J if J else 0   # clearances per sub-step
        self._build()

    def gene_args(self) -> tuple[ca.DM, ca.DM, ca.DM]:
        """The mapped gene function's grid arguments: column g (block g of W) is gene g's."""
        G, J = self.grid.genes, self.grid.substeps
        steps = ca.DM(self.grid.steps.T)                                 # J x G
        weights = ca.DM(self.grid.weights.reshape(G * J, 6).T)            # 6 x (J G)
        on = ca.DM(self.grid.sampled.T.astype(float))                     # J x G
        return steps, weights, on

    def _build(self) -> None:
        s, G = self.scenario, self.grid.genes
        Z, A = ca.MX.sym("Z", 6, G + 1), ca.MX.sym("A", 3, G)
        steps, weights, on = self.gene_args()
        mapped = self.gene.map(G, "thread", 2)
        z_end, cost, clear = mapped(Z[:, :G], A, steps, weights, on)
        z0 = ca.DM([*s.q0, *s.qd0])
        g = [ca.vec(Z[:, 0] - z0), ca.vec(Z[:, 1:] - z_end), ca.vec(ca.sum1(A) - 1), ca.vec(clear)]
        n_clear = int(clear.numel())
        # a clearance counts only at a sample instant (elsewhere it is 0 * f, left unbounded)
        flags = np.repeat(self.grid.sampled.astype(bool), self.n_clear, axis=1).ravel()
        self.lbg = np.concatenate([np.zeros(6 * (G + 1) + G), np.where(flags, 0.0, -np.inf)[:n_clear]])
        self.ubg = np.concatenate([np.zeros(6 * (G + 1) + G), np.full(n_clear, np.inf)])
        x = ca.vertcat(ca.vec(Z), ca.vec(A))
        self.n_z = 6 * (G + 1)
        self.lbx = np.concatenate([np.full(self.n_z, -np.inf), np.zeros(3 * G)])
        self.ubx = np.concatenate([np.full(self.n_z, np.inf), np.ones(3 * G)])
        opts: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 500,
                                "ipopt.tol": 1e-8}
        opts.update(self.options)
        self.solver = ca.nlpsol("relaxed", "ipopt", {"x": x, "f": ca.sum2(cost), "g": ca.vertcat(*g)}, opts)
        self.simulate = self.gene.mapaccum(G)
        self._sim_args = (steps, weights, on)

    def trajectory(self, alpha: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """(states at the gene boundaries, eq. (30) tracking, min clearance) under ``alpha``."""
        z0 = ca.DM([*self.scenario.q0, *self.scenario.qd0])
        z_end, cost, clear = self.simulate(z0, ca.DM(alpha.T), *self._sim_args)
        states = np.column_stack([np.asarray(z0), np.asarray(z_end)]).T
        c = np.asarray(clear).reshape(-1, order="F")
        return states, float(np.sum(np.asarray(cost))), c

    def solve(self, alpha0: np.ndarray, name: str) -> Solution:
        """IPOPT from the trajectory of ``alpha0`` (genes x 3), shooting states consistent."""
        states, _, _ = self.trajectory(alpha0)
        x0 = np.concatenate([states.ravel(), alpha0.ravel()])
        t = time.perf_counter()
        r = self.solver(x0=x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        seconds = time.perf_counter() - t
        stats = self.solver.stats()
        x = np.asarray(r["x"]).ravel()
        g = np.asarray(r["g"]).ravel()
        viol = float(np.max(np.concatenate([self.lbg - g, g - self.ubg, [0.0]])))
        G = self.grid.genes
        # IPOPT meets sum(alpha) = 1 to its tolerance (1e-8): the weights are put on the simplex exactly
        alpha = np.clip(x[self.n_z:].reshape(G, 3), 0.0, 1.0)
        alpha /= alpha.sum(axis=1, keepdims=True)
        return Solution(name, float(r["f"]), str(stats.get("return_status")), bool(stats.get("success")),
                        int(stats.get("iter_count", -1)), seconds, alpha, x[:self.n_z].reshape(G + 1, 6), viol)
