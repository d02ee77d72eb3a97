"""A policy as the real vector the training evolves: per rule, the centres of the used inputs
and the logarithms of their widths, each in units of the input's scale, so one step size suits
every gene.  The laws, the inputs and the inference stay those of the initial policy."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .spec import INPUTS, Policy, Rule

SCALES = (0.5, 0.5, math.pi, 0.5, 0.5, 2.0)
"""Typical size of each error input (e_x, e_y [m], e_theta [rad], e_vx, e_vy [m/s], e_omega
[rad/s]): a gene of 1 moves a centre by this much."""
UNUSED_WIDTH = 1.0e3
"""The width written for an input a policy does not use (the FMU ignores it)."""


@dataclass(frozen=True)
class Encoding:
    """The genes of ``template``'s rule base: its laws and inputs fixed, its shapes free."""

    template: Policy

    @property
    def used(self) -> tuple[int, ...]:
        return tuple(i for i, name in enumerate(INPUTS) if name in self.template.inputs)

    @property
    def size(self) -> int:
        return 2 * len(self.used) * len(self.template.rules)

    def encode(self, policy: Policy | None = None) -> npt.NDArray[np.float64]:
        """The gene vector of ``policy`` (default: the template)."""
        p = policy or self.template
        genes: list[float] = []
        for rule in p.rules:
            genes += [rule.centre[i] / SCALES[i] for i in self.used]
            genes += [math.log(rule.width[i] / SCALES[i]) for i in self.used]
        return np.array(genes, dtype=float)

    def decode(self, genes: npt.ArrayLike) -> Policy:
        """The policy of a gene vector (widths clipped to [1e-6, 1e6] scales, so always valid)."""
        g = np.asarray(genes, dtype=float)
        if g.shape != (self.size,) or not np.all(np.isfinite(g)):
            raise ValueError(f"a policy's genes are {self.size} finite numbers, got shape {g.shape}")
        used, k, rules = self.used, len(self.used), []
        for r, rule in enumerate(self.template.rules):
            chunk = g[2 * k * r: 2 * k * (r + 1)]
            centre, width = [0.0] * len(INPUTS), [UNUSED_WIDTH] * len(INPUTS)
            for j, i in enumerate(used):
                centre[i] = float(chunk[j] * SCALES[i])
                width[i] = float(math.exp(min(max(chunk[k + j], -13.8), 13.8)) * SCALES[i])
            rules.append(Rule(rule.law, tuple(centre), tuple(width)))
        return dataclasses.replace(self.template, rules=tuple(rules), trained={})
