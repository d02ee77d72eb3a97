"""Issue #15: the "pareto" profile, NSGA-II over eq. (30), law switches and mechanical energy with
collisions handled by constrained domination; the same front on every back-end, resumable, and
written as front.csv and front.png."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from sctm_cosim.evaluation import Evaluation, Evaluator
from sctm_cosim.ga import run_ga
from sctm_cosim.ga.pareto import INFEASIBLE, front, objectives
from sctm_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def small(population: int = 16):
    s = load_scenario(ROOT / "scenarios" / "case2.toml")
    return s.with_overrides(name="pareto-small", timing=dataclasses.replace(s.timing, t_end=3.2), gene_count=100,
                            weights=dataclasses.replace(s.weights, switch_sample=160),
                            ga=dataclasses.replace(s.ga, population=population, elite=4, checkpoint_every=1))


def evaluation(total=1.0, collisions=0, switches=3, energy=2.0, error=None) -> Evaluation:
    return Evaluation(total, total, 0.0, collisions, (0.0,) * 6, switches, error=error, effort=1.0, energy=energy,
                      saturated_time=0.0)


def dominates(a, b) -> bool:
    return all(x <= y for x, y in zip(a, b)) and any(x < y for x, y in zip(a, b))


def test_constrained_domination():
    feasible = objectives(evaluation(total=1e9, switches=900, energy=1e5))
    grazing, colliding = objectives(evaluation(collisions=1)), objectives(evaluation(collisions=7))
    failed = objectives(evaluation(total=math.inf, error="boom"))
    assert feasible == (1e9, 900.0, 1e5)
    assert dominates(feasible, grazing) and dominates(grazing, colliding) and dominates(colliding, failed)
    assert min(grazing) >= INFEASIBLE and all(math.isfinite(v) for v in failed)


@pytest.fixture(scope="module")
def whole():
    return run_ga(small(), generations=6, seed=2, profile="pareto")


def test_the_front_is_non_dominated_and_collision_free(whole):
    members = front(whole.population)
    assert len(members) >= 2
    vectors = [objectives(ind.evaluation) for ind in members]
    for a in vectors:
        assert not any(dominates(b, a) for b in vectors)
    for ind in whole.population:   # nothing in the population dominates a front member
        assert not any(dominates(objectives(ind.evaluation), v) for v in vectors)
    assert all(ind.evaluation.collisions == 0 for ind in members)
    assert len({tuple(ind) for ind in members}) == len(members)
    rows = whole.logbook.select("front")
    assert len(rows) == 7 and rows[-1] >= 1
    with Evaluator(small(), energy=True) as ev:   # the objectives are the FMU's, again
        for ind in members[:3]:
            again = ev.evaluate(np.asarray(ind))
            assert (again.total, again.switches, again.energy) == objectives(ind.evaluation)


@pytest.mark.parametrize("backend", [{"workers": 2}, {"dask_local_workers": 2}])
def test_the_same_seed_gives_the_same_front_on_every_back_end(whole, backend):
    other = run_ga(small(), generations=6, seed=2, profile="pareto", **backend)
    assert [tuple(ind) for ind in front(other.population)] == [tuple(ind) for ind in front(whole.population)]
    assert other.logbook.select("min") == whole.logbook.select("min")


def test_a_resumed_run_ends_where_the_whole_one_does(whole, tmp_path):
    path = tmp_path / "checkpoint.pkl"
    run_ga(small(), generations=3, seed=2, profile="pareto", checkpoint=path)
    resumed = run_ga(small(), generations=6, seed=2, profile="pareto", checkpoint=path, resume=True)
    assert [tuple(ind) for ind in resumed.population] == [tuple(ind) for ind in whole.population]
    assert resumed.logbook.select("front") == whole.logbook.select("front")


def test_a_population_nsga_ii_cannot_pair_is_refused():
    with pytest.raises(ValueError, match="divisible by 4"):
        run_ga(small(population=18), generations=1, seed=1, profile="pareto")


def test_run_writes_the_front(tmp_path):
    import json

    from sctm_cosim.cli import main

    path = tmp_path / "p.toml"
    path.write_text(small().to_toml())
    out = tmp_path / "run"
    assert main(["run", str(path), "--profile", "pareto", "--generations", "4", "--workers", "1",
                 "--out", str(out), "--quiet"]) == 0
    with (out / "front.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["front_members"] == len(rows) >= 1
    fitness = [float(r["fitness"]) for r in rows]
    assert fitness == sorted(fitness)
    with Evaluator(small(), energy=True) as ev:
        first = ev.evaluate(np.array([int(c) for c in rows[0]["genes"]]))
    assert (first.total, first.switches, first.energy) == (float(rows[0]["fitness"]), int(rows[0]["switches"]),
                                                           float(rows[0]["energy_sum"]))
    assert (out / "front.png").stat().st_size > 10_000
    assert "front.png" in (out / "report.html").read_text()


def test_the_front_file_gives_each_member_s_final_errors(whole):
    from sctm_cosim.front import front_rows

    s = small()
    goal = (*s.goal_q, *s.goal_qd)
    members = front(whole.population)
    for row, ind in zip(front_rows(members, goal), members):
        final = np.array(ind.evaluation.final_state)
        assert float(row[8]) == pytest.approx(np.abs(final[:3] - np.array(goal[:3])).max(), rel=1e-15)
        assert float(row[9]) == pytest.approx(np.abs(final[3:]).max(), rel=1e-15)
        assert row[-1] == "".join(map(str, ind))


def pareto_run(tmp_path: Path, generations: int) -> tuple[Path, list[dict[str, str]]]:
    """`run --profile pareto` on the small scenario, without figures: the folder and front.csv's rows."""
    from sctm_cosim.cli import main

    path = tmp_path / "p.toml"
    path.write_text(small().to_toml())
    out = tmp_path / "run"
    assert main(["run", str(path), "--profile", "pareto", "--generations", str(generations), "--workers", "1",
                 "--no-plots", "--out", str(out), "--quiet"]) == 0
    with (out / "front.csv").open(newline="") as handle:
        return out, list(csv.DictReader(handle))


def test_check_runs_the_convergence_check_on_a_front_member(tmp_path, capsys):
    """#22: every reported result is checkable; for a pareto run that is each front member."""
    import json

    from sctm_cosim.cli import main

    out, rows = pareto_run(tmp_path, 3)
    summary = (out / "summary.json").read_bytes()
    capsys.readouterr()
    last = len(rows) - 1
    status = main(["check", str(out), "--member", str(last), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert status == (0 if doc["converged"] else 3)
    assert doc["member"] == last and doc["genes"] == rows[last]["genes"]
    assert json.loads((out / f"convergence-member-{last}.json").read_text())["genes"] == rows[last]["genes"]
    assert (out / "summary.json").read_bytes() == summary
    assert main(["check", str(out), "--member", str(len(rows))]) == 2
    assert f"has members 0 to {last}" in capsys.readouterr().err


def test_each_front_member_s_final_state_test_agrees_with_the_full_check(tmp_path):
    """front.csv's step_converged column against check_convergence's own variant results: every
    variant evaluates, its final state within the tolerance of nominal's, the step variants within
    it of each other, and the same penalised samples in all."""
    import json

    from sctm_cosim.convergence import TOLERANCE, check_convergence

    out, rows = pareto_run(tmp_path, 4)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["front_step_converged"] == sum(r["step_converged"] == "True" for r in rows)
    for row in rows[:4]:
        report = check_convergence(small(), np.array([int(c) for c in row["genes"]]))
        final_ok = (all(v.ok and v.deviation <= TOLERANCE for v in report.variants)
                    and report.step_spread <= TOLERANCE and len({v.collisions for v in report.variants}) == 1)
        assert row["step_converged"] == str(final_ok)
