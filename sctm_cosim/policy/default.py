"""The rule base training starts from when no ``--init`` policy is given: law 1 (x, y) near
theta's goal, law 3 (x, theta) where theta's error is large and cos(theta) is not small, law 2
(y, theta) near theta = +-pi/2, where law 3 is singular; all inputs used, so training decides
which matter."""

from __future__ import annotations

import math

from .spec import INPUTS, Policy, Rule

_RULES = (   # law, centre, width (e_x, e_y, e_theta, e_vx, e_vy, e_omega)
    (1, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 0.2, 1.0, 1.0, 2.0)),
    (1, (0.3, 0.3, 0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 0.2, 1.0, 1.0, 2.0)),
    (3, (0.0, 0.0, 0.5, 0.0, 0.0, 0.0), (0.3, 0.3, 0.4, 1.0, 1.0, 2.0)),
    (3, (0.0, 0.0, -0.5, 0.0, 0.0, 0.0), (0.3, 0.3, 0.4, 1.0, 1.0, 2.0)),
    (3, (0.0, 0.0, 2.8, 0.0, 0.0, 0.0), (0.3, 0.3, 0.4, 1.0, 1.0, 2.0)),
    (3, (0.0, 0.0, -2.8, 0.0, 0.0, 0.0), (0.3, 0.3, 0.4, 1.0, 1.0, 2.0)),
    (2, (0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0), (1.0, 1.0, 0.6, 1.0, 1.0, 2.0)),
    (2, (0.0, 0.0, -math.pi / 2, 0.0, 0.0, 0.0), (1.0, 1.0, 0.6, 1.0, 1.0, 2.0)),
)


def default_policy() -> Policy:
    """The untrained starting rule base (winner takes all, no hysteresis, no dwell)."""
    return Policy(tuple(Rule(law, c, w) for law, c, w in _RULES), INPUTS, "winner", 0.0, 0.0)
