"""policy.toml: the round trip, the FMU's parameter names, and every bad field refused by name."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from fmpy import read_model_description

from sctm_cosim.fmus import fmu_path
from sctm_cosim.policy import Policy, PolicyError, Rule, load_policy, parse_policy

GOOD = {"format": 1, "inference": "vote", "inputs": ["e_x", "e_theta"], "hysteresis": 0.2, "dwell": 0.05,
        "rule": [{"law": 2, "centre": [0.1, 0, -0.3, 0, 0, 0], "width": [0.5, 1, 0.7, 1, 1, 1]},
                 {"law": 3, "centre": [0, 0, 0.3, 0, 0, 0], "width": [0.5, 1, 0.7, 1, 1, 1]}],
        "trained": {"scenario": "case1", "seed": 3}}


def test_round_trip_and_fmu_parameters(tmp_path: Path):
    policy = parse_policy(GOOD)
    path = tmp_path / "policy.toml"
    path.write_text(policy.to_toml())
    again = load_policy(path)
    assert again == policy and again.trained == {"scenario": "case1", "seed": 3}
    params = policy.fmu_parameters()
    names = {v.name for v in read_model_description(str(fmu_path("PPRSCTM"))).modelVariables}
    assert set(params) <= names
    assert params["policy_rules"] == 2 and params["policy_inference"] == 1
    assert params["policy_use[1]"] and params["policy_use[3]"] and not params["policy_use[2]"]
    assert params["policy_law[2]"] == 3 and params["policy_centre[1,3]"] == -0.3 and params["policy_width[2,1]"] == 0.5


BAD = [
    ({"format": 2}, "format"),
    ({"bogus": 1}, "bogus: unknown key"),
    ({"rule": []}, "rule: the rule base is empty"),
    ({"inference": "max"}, "inference"),
    ({"inputs": ["e_z"]}, "inputs"),
    ({"dwell": -1.0}, "dwell: must be >= 0"),
    ({"rule": [{"law": 4, "centre": [0] * 6, "width": [1] * 6}]}, r"rule\[0\].law: 4 is not a law"),
    ({"rule": [{"law": 1, "centre": [0] * 5, "width": [1] * 6}]}, r"rule\[0\].centre: must be 6 numbers"),
    ({"rule": [{"law": 1, "centre": [0] * 6, "width": [1, 1, 0, 1, 1, 1]}]}, r"rule\[0\].width\[2\]: 0 must be > 0"),
    ({"rule": [{"law": 1, "centre": [0, 0, float("nan"), 0, 0, 0], "width": [1] * 6}]}, r"centre\[2\]: nan"),
    ({"rule": [{"law": 1, "centre": [0] * 6, "width": [1] * 6}] * 13}, "13 rules is more than PPRSCTM takes"),
]


@pytest.mark.parametrize("change, message", BAD)
def test_a_bad_policy_is_refused_by_field(change, message):
    with pytest.raises(PolicyError, match=message):
        parse_policy({**GOOD, **change}, "p.toml")


def test_a_scenario_is_not_a_policy(tmp_path: Path):
    case1 = Path(__file__).resolve().parents[1] / "scenarios" / "case1.toml"
    with pytest.raises(PolicyError, match="unknown key"):
        parse_policy(tomllib.loads(case1.read_text()), str(case1))
    with pytest.raises(PolicyError, match="file not found"):
        load_policy(tmp_path / "none.toml")
    assert Policy((Rule(1, (0.0,) * 6, (1.0,) * 6),)).fmu_parameters()["policy_use[6]"] is True
