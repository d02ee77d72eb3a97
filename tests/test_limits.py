"""Issue #20 items 2 and 8: a scenario that cannot run is refused before it runs, by the FMU's own
ranges and checks; a run whose every candidate fails stops after generation 0; a horizon too long
to finish is refused, a long one answers signals at once and streams what is large."""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomllib
import tomli_w

import sctm_cosim.evaluation as evaluation
from sctm_cosim import results
from sctm_cosim.cli import main
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.fmus import fmu_path
from sctm_cosim.ga import AllCandidatesFailed, run_ga
from sctm_cosim.scenario import ScenarioError, load_scenario, parse_scenario
from sctm_cosim.scores import SENSITIVITY_LIMIT

from cli_helpers import ROOT

CASE1 = ROOT / "scenarios" / "case1.toml"


def case1_dict() -> dict:
    return tomllib.loads(CASE1.read_text())


def declared(name: str) -> tuple[float, float]:
    """PPRSCTM's declared range of ``name``, read here from its modelDescription.xml."""
    from fmpy import read_model_description

    v = {v.name: v for v in read_model_description(str(fmu_path("PPRSCTM"))).modelVariables}[name]
    return (float(v.min) if v.min is not None else -math.inf, float(v.max) if v.max is not None else math.inf)


def with_value(path: tuple, value) -> dict:
    """case1 with the field at ``path`` (keys and indices) set to ``value``."""
    data = case1_dict()
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


# ------------------------------------------------------------------- item 2: the FMU's ranges

# scenario field -> (the FMU variable it sets, whether the field may be as low as the FMU's
# min): written here, not taken from the code under test
FIELDS = {
    ("robot", "m_x"): ("m_x", False), ("robot", "m"): ("m", False), ("robot", "l_g"): ("l_g", False),
    ("robot", "I"): ("I", False), ("robot", "d_theta"): ("d_theta", True),
    ("controller", "Kp", 2): ("Kp[3]", False), ("controller", "Kv", 0): ("Kv[1]", False),
    ("controller", "f_max"): ("f_max", False), ("controller", "dls_lambda", 1): ("dls_lambda[2]", True),
    ("controller", "dls_sigma"): ("dls_sigma", True),
    ("initial", "q", 0): ("x0", True), ("initial", "q", 2): ("theta0", True), ("initial", "qd", 1): ("vy0", True),
    ("goal", "q", 1): ("y_d", True), ("goal", "qd", 2): ("omega_d", True),
    ("penalty", "twin_eps"): ("twin_eps", True), ("obstacles", 0, "y"): ("obstacle_y[1]", True),
    ("links", 2, "length"): ("arm_length", False),
}


def _dotted(path: tuple) -> str:
    out = ""
    for key in path:
        out += f"[{key}]" if isinstance(key, int) else (f".{key}" if out else key)
    return out


@pytest.mark.parametrize("path", list(FIELDS), ids=[_dotted(p) for p in FIELDS])
def test_the_scenario_accepts_exactly_the_fmu_s_range(path):
    """At the FMU's declared bound the scenario loads; one ulp beyond, it is refused naming the
    field, the FMU and the range (the scenario has no copy of the ranges to disagree with).
    Masses, lengths, gains and f_max must also be > 0: the model's rule, not a range."""
    variable, zero_ok = FIELDS[path]
    lo, hi = declared(variable)
    assert math.isfinite(hi), f"{variable} has no declared max"
    edges = [(hi, math.nextafter(hi, math.inf))]
    if zero_ok and math.isfinite(lo):
        edges.append((lo, math.nextafter(lo, -math.inf)))
    for bound, beyond in edges:
        parse_scenario(with_value(path, bound), "edge.toml")
        with pytest.raises(ScenarioError) as info:
            parse_scenario(with_value(path, beyond), "edge.toml")
        message = str(info.value)
        assert message.startswith(f"edge.toml: {_dotted(path)}"), message
        if bound == hi:   # no max is repeated in the parser: this refusal is the FMU's
            assert "PPRSCTM.fmu refuses it" in message and "outside its range" in message, message


@pytest.mark.parametrize("path, value, words", [
    (("robot", "m_x"), 1e308, ["robot.m_x", "outside its range"]),
    (("controller", "Kp"), [8.0, 1e308, 15.0], ["controller.Kp[1]", "outside its range"]),
    (("initial", "q"), [0.5, 1e308, 1.0], ["initial.q[1]", "outside its range"]),
    (("time",), {"t_end": 3.2, "sample_period": 0.01, "integrator_step": 5e-7},
     ["time.integrator_step", "step_size", "[1e-06, 1]"]),
    (("links", 0, "width"), 5000.0, ["links[0]", "semi-axis b", "ellipse_b[1]"]),
    (("penalty", "margin"), 2000.0, ["links[0]", "ellipse_a[1]"]),
    (("weights", "w"), [1e300, 1, 1, 1, 1, 1], ["weights.w[0]", "in [0, 1e+12]"]),
    (("penalty", "zeta"), 1e13, ["penalty.zeta", "in [0, 1e+12]"]),
])
def test_values_no_run_can_use_are_refused_naming_the_field(path, value, words):
    data = with_value(path, value)
    data["weights"]["switch_sample"] = 1
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "bad.toml")
    for w in words:
        assert w in str(info.value), str(info.value)


def _stiff(population: int = 6) -> dict:
    """Gains and a force limit within the FMU's ranges, but too stiff for the 0.01 s step: every
    candidate's state overflows within 0.05 s."""
    data = case1_dict()
    data["controller"] |= {"Kp": [1e3] * 3, "Kv": [1e3] * 3, "f_max": 1e6}
    data["ga"] |= {"population": population, "elite": 1, "generations": 50}
    return data


def test_a_run_whose_every_candidate_fails_stops_after_generation_0(tmp_path):
    scenario = parse_scenario(_stiff(), "stiff.toml")
    t0 = time.perf_counter()
    with pytest.raises(AllCandidatesFailed) as info:
        run_ga(scenario, workers=1, checkpoint=tmp_path / "checkpoint.pkl", profile="paper")
    assert time.perf_counter() - t0 < 60   # 50 generations of failures would be far longer
    message = str(info.value)
    assert "stiff.toml" in message and "every one of the 6 candidates of generation 0 failed" in message
    assert "non-finite" in message   # the FMU's reason
    assert not (tmp_path / "checkpoint.pkl").exists()   # nothing to resume


@pytest.mark.parametrize("command", [["run", "--workers", "1"], ["run", "--workers", "2"],
                                     ["simulate", "--law", "all"], ["simulate", "--law", "2"]])
def test_the_cli_says_so_with_exit_2_and_leaves_no_folder(tmp_path, capsys, command):
    path = tmp_path / "stiff.toml"
    path.write_text(tomli_w.dumps(_stiff()))
    out = tmp_path / "out"
    status = main([command[0], str(path), *command[1:], "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and "Traceback" not in "\n".join(err), err
    assert "non-finite" in err[-1], err
    assert not out.exists()


# ------------------------------------------------------------------- item 8: long horizons

@pytest.mark.parametrize("t_end, period, step, words", [
    (1e6, 0.01, 0.01, ["time.t_end", "sample instants"]),
    (2e4, 0.01, 0.01, ["time.t_end", "2,000,000 sample instants"]),
    (1e4, 0.1, 0.0005, ["time.t_end", "RK4 steps"]),
])
def test_a_horizon_that_cannot_finish_is_refused_saying_why(t_end, period, step, words):
    data = case1_dict()
    data["time"] = {"t_end": t_end, "sample_period": period, "integrator_step": step}
    data["weights"]["switch_sample"] = 1
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "long.toml")
    for w in words:
        assert w in str(info.value), str(info.value)


@pytest.mark.parametrize("chunk", [50, 333, 1000])
@pytest.mark.parametrize("case", ["case1", "case2"])
def test_a_long_candidate_in_pieces_is_bit_for_bit_one_call(monkeypatch, case, chunk):
    """The C master runs a candidate of more than MASTER_CHUNK_STEPS steps in pieces cut at
    sample instants: eq. (30), its terms and the final state are identical.  The twin's RK4 grid
    (twice the step, cut only at communication points) follows the pieces, so its deviation is
    another estimate: the same for the converged law-3 hold, and above the ranking's limit either
    way for the random sequences, whose twins end metres off."""
    scenario = load_scenario(ROOT / "scenarios" / f"{case}.toml")
    rng = np.random.default_rng(7)
    genes = [rng.integers(0, 4, scenario.gene_count) for _ in range(4)] + [np.full(scenario.gene_count, 3)]
    with Evaluator(scenario) as ev:
        whole = [ev.evaluate(g) for g in genes]
    monkeypatch.setattr(evaluation, "MASTER_CHUNK_STEPS", chunk)
    with Evaluator(scenario) as ev:
        times, laws = evaluation.switch_points(genes[0], scenario.gene_duration)
        assert len(ev._pieces(np.append(times, scenario.timing.t_end), laws)) >= 3200 // chunk
        pieces = [ev.evaluate(g) for g in genes]
    assert [dataclasses.replace(e, sensitivity=None) for e in pieces] == \
        [dataclasses.replace(e, sensitivity=None) for e in whole]
    assert pieces[-1].sensitivity == pytest.approx(whole[-1].sensitivity, rel=1e-2)
    assert all(p.sensitivity > SENSITIVITY_LIMIT and w.sensitivity > SENSITIVITY_LIMIT
               for p, w in zip(pieces[:-1], whole[:-1]))


def _long_scenario(tmp_path: Path, t_end: float, population: int) -> Path:
    data = case1_dict()
    data["time"]["t_end"] = t_end
    data["weights"]["switch_sample"] = 2
    data["ga"] |= {"population": population, "elite": 1, "checkpoint_every": 1}
    path = tmp_path / "long.toml"
    path.write_text(tomli_w.dumps(data))
    return path


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_signal_is_answered_while_long_candidates_run(tmp_path, workers):
    """4,000 s candidates (400,000 RK4 steps, about 0.2 s each; a generation of 60 takes seconds):
    SIGTERM during generation 1 ends the run soon after, not at the generation's end, with the
    checkpoint of generation 0 and the resume command. Without prefix reuse, so that generation
    1 takes as long as generation 0, well beyond the 1 s a signal waits for a generation to end
    (with reuse, generation 1 of 2,000 s candidates ended within that second on 2 workers, and
    was kept, as it should be)."""
    path = _long_scenario(tmp_path, 4000.0, 60)
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "sctm_cosim.cli", "run", str(path), "--workers", workers,
                          "--profile", "paper", "--no-prefix-reuse", "--out", str(out)], cwd=tmp_path,
                         stderr=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        deadline = time.monotonic() + 300
        while not (out / "checkpoint.pkl").exists():   # generation 0 is complete
            assert p.poll() is None and time.monotonic() < deadline, p.stderr.read() if p.poll() is not None else ""
            time.sleep(0.05)
        first = (out / "checkpoint.pkl").stat().st_mtime_ns
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, err
    assert "resume with: sctm-cosim run" in err and "SIGTERM received" in err, err
    assert (out / "checkpoint.pkl").stat().st_mtime_ns == first   # generation 1 was abandoned
    from sctm_cosim.checkpoint import read_checkpoint

    assert read_checkpoint(out / "checkpoint.pkl").generation == 0


def test_simulate_streams_a_long_trajectory(tmp_path, monkeypatch):
    """trajectory.csv is written in chunks (whatever their size, the same bytes) and read back
    with numpy's parser: a long run's rows are never Python lists."""
    scenario = load_scenario(CASE1)
    scenario = scenario.with_overrides(timing=dataclasses.replace(scenario.timing, t_end=320.0),
                                       weights=dataclasses.replace(scenario.weights, switch_sample=3200))
    genes = np.random.default_rng(3).integers(1, 4, scenario.gene_count)
    with Evaluator(scenario) as ev:
        ev_result, tr = ev.evaluate(genes), ev.simulate(genes)
    texts = [b"".join(results._trajectory_csv(tr, rows_per_chunk=n)) for n in (1, 7, 10_000, 10**9)]
    assert all(t == texts[0] for t in texts[1:])
    assert texts[0].count(b"\n") == len(tr.time) + 1
    folder = results.new_run_dir(tmp_path, "long")
    from sctm_cosim.geometry import clearance

    results.write_run(folder, scenario, genes, ev_result, tr, None, {}, clearance(tr.time, tr.states, scenario))
    back = results.read_run(folder).trajectory
    np.testing.assert_array_equal(back.states, tr.states)
    np.testing.assert_array_equal(back.law, tr.law)
    np.testing.assert_array_equal(back.sample, tr.sample)
    assert np.array_equal(tr.states[-1], np.asarray(ev_result.final_state))   # simulate = evaluate, bit for bit


# ------------------------------------------------------------------- item 11: geometry far out

@pytest.mark.parametrize("x, y, theta", [(0.5, 0.5, 1.0), (999.0, -999.0, 0.7), (-700.0, 850.0, -2.9),
                                         (999.5, 999.5, 3.1)])
def test_the_penalty_is_exact_anywhere_within_the_fmu_s_ranges(sctm, x, y, theta):
    """Obstacle centres placed 1e-8 (relative) inside and outside the arm's ellipse by
    construction, at poses up to the FMU's range: PPRSCTM's penalty counts exactly those inside.
    (Eq. (29) expanded into A x^2 + ... + F loses the side of such a point 1 km out: its terms
    grow with (|xc| / b)^2 and cancel.)"""
    a, b, length = 0.34, 0.012, 0.4
    xc, yc = x + length / 2 * math.cos(theta), y + length / 2 * math.sin(theta)
    rng = np.random.default_rng(11)
    for phi in rng.uniform(0, 2 * math.pi, 12):
        for scale, inside in ((1 - 1e-8, True), (1 + 1e-8, False)):
            u, v = a * scale * math.cos(phi), b * scale * math.sin(phi)
            ox = xc + u * math.cos(theta) - v * math.sin(theta)
            oy = yc + u * math.sin(theta) + v * math.cos(theta)
            values = {"x0": x, "y0": y, "theta0": theta, "controller": 0, "n_obstacles": 1,
                      "obstacle_x[1]": ox, "obstacle_y[1]": oy, "arm_length": length,
                      "ellipse_a[3]": a, "ellipse_b[3]": b, "check_link[3]": True,
                      "check_link[1]": False, "check_link[2]": False}
            with sctm.instantiate() as inst:
                inst.ok_setup(values)
                inst.ok(inst.do_step(0.0, 0.05), "doStep")
                penalised, samples = inst.get(["penalised_samples", "sample_count"])
            assert samples == 5
            assert penalised == (5 if inside else 0), (phi, scale)


# ------------------------------------------------------------------- item 11: the process group

def test_sigterm_to_the_whole_process_group_leaves_no_unpacked_fmu(tmp_path):
    """A terminal or service manager signals every process of the run at once: the workers and
    the forkserver ignore it, the master stops the run with its checkpoint, and every unpacked
    FMU is removed (before: both workers' were left, every time)."""
    from cli_helpers import write_small_scenario

    small = write_small_scenario(tmp_path)
    data = tomllib.loads(small.read_text())
    data["ga"]["generations"] = 5000
    small.write_text(tomli_w.dumps(data))
    for attempt in range(3):
        tmp = tmp_path / f"tmp{attempt}"
        tmp.mkdir()
        out = tmp_path / f"run{attempt}"
        p = subprocess.Popen([sys.executable, "-m", "sctm_cosim.cli", "run", str(small), "--workers", "2",
                              "--no-plots", "--out", str(out)], cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True,
                             env={**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp)})
        try:
            deadline = time.monotonic() + 120
            while not (out / "checkpoint.pkl").exists():
                assert p.poll() is None and time.monotonic() < deadline
                time.sleep(0.05)
            time.sleep(0.2 * attempt)
            os.killpg(p.pid, signal.SIGTERM)
            _, err = p.communicate(timeout=60)
        finally:
            p.kill()
        assert p.returncode == 130, err
        assert "Traceback" not in err and "resume with: sctm-cosim run" in err, err
        assert list(tmp.iterdir()) == [], list(tmp.iterdir())


def test_a_killed_worker_s_unpacked_fmu_is_removed_by_the_pool(tmp_path, monkeypatch):
    """SIGKILL leaves a worker no chance to clean up: its unpacked FMU is under the pool's scratch
    folder, which the pool removes when it rebuilds and when it closes."""
    import tempfile as tempfile_module

    from sctm_cosim.backends import make_mapper

    monkeypatch.setattr(tempfile_module, "tempdir", str(tmp_path))   # the master's scratch goes here
    from cli_helpers import write_small_scenario

    (tmp_path / "s").mkdir()
    scenario = load_scenario(write_small_scenario(tmp_path / "s"))
    genes = [np.random.default_rng(i).integers(1, 4, scenario.gene_count) for i in range(40)]
    with make_mapper(scenario, workers=2) as pool:
        scratch = Path(pool._scratch)
        assert scratch.parent == tmp_path and sorted(p.name for p in scratch.iterdir()) == sorted(
            str(pid) for pid in pool.pids())
        victim = pool.pids()[0]
        os.kill(victim, signal.SIGKILL)
        time.sleep(0.2)
        expected = pool(genes)
        assert not (scratch / str(victim)).exists()   # removed when the pool rebuilt
        assert len(list(scratch.iterdir())) == 2
    assert not scratch.exists()
    assert [p.name for p in tmp_path.iterdir() if not p.name.startswith("pymp-")] == ["s"]   # multiprocessing's own
    with make_mapper(scenario) as serial:
        assert serial(genes) == expected
