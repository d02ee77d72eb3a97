"""The online switching policy (paper, Section VI; issue #16): a fuzzy rule base that PPRSCTM.fmu
evaluates at every sample instant (``policy_*`` parameters).  ``spec.py`` reads and writes
``policy.toml`` and gives the FMU's parameters; training and the commands come next."""

from .spec import INPUTS, MAX_RULES, Policy, PolicyError, Rule, load_policy, parse_policy

__all__ = ["INPUTS", "MAX_RULES", "Policy", "PolicyError", "Rule", "load_policy", "parse_policy"]
