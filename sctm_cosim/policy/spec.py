"""Policy files (``policy.toml``): the fuzzy rule base that switches the partly stable laws
online (paper, Section VI), every parameter named, as PPRSCTM.fmu takes it.

Rule r fires with mu_r = exp(-1/2 sum_i ((e_i - centre_ri) / width_ri)^2) over the used error
inputs e = z - z_d (theta's error wrapped to [-pi, pi)) and proposes ``law``; a law's score is
its rules' largest mu ("winner") or their sum ("vote"), and the best law is taken when it beats
the law in force by 1 + ``hysteresis`` after that law has held ``dwell`` seconds."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

INPUTS = ("e_x", "e_y", "e_theta", "e_vx", "e_vy", "e_omega")
INFERENCES = ("winner", "vote")
MAX_RULES = 12
"""PPRSCTM's POLICY_MAX_RULES (fmu_src/model/policy.h)."""
FORMAT = 1


class PolicyError(ValueError):
    """A policy file that cannot be used; the message names the file, the field and the fix."""


@dataclass(frozen=True)
class Rule:
    """One rule: its Gaussian centres and widths per input (all six; unused ones are ignored) and law."""

    law: int
    centre: tuple[float, ...]
    width: tuple[float, ...]


@dataclass(frozen=True)
class Policy:
    """A rule base and its inference; ``trained``: where it came from (scenario, settings)."""

    rules: tuple[Rule, ...]
    inputs: tuple[str, ...] = INPUTS
    inference: str = "winner"
    hysteresis: float = 0.0
    dwell: float = 0.0
    trained: dict[str, Any] = field(default_factory=dict, compare=False)

    def fmu_parameters(self) -> dict[str, Any]:
        """PPRSCTM's policy parameters (name: value) that make the FMU run this policy."""
        out: dict[str, Any] = {"policy_rules": len(self.rules), "policy_inference": INFERENCES.index(self.inference),
                               "policy_hysteresis": self.hysteresis, "policy_dwell": self.dwell}
        for i, name in enumerate(INPUTS, start=1):
            out[f"policy_use[{i}]"] = name in self.inputs
        for r, rule in enumerate(self.rules, start=1):
            out[f"policy_law[{r}]"] = rule.law
            for i in range(len(INPUTS)):
                out[f"policy_centre[{r},{i + 1}]"] = rule.centre[i]
                out[f"policy_width[{r},{i + 1}]"] = rule.width[i]
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "inference": self.inference, "inputs": list(self.inputs),
                "hysteresis": self.hysteresis, "dwell": self.dwell,
                "rule": [{"law": r.law, "centre": list(r.centre), "width": list(r.width)} for r in self.rules],
                **({"trained": self.trained} if self.trained else {})}

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())


def _number(value: Any, where: str, fail: Any, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise fail(where, f"{value!r} must be a finite number")
    if positive and not value > 0:
        raise fail(where, f"{value!r} must be > 0 (a Gaussian's width)")
    return float(value)


def _rule(raw: Any, k: int, fail: Any) -> Rule:
    where = f"rule[{k}]"
    if not isinstance(raw, dict) or set(raw) - {"law", "centre", "width"}:
        raise fail(where, "must be a table with law, centre and width only")
    law = raw.get("law")
    if isinstance(law, bool) or law not in (1, 2, 3):
        raise fail(f"{where}.law", f"{law!r} is not a law: a rule proposes law 1, 2 or 3")
    vectors = []
    for key in ("centre", "width"):
        v = raw.get(key)
        if not isinstance(v, list) or len(v) != len(INPUTS):
            raise fail(f"{where}.{key}", f"must be {len(INPUTS)} numbers, one per input {', '.join(INPUTS)}")
        vectors.append(tuple(_number(x, f"{where}.{key}[{i}]", fail, key == "width") for i, x in enumerate(v)))
    return Rule(law, vectors[0], vectors[1])


def parse_policy(data: dict[str, Any], source: str = "<policy>") -> Policy:
    """A checked policy from its TOML dictionary (PolicyError naming the field otherwise)."""
    def fail(where: str, message: str) -> PolicyError:
        return PolicyError(f"{source}: {where}: {message}")

    known = {"format", "inference", "inputs", "hysteresis", "dwell", "rule", "trained"}
    for key in data:
        if key not in known:
            raise fail(key, f"unknown key (expected one of: {', '.join(sorted(known))})")
    if data.get("format") != FORMAT:
        raise fail("format", f"{data.get('format')!r} is not a policy file format this version reads ({FORMAT}); "
                             "is this a policy file (sctm-cosim train-policy writes them)?")
    inference = data.get("inference", "winner")
    if inference not in INFERENCES:
        raise fail("inference", f"{inference!r} must be one of {', '.join(INFERENCES)}")
    inputs = data.get("inputs", list(INPUTS))
    if not isinstance(inputs, list) or not inputs or any(i not in INPUTS for i in inputs) or len(set(inputs)) < len(inputs):
        raise fail("inputs", f"{inputs!r} must be a non-empty list of distinct inputs from {', '.join(INPUTS)}")
    rules = data.get("rule", [])
    if not isinstance(rules, list) or not rules:
        raise fail("rule", "the rule base is empty: give at least one [[rule]] with law, centre and width")
    if len(rules) > MAX_RULES:
        raise fail("rule", f"{len(rules)} rules is more than PPRSCTM takes ({MAX_RULES})")
    hyst = _number(data.get("hysteresis", 0.0), "hysteresis", fail)
    dwell = _number(data.get("dwell", 0.0), "dwell", fail)
    if hyst < 0 or dwell < 0:
        raise fail("hysteresis" if hyst < 0 else "dwell", "must be >= 0")
    trained = data.get("trained", {})
    if not isinstance(trained, dict):
        raise fail("trained", "must be a table (where the policy came from)")
    return Policy(tuple(_rule(r, k, fail) for k, r in enumerate(rules)), tuple(inputs), inference, hyst, dwell,
                  trained)


def load_policy(path: str | Path) -> Policy:
    """Read and check a policy file."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8-sig"))
    except FileNotFoundError:
        raise PolicyError(f"{path}: file not found (expected a policy .toml file)") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise PolicyError(f"{path}: cannot read the policy file: {exc}") from None
    return parse_policy(data, str(path))
