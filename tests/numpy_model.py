"""An independent numpy model of the PPR robot and its three partly stable laws.

Written from the paper (eq. 1, 2, 5, 6, 7) and NOTES.md (M(q) and h(q, q')),
not from the C sources, so that the FMUs can be checked against it:

* ``mass_matrix`` / ``bias``: M(q) and h(q, q') of NOTES.md;
* ``qdd``: eq. (2), q'' = M^-1 (F - h) with F = (fx, fy, 0);
* ``law_force``: eq. (6), F = Mc^-1 (s*'' + N h), N = rows s of M^-1,
  Mc = the actuated columns (x, y) of N, with the PD servo of eq. (7);
  the FMU's documented actuator limit ``f_max`` (each force clipped) is
  applied, and where |det(Mc)| < ``det_min`` the documented damped least
  squares F = Mc^T (Mc Mc^T + det_min I)^-1 (s*'' + N h) (m_u = 2);
* ``rk4``: the classical fourth-order Runge-Kutta step.

Laws are numbered as in the paper: 1 = (x, y), 2 = (y, theta), 3 = (x, theta).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Table 1 of the paper.
TABLE1 = dict(m_x=0.5, m_y=0.8, m=0.5, l_g=0.2, I=6.7e-3, d_x=0.001, d_y=0.001, d_theta=0.01)

# Controlled coordinates of each law (indices into q = (x, y, theta)).
LAW_COORDS = {1: (0, 1), 2: (1, 2), 3: (0, 2)}


@dataclass
class Robot:
    m_x: float = TABLE1["m_x"]
    m_y: float = TABLE1["m_y"]
    m: float = TABLE1["m"]
    l_g: float = TABLE1["l_g"]
    I: float = TABLE1["I"]
    d_x: float = TABLE1["d_x"]
    d_y: float = TABLE1["d_y"]
    d_theta: float = TABLE1["d_theta"]

    def as_dict(self) -> dict[str, float]:
        return dict(m_x=self.m_x, m_y=self.m_y, m=self.m, l_g=self.l_g, I=self.I,
                    d_x=self.d_x, d_y=self.d_y, d_theta=self.d_theta)


@dataclass
class Servo:
    """PD gains of eq. (7) per coordinate, the goal x_d, and the force limit."""

    Kp: tuple[float, float, float] = (8.0, 8.0, 15.0)
    Kv: tuple[float, float, float] = (4.0, 4.0, 1.0)
    goal: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    f_max: float = 50.0
    det_min: float = 0.0   # 0: the singularity guard never acts
    dls_lambda: float | tuple[float, float, float] = 0.0   # > 0: damped least squares at every state
    # (one value for every law, or one per law)
    dls_sigma: float = 0.0   # > 0: lambda exp(-s^2 / (2 dls_sigma^2)), s Mc's smaller singular value
    smooth_limit: bool = False   # F / sqrt(1 + (F / f_max)^2) instead of the clip

    def fmu_values(self) -> dict[str, float | bool]:
        """These settings as PPRSCTM start values (det_min 0 left out: the FMU's default 1e-9)."""
        lam = self.dls_lambda if isinstance(self.dls_lambda, tuple) else (self.dls_lambda,) * 3
        return {**{f"Kp[{i + 1}]": self.Kp[i] for i in range(3)}, **{f"Kv[{i + 1}]": self.Kv[i] for i in range(3)},
                **{f"dls_lambda[{i + 1}]": lam[i] for i in range(3)}, "f_max": self.f_max,
                "dls_sigma": self.dls_sigma, "smooth_limit": self.smooth_limit,
                **dict(zip(("x_d", "y_d", "theta_d", "vx_d", "vy_d", "omega_d"), self.goal)),
                **({"det_min": self.det_min} if self.det_min > 0 else {})}


def mass_matrix(r: Robot, theta: float) -> np.ndarray:
    a = r.m * r.l_g
    s, c = np.sin(theta), np.cos(theta)
    return np.array([
        [r.m_x + r.m_y + r.m, 0.0, -a * s],
        [0.0, r.m_y + r.m, a * c],
        [-a * s, a * c, r.m * r.l_g**2 + r.I],
    ])


def bias(r: Robot, z: np.ndarray) -> np.ndarray:
    """h(q, q'): centrifugal terms of the arm plus viscous damping."""
    _, _, th, vx, vy, w = z
    a = r.m * r.l_g
    return np.array([
        -a * np.cos(th) * w * w + r.d_x * vx,
        -a * np.sin(th) * w * w + r.d_y * vy,
        r.d_theta * w,
    ])


def kinetic_energy(r: Robot, z: np.ndarray) -> float:
    v = np.asarray(z[3:])
    return 0.5 * float(v @ mass_matrix(r, z[2]) @ v)


def momentum(r: Robot, z: np.ndarray) -> np.ndarray:
    """Linear momentum (p_x, p_y): the first two rows of M q'."""
    return (mass_matrix(r, z[2]) @ np.asarray(z[3:]))[:2]


def momentum_closed_form(r: Robot, z: np.ndarray) -> np.ndarray:
    _, _, th, vx, vy, w = z
    a = r.m * r.l_g
    return np.array([(r.m_x + r.m_y + r.m) * vx - a * np.sin(th) * w,
                     (r.m_y + r.m) * vy + a * np.cos(th) * w])


def qdd(r: Robot, z: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Eq. (2) with F = (fx, fy, 0)."""
    F = np.array([f[0], f[1], 0.0])
    return np.linalg.solve(mass_matrix(r, z[2]), F - bias(r, z))


def law_matrices(r: Robot, z: np.ndarray, law: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, Mc) of eq. (5) for the given law."""
    Minv = np.linalg.inv(mass_matrix(r, z[2]))
    N = Minv[list(LAW_COORDS[law]), :]
    return N, N[:, :2]


def law_force(r: Robot, s: Servo, z: np.ndarray, law: int) -> np.ndarray:
    """Eq. (6)-(7) with a set-point goal (s''_d = 0); 0 for law 0."""
    if law == 0:
        return np.zeros(2)
    idx = list(LAW_COORDS[law])
    q, v = np.asarray(z[:3]), np.asarray(z[3:])
    goal = np.asarray(s.goal, dtype=float)
    Kp, Kv = np.asarray(s.Kp)[idx], np.asarray(s.Kv)[idx]
    sdd_star = Kv * (goal[3:][idx] - v[idx]) + Kp * (goal[:3][idx] - q[idx])
    N, Mc = law_matrices(r, z, law)
    rhs = sdd_star + N @ bias(r, z)
    lam = s.dls_lambda[law - 1] if isinstance(s.dls_lambda, tuple) else s.dls_lambda
    if lam > 0:
        if s.dls_sigma > 0:
            lam *= np.exp(-0.5 * np.linalg.svd(Mc, compute_uv=False).min() ** 2 / s.dls_sigma**2)
        F = Mc.T @ np.linalg.solve(Mc @ Mc.T + lam**2 * np.eye(2), rhs)
    elif abs(np.linalg.det(Mc)) >= s.det_min:
        F = np.linalg.solve(Mc, rhs)
    else:
        F = Mc.T @ np.linalg.solve(Mc @ Mc.T + s.det_min * np.eye(2), rhs)
    if s.smooth_limit:
        return F / np.sqrt(1.0 + (F / s.f_max) ** 2)
    return np.clip(F, -s.f_max, s.f_max)


def plant_rhs(r: Robot, f: np.ndarray):
    def rhs(z):
        return np.concatenate([z[3:], qdd(r, z, f)])
    return rhs


def closed_loop_rhs(r: Robot, s: Servo, law: int):
    def rhs(z):
        return np.concatenate([z[3:], qdd(r, z, law_force(r, s, z, law))])
    return rhs


def rk4(rhs, z: np.ndarray, h: float) -> np.ndarray:
    k1 = rhs(z)
    k2 = rhs(z + h / 2 * k1)
    k3 = rhs(z + h / 2 * k2)
    k4 = rhs(z + h * k3)
    return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def integrate(rhs, z0, t0: float, t1: float, h_max: float) -> np.ndarray:
    """RK4 from t0 to t1 with equal steps of at most h_max."""
    n = max(1, int(np.ceil((t1 - t0) / h_max - 1e-9)))
    h = (t1 - t0) / n
    z = np.asarray(z0, dtype=float)
    for _ in range(n):
        z = rk4(rhs, z, h)
    return z
