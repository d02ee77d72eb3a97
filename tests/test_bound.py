"""The relaxed optimal-control bound (issue #18, sctm_cosim.bound): its laws equal the independent
numpy laws, its grid is the FMU's, its trajectory under a one-hot alpha is the FMU's run of that
schedule, IPOPT's relaxed optimum on a short Case 1 is feasible and below every collision-free
schedule we try, and `sctm-cosim bound` writes its folder with the rounded schedules evaluated
through PPRSCTM.fmu. The NLP is interpreted here (--no-jit): small problems, no C compile."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import numpy_model as nm
from cli_helpers import run_cli as cli
from sctm_cosim.bound.command import BoundSettings, ipopt_options, start_points
from sctm_cosim.bound.grid import gene_grid
from sctm_cosim.bound.laws import law_forces
from sctm_cosim.bound.problem import RelaxedProblem
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.modelica import plant_function
from sctm_cosim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def scenario(name: str) -> Scenario:
    return load_scenario(ROOT / "scenarios" / f"{name}.toml")


def short(name: str = "case1", t_end: float = 1.0, genes: int = 25) -> Scenario:
    """The scenario cut to ``t_end`` (Case 1's arm meets the obstacle at about 0.7 s)."""
    s = scenario(name)
    return s.with_overrides(timing=dataclasses.replace(s.timing, t_end=t_end), gene_count=genes,
                            weights=dataclasses.replace(s.weights, switch_sample=round(t_end / 0.02)))


def servo(s: Scenario) -> nm.Servo:
    c = s.controller
    return nm.Servo(Kp=tuple(c.Kp), Kv=tuple(c.Kv), f_max=c.f_max, det_min=c.det_min,
                    dls_lambda=tuple(c.dls_lambda), dls_sigma=c.dls_sigma, smooth_limit=c.smooth_limit,
                    goal=(*s.goal_q, *s.goal_qd))


@pytest.mark.parametrize("name, changes", [("case1", {}), ("case2", {}),
                                           ("case1", {"dls_lambda": (0.0, 0.0, 0.0), "smooth_limit": False})])
def test_the_laws_equal_the_numpy_laws(name: str, changes: dict):
    """At 400 random states (theta over several turns, near the singularities too), each law's
    limited force from the Modelica plant equals tests/numpy_model.law_force to 1e-12 relative."""
    s = scenario(name)
    s = s.with_overrides(controller=dataclasses.replace(s.controller, **changes))
    forces, robot, sv = law_forces(s, plant_function()), nm.Robot(), servo(s)
    rng = np.random.default_rng(5)
    states = np.column_stack([rng.uniform(-1, 1, (400, 2)), rng.uniform(-7, 7, 400), rng.uniform(-3, 3, (400, 3))])
    states[:40, 2] = rng.choice([0.0, np.pi / 2, np.pi, -np.pi / 2], 40) + rng.normal(0, 1e-6, 40)
    for z in states:
        got = np.asarray(forces(z))
        for law in (1, 2, 3):
            want = nm.law_force(robot, sv, z, law)
            assert np.max(np.abs(got[:, law - 1] - want)) <= 1e-12 * max(1.0, np.max(np.abs(want))), (z, law)


def test_the_grid_is_the_fmu_s():
    """Every step is at most the integrator step; the steps add up to t_end; each sample instant
    ends a step exactly once; the weights switch from w to w_star at switch_sample."""
    s = scenario("case1")
    g = gene_grid(s)
    assert g.genes == s.gene_count
    assert np.all(g.steps <= s.timing.integrator_step + 1e-15) and np.all(g.steps >= 0)
    assert abs(g.steps.sum() - s.timing.t_end) < 1e-9
    ends = np.cumsum(g.steps.ravel())[g.sampled.ravel()]
    np.testing.assert_allclose(ends, s.timing.sample_period * np.arange(1, s.timing.n_samples + 1), atol=1e-9)
    w = g.weights[g.sampled]
    assert np.array_equal(w[: s.weights.switch_sample - 1], np.tile(s.weights.w, (s.weights.switch_sample - 1, 1)))
    assert np.array_equal(w[s.weights.switch_sample - 1:], np.tile(s.weights.w_star, (len(w) - s.weights.switch_sample + 1, 1)))


@pytest.fixture(scope="module")
def problem() -> RelaxedProblem:
    return RelaxedProblem(short(), plant_function(), ipopt_options(BoundSettings(jit=False, max_iter=400)))


def test_a_one_hot_alpha_is_the_fmu_s_run_of_that_schedule(problem: RelaxedProblem):
    """A schedule that switches at every gene (so the FMU cuts its steps where the relaxed grid
    does): the relaxed trajectory's eq. (30) tracking and final state equal PPRSCTM.fmu's (which
    integrates the C plant and the C laws) to 1e-9 relative; the clearance sign matches its
    collision count."""
    s = problem.scenario
    genes = np.tile([1, 3, 1, 2], s.gene_count // 4 + 1)[: s.gene_count]
    states, tracking, clear = problem.trajectory(np.eye(3)[genes - 1])
    with Evaluator(s) as ev:
        e = ev.evaluate(genes)
    assert tracking == pytest.approx(e.tracking, rel=1e-9)
    np.testing.assert_allclose(states[-1], e.final_state, rtol=1e-9, atol=1e-12)
    flagged = clear[np.repeat(problem.grid.sampled.ravel(), problem.n_clear)]
    assert int(np.sum(flagged < 0)) == e.collisions


@pytest.fixture(scope="module")
def solved(problem: RelaxedProblem):
    return problem.solve(np.full((problem.grid.genes, 3), 1 / 3), "uniform")


def test_ipopt_finds_a_feasible_relaxed_optimum_below_the_schedules_we_try(problem: RelaxedProblem, solved):
    """From uniform weights IPOPT converges; the optimum satisfies the continuity, simplex and
    obstacle constraints; its value is below eq. (30) of every collision-free schedule among 40
    random ones and the three constant laws (on the same grid), as a lower bound must be."""
    assert solved.success, solved.status
    assert solved.max_violation < 1e-6
    assert np.all(solved.alpha >= 0) and np.allclose(solved.alpha.sum(axis=1), 1, atol=1e-12)
    states, tracking, _ = problem.trajectory(solved.alpha)
    assert tracking == pytest.approx(solved.value, rel=1e-6)
    rng = np.random.default_rng(2)
    G = problem.grid.genes
    tried = [np.full(G, k) for k in (1, 2, 3)] + [np.resize(np.repeat(rng.integers(1, 4, 10), -(-G // 10)), G)
                                                  for _ in range(40)]
    feasible = []
    for genes in tried:
        _, value, clear = problem.trajectory(np.eye(3)[genes - 1])
        if np.min(clear[np.repeat(problem.grid.sampled.ravel(), problem.n_clear)]) >= 0:
            feasible.append(value)
    assert feasible, "some tried schedule should be collision-free"
    assert solved.value <= min(feasible) * (1 + 1e-9)


def test_tracking_rounding_follows_a_one_hot_trajectory_exactly(problem: RelaxedProblem):
    """The relaxed trajectory of a schedule is tracked by that schedule itself (its genes end
    exactly on it), whatever the weights; bad weights are refused."""
    from sctm_cosim.bound.tracking import PRESETS, tracking_rounding

    G = problem.grid.genes
    genes = np.resize([1, 1, 3, 3, 3, 2, 2], G)
    states = problem.trajectory(np.eye(3)[genes - 1])[0]
    for weights in PRESETS.values():
        assert np.array_equal(tracking_rounding(problem, states, weights), genes)
    with pytest.raises(ValueError, match="6 finite values"):
        tracking_rounding(problem, states, (1.0, -1.0, 1, 1, 1, 1))


def test_the_starts_are_the_uniform_the_ga_and_seeded_random_schedules():
    s = short()
    ga = np.full(s.gene_count, 2)
    a = start_points(s, BoundSettings(starts=4, seed=3), ga)
    b = start_points(s, BoundSettings(starts=4, seed=3), ga)
    assert [n for n, _ in a] == ["ga", "uniform", "random-0", "random-1"]
    assert all(np.array_equal(x, y) for (_, x), (_, y) in zip(a, b))
    assert np.array_equal(a[0][1].argmax(axis=1) + 1, ga)
    for _, alpha in a:
        assert alpha.shape == (s.gene_count, 3) and np.allclose(alpha.sum(axis=1), 1)


def test_the_bound_command_writes_its_folder(tmp_path: Path):
    """`sctm-cosim bound` on a short Case 1 (--no-jit): bound.json with the relaxed value, the
    starts and the rounded schedules, each written as a sequence file and evaluated through the
    FMU (its eq. (30) equals a fresh evaluation); a second call refuses to overwrite."""
    s = short(t_end=0.8, genes=20)
    scen = tmp_path / "short.toml"
    scen.write_text(s.to_toml())
    out = tmp_path / "b"
    r = cli("bound", str(scen), "--no-jit", "--starts", "2", "--max-switches", "3", "--max-switches", "8",
            "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rec = json.loads((out / "bound.json").read_text())
    assert rec["converged"] and rec["relaxed_value"] > 0 and "local bound" in rec["kind"]
    assert [x["start"] for x in rec["starts"]] == ["uniform", "random-0"]
    assert rec["relaxed_value"] == min(x["relaxed_value"] for x in rec["starts"]
                                       if x["success"] and x["max_violation"] <= 1e-6)
    from sctm_cosim.bound.tracking import PRESETS

    assert {x["file"] for x in rec["rounded"]} == {"rounded-sur.csv", "rounded-cia-3.csv", "rounded-cia-8.csv",
                                                   *(f"rounded-{n}.csv" for n in PRESETS)}
    from sctm_cosim.cli import read_sequence

    with Evaluator(s) as ev:
        for x in rec["rounded"]:
            genes = read_sequence(out / x["file"], s.gene_count)
            e = ev.evaluate(genes)
            assert x["fitness"] == e.total and x["switches"] == e.switches
            if x["max_switches"] is not None:
                assert e.switches <= x["max_switches"]
            if x["collision_free"]:
                assert x["fitness"] >= rec["relaxed_value"] * (1 - 1e-6)
    assert (out / "relaxed_alpha.csv").read_text().startswith("gene,t_start,alpha_1")
    assert (out / "bound.png").stat().st_size > 0
    r = cli("bound", str(scen), "--no-jit", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2 and "--force" in r.stderr
