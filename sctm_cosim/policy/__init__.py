"""The online switching policy (paper, Section VI; issue #16): a fuzzy rule base that PPRSCTM.fmu
evaluates at every sample instant (``policy_*`` parameters).  ``spec.py`` reads and writes
``policy.toml``; ``training.py`` evolves one with CMA-ES on the native driver; ``assess.py``
measures it on held-out start poses through the FMU."""

from .spec import INPUTS, MAX_RULES, Policy, PolicyError, Rule, load_policy, parse_policy
from .use import usable_with

__all__ = ["INPUTS", "MAX_RULES", "Policy", "PolicyError", "Rule", "load_policy", "parse_policy", "usable_with"]
