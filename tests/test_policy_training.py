"""The policy's training, use and evaluation (issue #16): the gene encoding is the policy, CMA-ES
is reproducible from its seed and from its checkpoint, the training objective computed by the
native driver is the FMU's eq. (30), a training's result does not depend on its workers or on an
interruption, and `simulate --policy` / `evaluate-policy` report what the FMU does."""

from __future__ import annotations

import ast
import csv
import dataclasses
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli
from numpy_policy import choose
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.policy import PolicyError, load_policy, usable_with
from sctm_cosim.policy.cmaes import CMAES
from sctm_cosim.policy.default import default_policy
from sctm_cosim.policy.encoding import Encoding
from sctm_cosim.policy.episodes import Episodes, reached, start_score
from sctm_cosim.policy.starts import Region, collides, draw_starts
from sctm_cosim.policy.training import TrainingError, TrainSettings, train
from sctm_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def short(name: str = "case1", t_end: float = 3.2):
    """A scenario cut to t_end (the weights switch at its half), so an episode is short."""
    s = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    n = int(round(t_end / s.timing.sample_period))
    return s.with_overrides(timing=dataclasses.replace(s.timing, t_end=t_end), gene_count=n // 4,
                            weights=dataclasses.replace(s.weights, switch_sample=n // 2))


def test_encoding_round_trip_and_unused_inputs():
    p = default_policy()
    enc = Encoding(p)
    assert enc.size == 2 * 6 * len(p.rules)
    back = enc.decode(enc.encode())
    for a, b in zip(p.rules, back.rules):
        assert a.law == b.law
        np.testing.assert_allclose(a.centre, b.centre, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(a.width, b.width, rtol=1e-12)
    three = dataclasses.replace(p, inputs=("e_x", "e_y", "e_theta"))
    e3 = Encoding(three)
    assert e3.size == 2 * 3 * len(p.rules)
    d = e3.decode(np.zeros(e3.size))
    assert all(r.width[4] == 1e3 and r.centre[4] == 0.0 for r in d.rules)   # unused: ignored by the FMU
    with pytest.raises(ValueError, match="finite"):
        e3.decode(np.full(e3.size, np.nan))


def test_cmaes_minimises_and_is_reproducible_and_restorable():
    def sphere(x):
        return float(np.sum((np.asarray(x) - 0.7) ** 2))

    def run(gens, es=None):
        es = es or CMAES(np.zeros(6), 0.5, 8, np.random.default_rng(3))
        asked = []
        for _ in range(gens):
            pop = es.ask()
            asked.append(pop.copy())
            es.tell([sphere(x) for x in pop])
        return es, asked

    es_a, a = run(60)
    _, b = run(60)
    np.testing.assert_array_equal(np.concatenate(a), np.concatenate(b))
    assert sphere(es_a.strategy.centroid) < 1e-4 * sphere(np.zeros(6))
    half, first = run(30)
    import pickle

    restored = CMAES.restore(pickle.loads(pickle.dumps(half.state())))
    _, rest = run(30, restored)
    np.testing.assert_array_equal(np.concatenate(first + rest), np.concatenate(a))
    with pytest.raises(RuntimeError, match="ask"):
        CMAES(np.zeros(2), 0.5, 4, np.random.default_rng(0)).tell([1, 2, 3, 4])


def test_starts_are_reproducible_in_the_box_and_clear_of_obstacles():
    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    a = draw_starts(s, 60, 5)
    np.testing.assert_array_equal(a, draw_starts(s, 60, 5))
    assert not np.array_equal(a, draw_starts(s, 60, 6))
    assert np.all(a >= np.array(Region().low)) and np.all(a <= np.array(Region().high))
    assert not any(collides(s, q) for q in a)
    assert collides(s, (0.25, 0.25, 0.0))   # the arm's pivot on the obstacle's centre
    with pytest.raises(ValueError, match="clear of the obstacles"):
        draw_starts(s, 3, 1, Region((0.24, 0.24, 0.0), (0.26, 0.26, 0.1)))
    with pytest.raises(ValueError, match="above high"):
        Region((1.0, 0.0, 0.0), (0.0, 1.0, 1.0))


def test_native_objective_is_the_fmus_fitness(native):
    """The training's episodes (native driver) give eq. (30) and the final state of PPRSCTM.fmu."""
    s = short()
    policy = default_policy()
    starts = np.array([[0.3, -0.2, 1.0], [-0.4, 0.1, -2.5]])
    ep = Episodes(s, starts, Encoding(policy))
    runs = ep.runs(Encoding(policy).encode())
    for q, (fitness, collisions, switches, final) in zip(starts, runs):
        sc = s.with_overrides(q0=tuple(q))
        with Evaluator(sc, policy=policy) as ev:
            e = ev.evaluate(np.ones(sc.gene_count, dtype=int))
        assert e.total == pytest.approx(fitness, rel=1e-12)
        np.testing.assert_allclose(e.final_state, final, rtol=1e-12, atol=1e-12)
        assert e.switches == switches and e.collisions == collisions
    assert ep.score(Encoding(policy).encode()) == pytest.approx(np.mean([start_score(r[0]) for r in runs]))
    assert start_score(math.inf) == start_score(1e40) == 30.0


def test_policy_trajectory_law_is_the_rule_evaluation():
    """simulate's law column under a policy is what the numpy rule evaluation picks on its states."""
    s = short()
    policy = default_policy()
    with Evaluator(s, policy=policy) as ev:
        tr = ev.simulate(np.ones(s.gene_count, dtype=int))
    goal = np.array([*s.goal_q, *s.goal_qd])
    current = 0
    for k in range(1, len(tr.time)):
        current = choose(policy, tr.states[k - 1], goal, current, math.inf)
        assert tr.law[k] == current, f"row {k}"
    assert len(set(tr.law[1:].tolist())) >= 2


def train_small(folder: Path, workers: int = 1, generations: int = 3, resume: bool = False, seed: int = 4):
    s = short(t_end=1.6)
    settings = TrainSettings(starts=3, generations=generations, seed=seed, popsize=6, sigma=0.3)
    return train(s, settings, folder, default_policy(), workers=workers, resume=resume)


def test_training_is_reproducible_parallel_and_resumable(tmp_path, native):
    a = train_small(tmp_path / "a")
    b = train_small(tmp_path / "b", workers=2)
    assert (tmp_path / "a" / "policy.toml").read_text() == (tmp_path / "b" / "policy.toml").read_text()
    assert a.score == b.score
    c1 = train_small(tmp_path / "c", generations=1)
    c2 = train_small(tmp_path / "c", generations=3, resume=True)
    assert c2.policy == a.policy and c2.score == a.score
    assert c1.score >= a.score   # best so far never gets worse
    rows = list(csv.DictReader((tmp_path / "a" / "logbook.csv").open()))
    assert [int(r["generation"]) for r in rows] == [1, 2, 3]
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["train_successes"] == a.successes
    trained = load_policy(tmp_path / "a" / "policy.toml").trained
    assert trained["seed"] == 4 and trained["starts"] == 3 and trained["robot"]["m"] == 0.5
    with pytest.raises(TrainingError, match="other settings"):
        train_small(tmp_path / "a", generations=3, resume=True, seed=5)
    with pytest.raises(TrainingError, match="no checkpoint.pkl"):
        train_small(tmp_path / "empty", resume=True)


def test_policy_use_refusals():
    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    usable_with(default_policy(), s)
    twin = dataclasses.replace(s, penalty=dataclasses.replace(s.penalty, twin_eps=1e-6))
    usable_with(default_policy(), twin)   # a policy runs without the GA's robustness measures
    continuous = dataclasses.replace(s, timing=dataclasses.replace(s.timing, sample_period=0.0))
    with pytest.raises(PolicyError, match="sample_period"):
        usable_with(default_policy(), continuous)
    with pytest.raises(TrainingError, match="popsize"):
        TrainSettings(popsize=0)


def write_short(folder: Path, name: str = "case1") -> Path:
    path = folder / "short.toml"
    path.write_text(short(name).to_toml(), encoding="utf-8")
    return path


def test_cli_simulate_and_evaluate_policy(tmp_path, native):
    scenario = write_short(tmp_path)
    policy = tmp_path / "p.toml"
    policy.write_text(default_policy().to_toml(), encoding="utf-8")
    r = run_cli("simulate", str(scenario), "--policy", str(policy), "--out", str(tmp_path / "sim"), "--json",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    s = load_scenario(scenario)
    with Evaluator(s, policy=default_policy()) as ev:
        e = ev.evaluate(np.ones(s.gene_count, dtype=int))
    assert summary["fitness"]["total"] == pytest.approx(e.total, rel=1e-12)
    assert summary["switches"] == e.switches > 0
    laws = [int(row["law"]) for row in csv.DictReader((tmp_path / "sim" / "trajectory.csv").open())]
    assert len(set(laws[1:])) >= 2
    r = run_cli("evaluate-policy", str(scenario), "--policy", str(policy), "--starts", "4", "--seed", "9",
                "--perturb", "0.1", "--schedule", str(tmp_path / "sim" / "best_sequence.csv"), "--workers", "2",
                "--out", str(tmp_path / "ev"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    rows = list(csv.DictReader((tmp_path / "ev" / "evaluation.csv").open()))
    assert out["starts"] == len(rows) == 4
    assert out["successes"] == sum(row["success"] == "True" for row in rows)
    for row in rows:   # success is the stated criterion of the row's own columns
        expect = (row["collision_free"] == "True" and row["converged"] == "True" and row["error"] == ""
                  and float(row["position_error"]) <= 1e-2 and float(row["velocity_error"]) <= 1e-2)
        assert (row["success"] == "True") == expect
        x, y, th, vx, vy, w = (float(row[f"{k}_final"]) for k in ("x", "y", "theta", "vx", "vy", "omega"))
        e_th = math.remainder(th, 2 * math.pi)   # the goal is 0 at rest
        assert float(row["position_error"]) == pytest.approx(max(abs(x), abs(y), abs(e_th)), rel=1e-12)
        r_ = dataclasses.replace(s.robot, **ast.literal_eval(row["robot"]))   # this start's moved robot
        balance = ((r_.I + r_.m * r_.l_g ** 2) * w + r_.d_theta * e_th
                   + r_.m * r_.l_g * (math.cos(th) * vy - math.sin(th) * vx))
        assert float(row["balance"]) == pytest.approx(balance, rel=1e-9, abs=1e-15)
    assert out["schedule"]["starts"] == 4
    for bad, message in ((["--perturb", "1.5"], "relative change"), (["--starts", "0"], "at least one"),
                         (["--schedule", str(tmp_path / "sim" / "best_sequence.csv")], "--perturb")):
        r = run_cli("evaluate-policy", str(scenario), "--policy", str(policy), *bad, "--out",
                    str(tmp_path / "bad"), cwd=tmp_path)
        assert r.returncode == 2 and message in r.stderr, r.stderr
    broken = tmp_path / "broken.toml"
    broken.write_text(policy.read_text().replace("law = 1", "law = 7", 1), encoding="utf-8")
    r = run_cli("simulate", str(scenario), "--policy", str(broken), "--out", str(tmp_path / "b2"), cwd=tmp_path)
    assert r.returncode == 2 and "rule[0].law" in r.stderr
    r = run_cli("simulate", str(scenario), "--policy", str(scenario), "--out", str(tmp_path / "b3"), cwd=tmp_path)
    assert r.returncode == 2 and "format" in r.stderr


def test_cli_train_policy_refusals(tmp_path):
    scenario = write_short(tmp_path)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    for bad, message in ((["--out", str(tmp_path / "full")], "not empty"), (["--resume"], "--out"),
                         (["--starts", "0", "--out", str(tmp_path / "z")], "starts"),
                         (["--start-low", "1", "0", "0", "--out", str(tmp_path / "y")], "above high")):
        r = run_cli("train-policy", str(scenario), *bad, cwd=tmp_path)
        assert r.returncode == 2 and message in r.stderr, r.stderr
    assert tomllib.loads(scenario.read_text())["name"] == "case1"


def test_train_policy_draws_from_the_scenario_s_start_box(tmp_path, native):
    """A scenario's [policy] start_low/start_high is train-policy's box (recorded in policy.toml
    and starts.csv); --start-low/--start-high override it."""
    s = short("free")
    s = s.with_overrides(start_region=((0.1, -0.2, 0.5), (0.3, -0.1, 0.6)))
    path = tmp_path / "boxed.toml"
    path.write_text(s.to_toml(), encoding="utf-8")
    r = run_cli("train-policy", str(path), "--starts", "3", "--generations", "1", "--popsize", "4", "-q",
                "--out", str(tmp_path / "t"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    trained = load_policy(tmp_path / "t" / "policy.toml").trained
    assert trained["region"] == {"low": [0.1, -0.2, 0.5], "high": [0.3, -0.1, 0.6]}
    rows = list(csv.DictReader((tmp_path / "t" / "starts.csv").open()))
    assert len(rows) == 3
    for row in rows:
        q = [float(row[k]) for k in ("x0", "y0", "theta0")]
        assert 0.1 <= q[0] <= 0.3 and -0.2 <= q[1] <= -0.1 and 0.5 <= q[2] <= 0.6, q
    r = run_cli("train-policy", str(path), "--starts", "3", "--generations", "1", "--popsize", "4", "-q",
                "--start-low", "0", "0", "0", "--start-high", "0", "0", "0.1", "--out", str(tmp_path / "u"),
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert load_policy(tmp_path / "u" / "policy.toml").trained["region"]["high"] == [0.0, 0.0, 0.1]


@pytest.mark.parametrize("name", ["free", "case1"])
def test_a_shipped_policy_is_what_its_training_record_says(name, native, caplog):
    """policies/NAME.toml (docs/POLICY.md) runs on its scenario and robot without a warning, and
    its recorded score and training successes come out again from its recorded training starts
    (the seed and region in the file, the native driver): the file is the training's result, and
    a change of the plant or the rules that moves it shows here."""
    policy = load_policy(ROOT / "policies" / f"{name}.toml")
    trained = policy.trained
    scenario = load_scenario(ROOT / trained["scenario_source"])
    assert scenario.name == trained["scenario"] == name
    caplog.clear()
    usable_with(policy, scenario)
    assert not caplog.records, [r.getMessage() for r in caplog.records]
    region = Region(tuple(trained["region"]["low"]), tuple(trained["region"]["high"]))
    starts = draw_starts(scenario, trained["starts"], trained["seed"], region)
    ev = native.NativeEvaluator(scenario)
    runs = [ev.policy_episode(policy, (*q, *scenario.qd0)) for q in starts]
    assert np.mean([start_score(r[0]) for r in runs]) == pytest.approx(trained["score"], rel=1e-12)
    assert sum(reached(scenario, r[3], r[1]) for r in runs) == trained["train_successes"]
