"""Whether a policy can run in a scenario: PPRSCTM evaluates it at sample instants; a robot other
than the one it was trained on is allowed (robustness studies) but said.  The scenario's
robustness measures (the twin, the guards) rank the GA's schedules: a policy runs without them
(``Evaluator(policy=...)``, ``export_start_values``)."""

from __future__ import annotations

import dataclasses
import logging

from ..scenario import Scenario
from .spec import Policy, PolicyError

log = logging.getLogger(__name__)


def usable_with(policy: Policy, scenario: Scenario) -> None:
    """Raise PolicyError if PPRSCTM cannot run ``policy`` in ``scenario``; log a robot mismatch."""
    if not scenario.timing.sample_period > 0:
        raise PolicyError(f"{scenario.source}: time.sample_period = 0: a policy decides at sample instants; "
                          "give the scenario a sample period (the paper's is 0.01 s)")
    robot = policy.trained.get("robot")
    if isinstance(robot, dict) and robot != dataclasses.asdict(scenario.robot):
        log.warning("%s: the policy was trained on another robot (%s); it runs as it is, not retrained",
                    scenario.source, ", ".join(f"{k} = {v}" for k, v in robot.items()))
