"""Tests for sctm_cosim.scenario: shipped files, round trip, and the malformed-file corpus."""

from __future__ import annotations

import copy
import functools
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tomllib

from sctm_cosim.scenario import (
    LINK_NAMES,
    Obstacle,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario,
)

from sctm_cosim.scenario_parser import MIN_GENE_DURATION  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
BAD = Path(__file__).resolve().parent / "data" / "bad_scenarios"
SHIPPED = sorted(SCENARIOS.glob("*.toml"))
BAD_FILES = sorted(BAD.glob("*.toml"))


def case1() -> Scenario:
    return load_scenario(SCENARIOS / "case1.toml")


def case1_dict() -> dict:
    return tomllib.loads((SCENARIOS / "case1.toml").read_text())


# --------------------------------------------------------------------------- shipped files


def test_shipped_files_present():
    assert {p.name for p in SHIPPED} >= {"case1.toml", "case2.toml", "psc.toml"}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_file_loads_and_round_trips(path: Path, tmp_path: Path):
    scenario = load_scenario(path)
    assert scenario.source == str(path)
    assert scenario.name == path.stem
    copy_path = tmp_path / path.name
    copy_path.write_text(scenario.to_toml())
    again = load_scenario(copy_path)
    assert again == scenario
    assert again.source == str(copy_path)  # source differs but is not compared
    assert parse_scenario(tomllib.loads(scenario.to_toml()), "x") == scenario


def test_case1_values_from_the_paper():
    s = case1()
    assert dataclasses.astuple(s.robot) == (0.5, 0.8, 0.5, 0.2, 6.7e-3, 0.001, 0.001, 0.01)
    assert s.controller.Kp == (8.0, 8.0, 15.0) and s.controller.Kv == (4.0, 4.0, 1.0)
    assert s.q0 == (0.5, 0.5, 1.0) and s.qd0 == (0.0, 0.0, 0.0)
    assert s.goal_q == (0.0, 0.0, 0.0) and s.goal_qd == (0.0, 0.0, 0.0)
    assert s.timing.t_end == 32.0 and s.timing.sample_period == 0.01
    assert s.timing.n_samples == 3200
    assert s.weights.switch_sample == s.timing.n_samples // 2
    assert s.weights.w == (100.0, 100.0, 100.0, 1.0, 1.0, 1.0)
    assert s.weights.w_star == (1e4, 1e4, 1e4, 1e3, 1e3, 1e3)
    assert s.penalty.zeta == 10000.0 and s.penalty.margin == 0.1
    assert s.obstacles == (Obstacle(0.25, 0.25, 0.08),)
    assert s.gene_count == 1000 and s.gene_duration == pytest.approx(0.032)
    ga = s.ga
    assert (ga.population, ga.crossover_rate, ga.mutation_rate, ga.elite, ga.generations) == \
        (100, 0.6, 0.001, 10, 350)
    assert [link.name for link in s.links] == list(LINK_NAMES)
    assert [link.checked for link in s.links] == [False, False, True]
    arm = s.link("arm")
    assert arm.length == pytest.approx(2 * s.robot.l_g)
    # I of a uniform rod of the arm's mass and length about its centre
    assert s.robot.m * arm.length**2 / 12 == pytest.approx(s.robot.I, rel=0.01)


def test_case2_and_psc_differ_from_case1_only_where_the_paper_says():
    c1, c2, psc = (load_scenario(SCENARIOS / f"{n}.toml") for n in ("case1", "case2", "psc"))
    assert c2.q0 == (0.5, 0.0, 0.0)
    assert c2.goal_q == (0.0, 0.5, math.pi)
    assert c2.weights.w == (10.0, 10.0, 10.0, 1.0, 1.0, 1.0)
    assert len(c2.obstacles) == 2
    same = dict(name=c1.name, description=c1.description, q0=c1.q0, goal_q=c1.goal_q,
                weights=c1.weights, obstacles=c1.obstacles)
    # and the smooth loop's damping, chosen per case by measurement (docs/FIDELITY.md)
    assert c2.controller.dls_lambda == (0.25, 0.25, 0.25) and c1.controller.dls_lambda == (0.0, 0.25, 0.25)
    assert dataclasses.replace(c2, controller=c1.controller, **same) == c1
    assert psc.obstacles == () and psc.penalty.twin_eps == 0.0   # Fig. 3's laws alone rank nothing
    assert c1.penalty.twin_eps == c2.penalty.twin_eps == 1e-6      # the sctm ranking's (docs/FIDELITY.md)
    assert dataclasses.replace(psc, name=c1.name, description=c1.description,
                               obstacles=c1.obstacles, penalty=c1.penalty) == c1


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_ellipses_enclose_their_rectangles(path: Path):
    """Without the margin, every point of each link's rectangle lies inside its ellipse."""
    scenario = load_scenario(path)
    for link in scenario.links:
        a, b = link.semi_axes(0.0)
        # dense points on the rectangle's boundary (the rectangle is convex, so that suffices)
        t = np.linspace(-1.0, 1.0, 401)
        edge_x = np.concatenate([t * link.a_hat, t * link.a_hat, np.full_like(t, link.a_hat),
                                 np.full_like(t, -link.a_hat)])
        edge_y = np.concatenate([np.full_like(t, link.b_hat), np.full_like(t, -link.b_hat),
                                 t * link.b_hat, t * link.b_hat])
        assert np.all((edge_x / a) ** 2 + (edge_y / b) ** 2 <= 1.0), link.name


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_arm_margin_exceeds_obstacle_radius(path: Path):
    """Documented claim: the inflated arm ellipse stays > r from the arm's rectangle.

    So an obstacle centre outside the inflated ellipse cannot overlap the arm (a rectangle or
    polygon wholly outside it is more than that gap away: r = 0 for them).
    """
    scenario = load_scenario(path)
    arm = scenario.link("arm")
    a, b = arm.semi_axes(scenario.penalty.margin)
    t = np.linspace(0, 2 * np.pi, 100001)
    u = np.abs(a * np.cos(t)) - arm.a_hat
    v = np.abs(b * np.sin(t)) - arm.b_hat
    gap = np.hypot(np.maximum(u, 0), np.maximum(v, 0)) + np.minimum(np.maximum(u, v), 0)
    radius = max((getattr(o, "r", 0.0) for o in scenario.obstacles), default=0.08)
    assert gap.min() > radius
    assert gap.min() == pytest.approx(0.0838, abs=5e-4)


def test_link_semi_axes_follow_eq_28_plus_margin():
    arm = case1().link("arm")
    assert arm.a_hat == pytest.approx(0.2) and arm.b_hat == pytest.approx(0.01)
    a, b = arm.semi_axes(0.1)
    assert a == pytest.approx(0.2 + 0.2 * 0.2 + 0.1)
    assert b == pytest.approx(0.01 + 1.0 * 0.01 + 0.1)
    assert arm.semi_axes(0.0) == pytest.approx((0.24, 0.02))


# --------------------------------------------------------------------------- bad files


def _expectations(path: Path) -> list[str]:
    return [line[len("# expect: "):] for line in path.read_text().splitlines()
            if line.startswith("# expect: ")]


def test_bad_corpus_is_not_empty():
    assert len(BAD_FILES) >= 40


@pytest.mark.parametrize("path", BAD_FILES, ids=lambda p: p.stem)
def test_bad_file_is_refused_with_a_helpful_message(path: Path):
    expected = _expectations(path)
    assert expected, f"{path.name} has no '# expect:' line"
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(str(path) + ": ")
    assert path.name in message
    for fragment in expected:
        assert fragment in message
    assert info.value.source == str(path)


def test_scenario_error_is_a_value_error():
    assert issubclass(ScenarioError, ValueError)


def test_missing_file(tmp_path: Path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError, match=r"nope\.toml: file not found"):
        load_scenario(missing)


def test_not_utf8(tmp_path: Path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ScenarioError, match="latin1.toml: not UTF-8"):
        load_scenario(path)


def test_parse_scenario_names_its_source():
    data = case1_dict()
    data["obstacles"][0]["r"] = -0.1
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "case1.toml")
    assert str(info.value) == "case1.toml: obstacles[0].r = -0.1: must be > 0 (a radius in m)"
    assert info.value.field == "obstacles[0].r = -0.1"


def test_default_source_is_string():
    data = case1_dict()
    del data["name"]
    with pytest.raises(ScenarioError, match=r"^<string>: name: missing"):
        parse_scenario(data)
    assert parse_scenario(case1_dict()).source == "<string>"


def test_ints_are_accepted_where_floats_are_expected():
    data = case1_dict()
    data["robot"]["m_x"] = 1
    data["controller"]["Kp"] = [8, 8, 15]
    s = parse_scenario(data)
    assert s.robot.m_x == 1.0 and isinstance(s.robot.m_x, float)
    assert all(isinstance(k, float) for k in s.controller.Kp)


def test_obstacles_may_be_absent_or_empty():
    data = case1_dict()
    del data["obstacles"]
    assert parse_scenario(data).obstacles == ()
    data["obstacles"] = []
    assert parse_scenario(data).obstacles == ()


def test_t_end_multiple_tolerates_rounding():
    data = case1_dict()
    data["time"].update(t_end=0.3, sample_period=0.1, integrator_step=0.1)
    data["weights"]["switch_sample"] = 2
    s = parse_scenario(data)
    assert s.timing.n_samples == 3


def test_switch_sample_bounds_are_inclusive():
    data = case1_dict()
    for value in (1, 3200):
        data["weights"]["switch_sample"] = value
        assert parse_scenario(data).weights.switch_sample == value


def test_elite_zero_and_probability_bounds_are_allowed():
    data = case1_dict()
    data["ga"].update(elite=0, crossover_rate=1.0, mutation_rate=0.0, swap_probability=1)
    s = parse_scenario(data)
    assert s.ga.elite == 0 and s.ga.swap_probability == 1.0


def test_top_level_must_be_a_table():
    with pytest.raises(ScenarioError, match="must be a table"):
        parse_scenario([1, 2], "list.toml")  # type: ignore[arg-type]


def test_with_overrides_validates():
    s = case1()
    moved = s.with_overrides(obstacles=(Obstacle(0.1, 0.2, 0.05),))
    assert moved.obstacles == (Obstacle(0.1, 0.2, 0.05),)
    assert moved.robot == s.robot and moved.source == s.source
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.r = -1\.0"):
        s.with_overrides(obstacles=(Obstacle(0.1, 0.2, -1.0),))


def test_scenario_is_frozen():
    s = case1()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "other"  # type: ignore[misc]


# --------------------------------------------------------------------------- properties

@functools.lru_cache(maxsize=None)
def _declared(name: str) -> tuple[float, float]:
    """PPRSCTM's declared range of ``name`` (modelDescription.xml), the property's bounds."""
    from fmpy import read_model_description

    from sctm_cosim.fmus import fmu_path

    v = {v.name: v for v in read_model_description(str(fmu_path("PPRSCTM"))).modelVariables}[name]
    return float(v.min if v.min is not None else -1e6), float(v.max if v.max is not None else 1e6)


def within(name: str, positive_only: bool = False) -> st.SearchStrategy:
    """Floats in PPRSCTM's declared range of ``name`` (> 0 where the FMU needs it)."""
    lo, hi = _declared(name)
    return st.floats(min_value=max(lo, 1e-6) if positive_only else lo, max_value=hi, allow_nan=False)


positive = st.floats(min_value=1e-6, max_value=1e6)
nonneg = st.one_of(st.just(0.0), positive)
prob = st.floats(min_value=0.0, max_value=1.0)


@st.composite
def valid_dicts(draw) -> dict:
    """Scenarios the parser and the FMU both accept: every FMU value within its declared range."""
    data = case1_dict()
    data["robot"] = {k: draw(within(k, True)) for k in ("m_x", "m_y", "m", "l_g", "I")} | \
                    {k: draw(st.one_of(st.just(0.0), within(k, True))) for k in ("d_x", "d_y", "d_theta")}
    data["controller"] = {"Kp": [draw(within(f"Kp[{i}]", True)) for i in (1, 2, 3)],
                          "Kv": [draw(within(f"Kv[{i}]", True)) for i in (1, 2, 3)],
                          "f_max": draw(within("f_max", True)), "det_min": draw(positive)}
    data["initial"] = {"q": [draw(within(n)) for n in ("x0", "y0", "theta0")],
                       "qd": [draw(within(n)) for n in ("vx0", "vy0", "omega0")]}
    n = draw(st.integers(1, 5000))
    period = draw(st.floats(min_value=1e-4, max_value=1.0))
    data["time"] = {"t_end": n * period, "sample_period": period,
                    "integrator_step": period / draw(st.integers(1, 10))}
    most = max(1, min(5000, int(n * period / MIN_GENE_DURATION * (1 - 1e-9))))   # genes of >= 1e-6 s
    data["genes"] = {"count": draw(st.integers(1, most))}
    data["weights"] = {"switch_sample": draw(st.integers(1, n)),
                       "w": draw(st.lists(nonneg, min_size=6, max_size=6)),
                       "w_star": draw(st.lists(nonneg, min_size=6, max_size=6))}
    data["penalty"] = {"zeta": draw(nonneg), "margin": draw(st.floats(min_value=0.0, max_value=100.0))}
    data["obstacles"] = [{"x": draw(within("obstacle_x[1]")), "y": draw(within("obstacle_y[1]")),
                          "r": draw(positive)}
                         for _ in range(draw(st.integers(0, 3)))]
    population = draw(st.integers(2, 500))
    data["ga"] = {"population": population, "crossover_rate": draw(prob),
                  "swap_probability": draw(prob), "mutation_rate": draw(prob),
                  "elite": draw(st.integers(0, population - 1)),
                  "generations": draw(st.integers(1, 1000)), "seed": draw(st.integers(0, 2**31)),
                  "checkpoint_every": draw(st.integers(1, 100))}
    return data


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_dicts())
def test_random_valid_scenarios_round_trip(data: dict):
    scenario = parse_scenario(data, "random.toml")
    assert parse_scenario(tomllib.loads(scenario.to_toml())) == scenario
    assert scenario.timing.n_samples == round(data["time"]["t_end"] / data["time"]["sample_period"])


def _leaf_paths(node, prefix=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaf_paths(value, prefix + (key,))
    elif isinstance(node, list) and node and isinstance(node[0], dict):
        for i, value in enumerate(node):
            yield from _leaf_paths(value, prefix + (i,))
    else:
        yield prefix


LEAVES = list(_leaf_paths(case1_dict()))
JUNK = st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(),
                 st.text(max_size=5), st.lists(st.floats(), max_size=7),
                 st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(LEAVES), JUNK, st.booleans())
def test_corrupted_scenarios_raise_only_scenario_error(path, junk, delete):
    data = copy.deepcopy(case1_dict())
    node = data
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = junk
    try:
        parse_scenario(data, "fuzz.toml")
    except ScenarioError as exc:
        assert str(exc).startswith("fuzz.toml: ")
        dotted = ".".join(str(p) if isinstance(p, str) else f"[{p}]" for p in path).replace(".[", "[")
        if delete:
            assert f": {dotted}: missing" in str(exc)


# --------------------------------------------------------------------------- seeds: one rule everywhere

@pytest.mark.parametrize("seed", [-1, -(2**63), 2**63, 2**64 - 1, 2**70])
def test_a_seed_out_of_range_is_refused_by_the_scenario_run_ga_and_the_cli(seed: int, tmp_path: Path):
    """Negative seeds would repeat their absolute value's run (Python's generator takes abs());
    above 2**63 - 1 a run folder's scenario.toml cannot hold them: the scenario file (where TOML
    can write the number), ``run_ga`` and ``--seed`` all refuse them, naming the field, before
    anything runs."""
    from sctm_cosim.ga import run_ga

    from cli_helpers import run_cli

    if -(2**63) <= seed <= 2**63 - 1:   # TOML integers are signed 64-bit
        data = case1_dict()
        data["ga"]["seed"] = seed
        with pytest.raises(ScenarioError, match=r"ga\.seed.*2\*\*63 - 1"):
            parse_scenario(data, "x.toml")
    with pytest.raises(ValueError, match=r"seed = .* is invalid.*2\*\*63 - 1"):
        run_ga(case1(), seed=seed)
    r = run_cli("run", str(SCENARIOS / "case1.toml"), "--seed", str(seed), "--out", str(tmp_path / "out"),
                cwd=tmp_path)
    assert r.returncode == 2 and "--seed" in r.stderr and "2**63 - 1" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("seed", [0, 2**63 - 1])
def test_the_seeds_at_the_ends_of_the_range_are_accepted_and_written(seed: int, tmp_path: Path):
    """The extreme seeds run, and the run folder's scenario.toml holds them (read back equal)."""
    s = dataclasses.replace(case1(), ga=dataclasses.replace(case1().ga, seed=seed))
    path = tmp_path / "s.toml"
    path.write_text(s.to_toml())
    assert load_scenario(path).ga.seed == seed
    from sctm_cosim.ga import run_ga

    from ga_helpers import small_scenario

    assert run_ga(small_scenario(generations=1), seed=seed, profile="paper").seed == seed


def test_a_byte_order_mark_is_accepted(tmp_path: Path):
    """Some editors start a UTF-8 file with a byte-order mark; TOML alone calls it an invalid
    statement (issue #20 item 11)."""
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + (SCENARIOS / "case1.toml").read_bytes())
    assert load_scenario(path) == case1()


@pytest.mark.parametrize("count, t_end, words", [
    (2**70, 32.0, "from 1 to 1,000,000"), (1_000_001, 32.0, "from 1 to 1,000,000"),
    (0, 32.0, "from 1 to"), (1_000_000, 0.5, "below 1e-06 s: use at most 500,000 genes")])
def test_a_gene_count_that_cannot_run_names_the_field(count: int, t_end: float, words: str):
    data = case1_dict()
    data["genes"]["count"] = count
    data["time"]["t_end"] = t_end
    data["weights"]["switch_sample"] = 1
    with pytest.raises(ScenarioError, match="genes.count") as err:
        parse_scenario(data, "x.toml")
    assert words in str(err.value)


def test_a_policy_start_box_is_read_and_written_back():
    """[policy] start_low/start_high (the box train-policy and evaluate-policy draw from) round-trips,
    and a scenario without it writes no [policy] table (so older files and their digests stay)."""
    data = case1_dict()
    data["policy"] = {"start_low": [-0.2, 0, -1], "start_high": [0.2, 0.1, 1]}
    s = parse_scenario(data)
    assert s.start_region == ((-0.2, 0.0, -1.0), (0.2, 0.1, 1.0))
    assert parse_scenario(tomllib.loads(s.to_toml())) == s
    assert case1().start_region is None and "policy" not in case1().to_dict()


@pytest.mark.parametrize("table, words", [
    ({"start_low": [0, 0, 0]}, ["policy.start_high", "missing"]),
    ({"start_low": [0, 0], "start_high": [1, 1, 1]}, ["policy.start_low", "expected 3"]),
    ({"start_low": [0, 0, 0], "start_high": [1, -1, 1]}, ["policy.start_high", "below start_low", "in y"]),
    ({"start_low": [0, 0, float("nan")], "start_high": [1, 1, 1]}, ["policy.start_low[2]", "finite"]),
    ({"start_low": [0, 0, 0], "start_high": [1, 1, 1], "starts": 4}, ["policy.starts", "unknown key"]),
])
def test_a_bad_policy_start_box_names_the_field(table, words):
    data = case1_dict()
    data["policy"] = table
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data)
    for w in words:
        assert w in str(info.value)
