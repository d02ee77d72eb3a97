"""The convergence check (sctm_cosim/convergence.py) and `sctm-cosim check`."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sctm_cosim import cli
from sctm_cosim.convergence import (PARAM_REL, ROBOT_PARAMS, STATE_EPS, TOLERANCE, check_convergence,
                                    format_report, variants)
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.geometry import clearance
from sctm_cosim.results import CONVERGENCE_FILE, SUMMARY_FILE, read_run, write_run
from sctm_cosim.scenario import load_scenario

from cli_helpers import run_cli  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def alternating_2_3(scenario) -> np.ndarray:
    """Law 2 (singular at theta = 0, where Case 2 starts) alternating with law 3 from the first gene."""
    return np.array([2, 3] * (scenario.gene_count // 2), dtype=np.int64)


def test_variants_are_the_documented_ones(case1):
    vs = variants(case1)
    assert [name for name, _, _ in vs] == ["nominal", "h/5", "h/10", "start+", "start-", "params+", "params-"]
    by_name = {name: sc for name, _, sc in vs}
    assert by_name["nominal"] == case1
    h = case1.timing.integrator_step
    assert by_name["h/5"].timing.integrator_step == pytest.approx(h / 5)
    assert by_name["h/10"].timing.integrator_step == pytest.approx(h / 10)
    signs = np.array([1, -1, 1, -1, 1, -1])
    start = np.array([*case1.q0, *case1.qd0])
    for name, sign in (("start+", 1), ("start-", -1)):
        sc = by_name[name]
        np.testing.assert_allclose(np.array([*sc.q0, *sc.qd0]) - start, sign * STATE_EPS * signs, atol=1e-15)
        assert sc.robot == case1.robot and sc.timing == case1.timing
    for name, sign in (("params+", 1), ("params-", -1)):
        sc = by_name[name]
        for i, p in enumerate(ROBOT_PARAMS):
            expected = getattr(case1.robot, p) * (1 + sign * (1 if i % 2 == 0 else -1) * PARAM_REL)
            assert getattr(sc.robot, p) == pytest.approx(expected, rel=1e-15)
        assert (sc.q0, sc.qd0) == (case1.q0, case1.qd0)


def test_a_single_law_held_converges(case1):
    """Law 1 held on Case 1: no switch, no singularity; every variant ends where nominal does
    (it drives the arm through the obstacle in every variant, so it converges without meeting the targets)."""
    genes = np.full(case1.gene_count, 1, dtype=np.int64)
    report = check_convergence(case1, genes)
    assert report.converged, format_report(report)
    assert report.reasons == ()
    assert all(v.ok for v in report.variants)
    assert max(v.deviation for v in report.variants) < TOLERANCE / 5
    assert report.step_spread < 1e-6
    assert {v.collision_free for v in report.variants} == {False}
    assert not report.meets_targets and not any(v.meets_targets for v in report.variants)
    # the nominal variant is the ordinary evaluation of the scenario as it is
    with Evaluator(case1) as ev:
        evaluation = ev.evaluate(genes)
        trajectory = ev.simulate(genes)
    nominal = report.nominal
    assert nominal.name == "nominal" and nominal.deviation == 0.0
    assert nominal.total == evaluation.total and nominal.final_state == evaluation.final_state
    assert nominal.min_clearance == clearance(trajectory.time, trajectory.states, case1).min_clearance
    assert nominal.position_error == pytest.approx(max(abs(v) for v in evaluation.final_state[:3]))


def test_a_switching_schedule_without_law_2_converges(case1):
    """Law 3 for 100 genes, then law 1: one switch, still converged (finer steps agree to 1e-6)."""
    genes = np.array([3] * 100 + [1] * (case1.gene_count - 100), dtype=np.int64)
    report = check_convergence(case1, genes)
    assert report.converged, format_report(report)
    assert report.nominal.total < 1e12
    assert all(v.diverges_at is None for v in report.variants)


def test_law_2_alternating_with_law_3_from_the_singular_start_is_step_sensitive(case2_exact):
    """Case 2 starts at theta = 0 (law 2's singularity); with the exact law and the clip the
    trajectories part within 0.03 s."""
    case2 = case2_exact
    report = check_convergence(case2, alternating_2_3(case2))
    assert not report.converged
    by_name = {v.name: v for v in report.variants}
    for name in ("h/5", "h/10"):
        assert by_name[name].ok
        assert by_name[name].deviation > 1.0          # metres / radians apart at t_end
        assert by_name[name].diverges_at <= 0.03
        assert any(r.startswith(f"{name}:") for r in report.reasons)
    assert report.step_spread > 1.0
    assert not report.meets_targets
    assert "NOT converged" in format_report(report)


def test_the_smooth_loop_makes_law_2_from_its_singularity_step_converged(case2, case2_exact):
    """Law 2 held from Case 2's start, theta = 0: with the exact law and the clip the step
    variants end metres apart; on the shipped smooth loop within a tenth of the tolerance."""
    genes = np.full(case2.gene_count, 2, dtype=np.int64)
    exact = check_convergence(case2_exact, genes)
    smooth = check_convergence(case2, genes)
    step = lambda r: max(v.deviation for v in r.variants if v.name.startswith("h/"))  # noqa: E731
    assert step(exact) > 1.0 and exact.step_spread > 1.0
    assert step(smooth) < TOLERANCE and smooth.step_spread < TOLERANCE


def test_report_json_is_plain_and_strict(case2_exact):
    case2 = case2_exact
    report = check_convergence(case2, alternating_2_3(case2))
    data = report.to_json()
    text = json.dumps(data, allow_nan=False)
    back = json.loads(text)
    assert back["converged"] is False and back["tolerance"] == TOLERANCE and back["target"] == 1e-3
    assert [v["name"] for v in back["variants"]] == [v.name for v in report.variants]
    v = back["variants"][1]
    assert set(v["fitness"]) == {"total", "tracking", "penalty"}
    assert set(v["final_state"]) == {"x", "y", "theta", "vx", "vy", "omega"}
    for key in ("integrator_step", "position_error", "velocity_error", "min_clearance", "collision_free",
                "meets_targets", "deviation", "max_deviation", "diverges_at", "error"):
        assert key in v


def test_no_obstacles_gives_null_clearance_in_json():
    psc = load_scenario(ROOT / "scenarios" / "psc.toml")
    report = check_convergence(psc, np.full(psc.gene_count, 1, dtype=np.int64))
    assert report.converged
    assert all(v.collision_free is True and math.isinf(v.min_clearance) for v in report.variants)
    data = json.loads(json.dumps(report.to_json(), allow_nan=False))
    assert all(v["min_clearance"] is None for v in data["variants"])


# --------------------------------------------------------------------------- the CLI


def _folder(tmp_path: Path, scenario, genes, name: str, convergence: bool = True) -> Path:
    """A run folder as _finish writes it (without the figures)."""
    folder = tmp_path / name
    folder.mkdir()
    with Evaluator(scenario) as ev:
        evaluation = ev.evaluate(genes)
        trajectory = ev.simulate(genes)
    clr = clearance(trajectory.time, trajectory.states, scenario)
    report = check_convergence(scenario, genes).to_json() if convergence else None
    write_run(folder, scenario, genes, evaluation, trajectory, None, {}, clr, convergence=report)
    return folder


def test_check_on_a_converged_folder(case1, tmp_path, capsys):
    folder = _folder(tmp_path, case1, np.full(case1.gene_count, 1, dtype=np.int64), "law1")
    summary_before = (folder / SUMMARY_FILE).read_bytes()
    assert cli.main(["check", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "converged" in out and "NOT converged" not in out
    for name in ("nominal", "h/5", "h/10", "start+", "start-", "params+", "params-"):
        assert name in out
    written = json.loads((folder / CONVERGENCE_FILE).read_text())
    assert written["converged"] is True and written["genes"] == "1" * case1.gene_count
    assert written["variants"] == json.loads(summary_before)["convergence"]["variants"]
    assert (folder / SUMMARY_FILE).read_bytes() == summary_before     # summary.json untouched
    read_run(folder)                                                  # still a complete run folder


def test_check_on_a_step_sensitive_folder_exits_3(case2_exact, tmp_path, capsys):
    case2 = case2_exact
    folder = _folder(tmp_path, case2, alternating_2_3(case2), "alt23", convergence=False)
    assert cli.main(["check", str(folder), "--json"]) == cli.EXIT_NOT_CONVERGED == 3
    printed = json.loads(capsys.readouterr().out)
    assert printed["converged"] is False and printed["reasons"]
    assert json.loads((folder / CONVERGENCE_FILE).read_text())["converged"] is False


def test_check_reads_a_folder_from_before_the_convergence_field(case1, tmp_path, capsys):
    folder = _folder(tmp_path, case1, np.full(case1.gene_count, 1, dtype=np.int64), "old", convergence=False)
    summary = json.loads((folder / SUMMARY_FILE).read_text())
    assert summary["convergence"] is None
    del summary["convergence"]
    summary["format"] = 1
    (folder / SUMMARY_FILE).write_text(json.dumps(summary))
    assert "convergence" not in read_run(folder).summary
    assert cli.main(["check", str(folder)]) == 0


@pytest.mark.parametrize("kind", ["missing", "plain_folder", "file", "incomplete", "bad_law"])
def test_check_bad_input_is_one_line_exit_2(case1, tmp_path, capsys, kind):
    if kind == "missing":
        target = tmp_path / "nope"
    elif kind == "plain_folder":
        target = tmp_path / "plain"
        target.mkdir()
        (target / "notes.txt").write_text("not a run\n")
    elif kind == "file":
        target = tmp_path / "file.txt"
        target.write_text("x\n")
    else:
        target = _folder(tmp_path, case1, np.full(case1.gene_count, 1, dtype=np.int64), kind, convergence=False)
        if kind == "incomplete":
            (target / "trajectory.csv").unlink()
        else:
            lines = (target / "best_sequence.csv").read_text().splitlines()
            lines[1] = lines[1].rsplit(",", 1)[0] + ",7"
            (target / "best_sequence.csv").write_text("\n".join(lines) + "\n")
    assert cli.main(["check", str(target)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and str(target) in err[0] and "Traceback" not in captured.err
    assert not (target / CONVERGENCE_FILE).exists()


def test_simulate_writes_the_convergence_report_and_check_agrees(tmp_path):
    """`simulate` in a subprocess: summary.json carries `convergence`; `check` then exits 0."""
    psc = ROOT / "scenarios" / "psc.toml"
    out = tmp_path / "sim"
    r = run_cli("simulate", str(psc), "--law", "1", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert summary["format"] == 2
    conv = summary["convergence"]
    assert conv["converged"] is True and conv["tolerance"] == TOLERANCE
    assert [v["name"] for v in conv["variants"]][:3] == ["nominal", "h/5", "h/10"]
    assert "convergence check" in r.stdout
    r = run_cli("check", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (out / CONVERGENCE_FILE).is_file()
    r = run_cli("check", str(tmp_path), cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_stale_convergence_json_goes_with_replaced_results(case1, tmp_path):
    """convergence.json describes one schedule: write_run and --force (new_run_dir) remove it."""
    from sctm_cosim.results import KNOWN_FILES, new_run_dir

    assert CONVERGENCE_FILE in KNOWN_FILES
    genes = np.full(case1.gene_count, 1, dtype=np.int64)
    folder = _folder(tmp_path, case1, genes, "r", convergence=False)
    (folder / CONVERGENCE_FILE).write_text("{}\n")
    with Evaluator(case1) as ev:
        evaluation, trajectory = ev.evaluate(genes), ev.simulate(genes)
    write_run(folder, case1, genes, evaluation, trajectory, None, {}, None)
    assert not (folder / CONVERGENCE_FILE).exists()
    (folder / CONVERGENCE_FILE).write_text("{}\n")
    new_run_dir(tmp_path, case1.name, force=True, name="r")
    assert not (folder / CONVERGENCE_FILE).exists()
