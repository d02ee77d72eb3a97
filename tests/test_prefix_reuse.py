"""Prefix reuse (issue #14): a candidate started from a kept FMU state of a prefix it shares with
an earlier candidate gives bit for bit the evaluation it gets from t = 0, and a GA run gives the
same logbook, best sequence and fitness with reuse on and off, for every profile and both cases."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from cli_helpers import run_cli, write_small_scenario
from ga_helpers import same_result
from sctm_cosim.evaluation import Evaluator, run_starts
from sctm_cosim.ga import run_ga
from sctm_cosim.prefix import KeptState, PrefixSettings, PrefixStore
from sctm_cosim.scenario import Scenario


def lineage(n_genes: int, count: int, seed: int = 0) -> list[np.ndarray]:
    """Candidates as a GA makes them: one-point crossover children of a small population, each
    with one mutated gene, replacing a random member."""
    rng = np.random.default_rng(seed)
    pop = [rng.integers(1, 4, n_genes) for _ in range(8)]
    out = []
    for _ in range(count):
        a, b = pop[rng.integers(8)], pop[rng.integers(8)]
        cut = int(rng.integers(1, n_genes))
        child = np.r_[a[:cut], b[cut:]]
        child[rng.integers(n_genes)] = rng.integers(1, 4)
        out.append(child)
        pop[rng.integers(8)] = child
    return out


def both_ways(scenario: Scenario, candidates: list[np.ndarray], **kw) -> tuple[list, list]:
    with Evaluator(scenario, prefix_reuse=False, **kw) as off, Evaluator(scenario, **kw) as on:
        return [off.evaluate(g) for g in candidates], [on.evaluate(g) for g in candidates]


# -- the kept-state store ---------------------------------------------------------------------

def test_save_points_depend_only_on_the_prefix():
    rng = np.random.default_rng(3)
    store = PrefixStore(PrefixSettings(every=7), 200)
    for _ in range(50):
        g = rng.integers(1, 4, 200)
        h = g.copy()
        cut = int(rng.integers(1, 200))
        h[cut:] = rng.integers(1, 4, 200 - cut)
        sg, sh = run_starts(g), run_starts(h)
        jg, jh = sg[store.save_points(sg)], sh[store.save_points(sh)]
        assert np.array_equal(jg[jg < cut], jh[jh < cut])
        assert np.all(np.diff(jg) > 0) and np.all(jg > 0)
        # each is the first switch at or after a multiple of 7
        for j in jg:
            previous = sg[sg < j]
            assert previous[-1] < (j // 7) * 7 or j % 7 == 0


def test_the_store_keeps_at_most_capacity_and_evicts_the_least_recently_used():
    store = PrefixStore(PrefixSettings(every=1, capacity=2), 5)
    genes = bytes([1, 2, 3, 1, 2])
    assert store.add_all(genes, [KeptState(11, 1, ()), KeptState(12, 2, ())]) == []
    starts, points = np.arange(5), np.arange(1, 5)
    assert store.find(genes, starts, points) == (1, KeptState(12, 2, ()))   # the longest
    assert store.find(bytes([1, 2, 3]), np.arange(3), np.array([1])) == (0, KeptState(11, 1, ()))  # now the newest
    assert store.add_all(genes, [KeptState(13, 3, ())]) == [12]
    assert len(store) == 2 and sorted(store.clear()) == [11, 13] and len(store) == 0


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_bad_settings_are_refused(bad):
    with pytest.raises(ValueError, match="PrefixSettings.every must be a whole number >= 1"):
        PrefixSettings(every=bad)


# -- the Evaluator ----------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["case1", "case2"])
def test_reuse_gives_the_same_evaluations_bit_for_bit(name, request):
    scenario = request.getfixturevalue(name)
    candidates = lineage(scenario.gene_count, 120)
    off, on = both_ways(scenario, candidates)
    for a, b in zip(off, on):
        assert a == b and a.final_state == b.final_state   # every field but ``reused``, exactly
    assert all(e.reused == 0.0 for e in off)
    share = sum(e.reused for e in on) / (len(on) * scenario.timing.t_end)
    assert share > 0.2   # children share about half their parents' genes here


@pytest.mark.parametrize("finer", [5, 10])
def test_reuse_is_exact_at_the_convergence_checks_finer_steps(case1: Scenario, finer):
    """The step variants of the convergence check (h/5, h/10) evaluate with reuse too: the same
    evaluations there as from t = 0, so a result that is step-converged stays so with reuse."""
    timing = dataclasses.replace(case1.timing, integrator_step=case1.timing.integrator_step / finer)
    scenario = case1.with_overrides(timing=timing)
    off, on = both_ways(scenario, lineage(scenario.gene_count, 30, seed=finer))
    assert off == on and sum(e.reused for e in on) > 0


def test_reuse_is_exact_with_the_twin_guards_energy_and_dwell(case2_exact: Scenario):
    """The parts of the FMU state a cut could disturb: the twin's own steps, the fragile-use
    watch, the energy sums, the dwell time; and candidates that fail mid-run."""
    scenario = case2_exact.with_overrides(
        penalty=dataclasses.replace(case2_exact.penalty, twin_eps=1e-6, det_guard=0.22, swing_guard=50.0),
        min_dwell=0.1)
    candidates = lineage(scenario.gene_count, 60, seed=5)
    off, on = both_ways(scenario, candidates, energy=True)
    assert off == on
    assert any(e.fragile for e in off) and all(e.sensitivity is not None for e in off)
    assert sum(e.reused for e in on) > 0


def test_failed_candidates_keep_their_good_prefix(case1: Scenario):
    """A theta gain far too stiff for the step: law 1 (x, y) and 0 (off) run, a law that controls
    theta diverges.  Failing candidates give the same failure either way, and the states their
    prefixes of laws 0 and 1 kept serve the next candidates."""
    c = case1.controller
    stiff = case1.with_overrides(controller=dataclasses.replace(
        c, Kp=(*c.Kp[:2], 1e3), Kv=(*c.Kv[:2], 1e3), f_max=1e6))
    rng = np.random.default_rng(4)
    n = stiff.gene_count
    base = rng.integers(0, 2, n)
    candidates = [np.r_[base[:k], rng.integers(2, 4, n - k)] for k in rng.integers(100, n, 30).tolist()]
    off, on = both_ways(stiff, candidates)
    assert off == on
    assert sum(not e.ok for e in off) >= 20 and sum(e.reused > 0 for e in on) >= 10


def test_new_parameters_forget_the_kept_states(case1: Scenario):
    candidates = lineage(case1.gene_count, 20, seed=2)
    with Evaluator(case1) as ev:
        for g in candidates[:10]:
            ev.evaluate(g)
        fmu_values = ev.start_values | {"m": 2 * ev.start_values["m"]}
        ev.start_values = fmu_values
        heavier = [ev.evaluate(g) for g in candidates[10:]]
    with Evaluator(case1, prefix_reuse=False) as fresh:
        fresh.start_values = fmu_values
        assert heavier == [fresh.evaluate(g) for g in candidates[10:]]


def test_the_store_stays_within_its_capacity(case1: Scenario):
    with Evaluator(case1, prefix_reuse=PrefixSettings(every=10, capacity=50)) as ev:
        for g in lineage(case1.gene_count, 30):
            ev.evaluate(g)
            assert ev.prefix is not None and len(ev.prefix) <= 50


def test_the_python_master_does_not_reuse(case1: Scenario):
    with Evaluator(case1, master="python") as ev:
        assert ev.prefix is None
        assert all(ev.evaluate(g).reused == 0.0 for g in lineage(case1.gene_count, 3))


# -- whole runs ---------------------------------------------------------------------------------

def _budget(scenario: Scenario, population: int) -> Scenario:
    return scenario.with_overrides(ga=dataclasses.replace(scenario.ga, population=population, elite=2))


@pytest.mark.parametrize("name", ["case1", "case2"])
@pytest.mark.parametrize("profile,generations", [("paper", 3), ("sctm", 4), ("pareto", 2)])
def test_a_run_is_the_same_with_reuse_on_and_off(name, profile, generations, request):
    scenario = _budget(request.getfixturevalue(name), 16)
    off = run_ga(scenario, generations=generations, seed=3, profile=profile, prefix_reuse=False)
    on = run_ga(scenario, generations=generations, seed=3, profile=profile)
    same_result(off, on)
    assert off.reused_share == 0.0 and on.reused_share is not None and on.reused_share > 0.0


@pytest.mark.parametrize("backend", [{"workers": 2}, {"dask_local_workers": 2}], ids=["pool", "dask"])
def test_a_parallel_run_with_reuse_is_the_serial_run_without(case1: Scenario, backend):
    """Each worker keeps its own states; reuse being exact, where a candidate ran does not matter."""
    scenario = _budget(case1, 16)
    serial = run_ga(scenario, generations=3, seed=4, profile="sctm", prefix_reuse=False)
    parallel = run_ga(scenario, generations=3, seed=4, profile="sctm", **backend)
    same_result(serial, parallel)
    assert parallel.reused_share is not None and parallel.reused_share > 0.0


def test_the_summary_says_whether_reuse_was_on(tmp_path):
    scenario = write_small_scenario(tmp_path)
    for flag, out in (([], tmp_path / "on"), (["--no-prefix-reuse"], tmp_path / "off")):
        proc = run_cli("run", str(scenario), "--profile", "paper", "--generations", "2",
                       "--workers", "1", "--no-plots", "--out", str(out), *flag, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
    on = json.loads((tmp_path / "on" / "summary.json").read_text())
    off = json.loads((tmp_path / "off" / "summary.json").read_text())
    assert on["prefix_reuse"]["enabled"] is True and on["prefix_reuse"]["reused_share"] > 0.0
    assert off["prefix_reuse"] == {"enabled": False, "reused_share": 0.0}
    assert on["fitness"] == off["fitness"]
