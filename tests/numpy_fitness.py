"""Reference fitness of eq. (30)-(32) in numpy, independent of the FMU evaluator.

fitness = sum_k ||x_d - x(k)||^2_W(k) + zeta * sum_k P_Total(k), k = 1..N, t_k = k * sample_period.
P_Total(k) counts the (obstacle, checked link) pairs whose obstacle centre lies strictly
inside the link's inflated ellipse, f_i(x_o, y_o) < 0 with f_i from eq. (29).  A rectangle or
polygon obstacle counts with its least f_i over the whole polygon (docs/OBSTACLES.md), computed
here on the printed conic: along each edge f_i is a quadratic in the edge parameter, minimised in
closed form; -1 (f_i at the ellipse's centre) when the polygon holds the centre.
Angles are not wrapped: the paper's error is the plain difference theta_d - theta.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sctm_cosim.geometry import link_ellipses
from sctm_cosim.obstacles import polygon_of
from sctm_cosim.scenario import Scenario


class EllipseCoefficients(NamedTuple):
    """A, B, C, D, E, F of eq. (29)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    F: np.ndarray



def ellipse_coefficients(xc, yc, theta, a, b) -> EllipseCoefficients:
    """Eq. (29) exactly as printed: the conic A x^2 + B xy + C y^2 + D x + E y + F of a rotated ellipse."""
    xc, yc, theta, a, b = (np.asarray(v, dtype=float) for v in (xc, yc, theta, a, b))
    c, s = np.cos(theta), np.sin(theta)
    a2, b2 = a * a, b * b
    A = c**2 / a2 + s**2 / b2
    B = 2 * c * s / a2 - 2 * c * s / b2
    C = c**2 / b2 + s**2 / a2
    D = -2 * (xc * c**2 + yc * s * c) / a2 - 2 * (xc * s**2 - yc * s * c) / b2
    E = -2 * (yc * s**2 + xc * s * c) / a2 - 2 * (yc * c**2 - xc * s * c) / b2
    F = ((xc**2 * c**2 + yc**2 * s**2 + 2 * xc * yc * s * c) / a2
         + (yc**2 * c**2 + xc**2 * s**2 - 2 * xc * yc * s * c) / b2 - 1)
    return EllipseCoefficients(A, B, C, D, E, F)


def ellipse_value(coeffs, x, y) -> np.ndarray:
    """f(x, y) = A x^2 + B x y + C y^2 + D x + E y + F; negative inside the ellipse (eq. 31)."""
    A, B, C, D, E, F = coeffs
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return A * x * x + B * x * y + C * y * y + D * x + E * y + F


def polygon_min_level(coeffs, xc, yc, vertices) -> np.ndarray:
    """The least f(x, y) over the convex polygon ``vertices`` ((n, 2), either orientation) for
    ellipses with conic ``coeffs`` and centres (xc, yc) (arrays over poses)."""
    A, B, C, D, E, F = coeffs
    v = np.asarray(vertices, dtype=float)
    best = np.full(np.shape(A), np.inf)
    sides = []
    for (px, py), (qx, qy) in zip(v, np.roll(v, -1, axis=0)):
        dx, dy = qx - px, qy - py
        q2 = A * dx * dx + B * dx * dy + C * dy * dy      # > 0: the conic is positive definite
        q1 = 2 * A * px * dx + B * (px * dy + py * dx) + 2 * C * py * dy + D * dx + E * dy
        t = np.clip(-q1 / (2 * q2), 0.0, 1.0)
        best = np.minimum(best, ellipse_value(coeffs, px + t * dx, py + t * dy))
        sides.append(dx * (np.asarray(yc) - py) - dy * (np.asarray(xc) - px))   # > 0: centre left of the edge
    sides = np.array(sides)
    holds_centre = np.all(sides >= 0, axis=0) | np.all(sides <= 0, axis=0)
    return np.where(holds_centre, -1.0, best)


def weight_matrix(scenario: Scenario) -> np.ndarray:
    """(N, 6) weights W(k) for k = 1..N: w before switch_sample, w_star from it on (eq. 32)."""
    n = scenario.timing.n_samples
    k = np.arange(1, n + 1)[:, None]
    return np.where(k < scenario.weights.switch_sample,
                    np.asarray(scenario.weights.w, dtype=float),
                    np.asarray(scenario.weights.w_star, dtype=float))


def _check_states(states: np.ndarray, scenario: Scenario) -> np.ndarray:
    """The states as an (N, 6) float array, or ValueError saying what shape was expected."""
    states = np.asarray(states, dtype=float)
    n = scenario.timing.n_samples
    if states.shape != (n, 6):
        raise ValueError(f"states_at_samples must have shape ({n}, 6) for samples k = 1..{n}, "
                         f"got {states.shape}")
    return states


def _levels(states_at_samples, scenario: Scenario):
    """f_i(x_o, y_o) of eq. (29) (a polygon's least f_i), an array over the samples, for each
    (checked link, obstacle)."""
    states = np.asarray(states_at_samples, dtype=float)
    if not scenario.obstacles:
        return
    ellipses = link_ellipses(states, scenario)
    for link in scenario.links:
        if link.checked:
            e = ellipses[link.name]
            coeffs = ellipse_coefficients(*e)
            for obstacle in scenario.obstacles:
                vertices = polygon_of(obstacle)
                if vertices is None:
                    yield ellipse_value(coeffs, obstacle.x, obstacle.y)
                else:
                    yield polygon_min_level(coeffs, e.xc, e.yc, vertices)


def penalty_counts(states_at_samples, scenario: Scenario) -> np.ndarray:
    """P_Total(k) for each sample: number of (obstacle, checked link) pairs with f_i(x_o, y_o) < 0."""
    counts = np.zeros(np.shape(states_at_samples)[:-1], dtype=np.int64)
    for level in _levels(states_at_samples, scenario):
        counts += level < 0
    return counts


def penalty_depths(states_at_samples, scenario: Scenario) -> np.ndarray:
    """Per sample: the sum over (obstacle, checked link) pairs with f_i(x_o, y_o) < 0 of -f_i, how
    deep the centre is (0 on the ellipse, 1 at its centre: f_i is normalised to -1 there)."""
    depths = np.zeros(np.shape(states_at_samples)[:-1])
    for level in _levels(states_at_samples, scenario):
        depths += np.maximum(0.0, -level)
    return depths


def reference_fitness(states_at_samples, scenario: Scenario) -> dict:
    """Eq. (30) for states at samples k = 1..N ((N, 6): x, y, theta, vx, vy, omega).

    Returns total, tracking, penalty (floats), collisions (samples with P_Total > 0) and depth
    (the sum of ``penalty_depths``).
    """
    states = _check_states(states_at_samples, scenario)
    desired = np.asarray(scenario.goal_q + scenario.goal_qd, dtype=float)
    tracking = float(np.sum(weight_matrix(scenario) * (desired - states) ** 2))
    counts = penalty_counts(states, scenario)
    penalty = float(scenario.penalty.zeta * counts.sum())
    return {
        "total": tracking + penalty,
        "tracking": tracking,
        "penalty": penalty,
        "collisions": int(np.count_nonzero(counts)),
        "depth": float(penalty_depths(states, scenario).sum()),
    }
