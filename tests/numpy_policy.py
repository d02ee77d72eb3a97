"""The fuzzy switching policy written again from its definition (sctm_cosim/policy/spec.py's
docstring), in numpy, to check the C rule evaluation against."""

from __future__ import annotations

import numpy as np


def choose(policy, z, goal, current: int, held: float) -> int:
    """The law the policy takes at state z, law ``current`` having held ``held`` s."""
    from sctm_cosim.policy.spec import INPUTS

    e = np.asarray(z, dtype=float) - np.asarray(goal, dtype=float)
    e[2] = np.mod(e[2] + np.pi, 2 * np.pi) - np.pi
    used = np.array([name in policy.inputs for name in INPUTS])
    scores = np.zeros(4)
    for rule in policy.rules:
        u = (e - np.array(rule.centre)) / np.array(rule.width)
        mu = np.exp(-0.5 * np.sum(u[used] ** 2))
        scores[rule.law] = scores[rule.law] + mu if policy.inference == "vote" else max(scores[rule.law], mu)
    best = int(np.argmax(scores[1:]) + 1)
    if scores[best] <= 0.0:
        return current if current else 1
    if current not in (1, 2, 3):
        return best
    if best == current or held < policy.dwell - 1e-9:   # the FMU's time tolerance, PPR_TIME_EPS
        return current
    return best if scores[best] > (1.0 + policy.hysteresis) * scores[current] else current
