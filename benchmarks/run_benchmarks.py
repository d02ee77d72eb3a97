"""Measure evaluation throughput side by side and write docs/BENCHMARKS.md.

Compares, interleaved in one run (the machines are shared and noisy, so
medians and ratios count, not absolute seconds):
  1. the native limit: the same C model, controller and fitness, no FMI;
  2. our path: sctm_cosim.Evaluator.evaluate through fmpy (C master loop),
     and the same with the Python master loop;
  3. what a new user would write: fmpy.simulate_fmu with the sequence as an
     input table, the fitness computed from the sampled outputs;
  4. GA throughput with 1 and 2 worker processes and a local Dask cluster;
  5. resident memory before and after many evaluations in one process.
It first checks that 1, 2 and 3 give the same fitness for the same candidates.

    python benchmarks/run_benchmarks.py            # everything (~5 min)
    python benchmarks/run_benchmarks.py --quick    # a smoke run (~1 min)
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))   # the numpy reference fitness

from native import NativeEvaluator  # noqa: E402
from numpy_fitness import reference_fitness  # noqa: E402

from sctm_cosim.evaluation import Evaluator, fmu_start_values, switch_points  # noqa: E402
from sctm_cosim.fmus import fmu_path  # noqa: E402
from sctm_cosim.scenario import Scenario, load_scenario  # noqa: E402

ROOT = HERE.parent
STATES = ["x", "y", "theta", "vx", "vy", "omega"]


def candidates(scenario: Scenario, n: int, seed: int) -> list[np.ndarray]:
    """Half random sequences (many switches), half of a few long runs."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        if i % 2 == 0:
            out.append(rng.integers(1, 4, scenario.gene_count))
        else:
            k = int(rng.integers(2, 8))
            cuts = np.sort(rng.choice(np.arange(1, scenario.gene_count), k - 1, replace=False))
            laws = rng.choice([1, 3], k)          # no long law-2 runs near theta = 0: they run away
            g = np.repeat(laws, np.diff(np.r_[0, cuts, scenario.gene_count]))
            out.append(g)
    return out


class SimulateFMU:
    """The straightforward way: fmpy.simulate_fmu with an input table.

    ``prepared=False`` is the call a new user writes (fmpy's documentation): the .fmu path,
    so fmpy unzips it and reads its modelDescription.xml on every call.  ``prepared=True``
    unzips and reads it once and passes both in: the fastest use of simulate_fmu."""

    def __init__(self, scenario: Scenario, prepared: bool = True) -> None:
        from fmpy import extract, read_model_description

        self.s = scenario
        path = str(fmu_path("PPRSCTM"))
        if prepared:
            self.md = read_model_description(path)
            self.target = extract(path)
        else:
            self.md, self.target = None, path
        self.start = fmu_start_values(scenario)
        self.sample_times = np.arange(1, scenario.timing.n_samples + 1) * scenario.timing.sample_period

    def evaluate(self, genes: np.ndarray) -> float:
        from fmpy import simulate_fmu

        times, laws = switch_points(np.asarray(genes), self.s.gene_duration)
        table = np.array(list(zip(times, laws)), dtype=[("time", np.float64), ("controller", np.int32)])
        r = simulate_fmu(self.target, model_description=self.md, stop_time=self.s.timing.t_end,
                         output_interval=self.s.timing.sample_period, input=table,
                         start_values=self.start, output=STATES)
        keep = np.isin(np.round(r["time"], 9), np.round(self.sample_times, 9))
        states = np.column_stack([r[n] for n in STATES])[keep]
        return reference_fitness(states, self.s)["total"]


def time_per_eval(fn, genes: list[np.ndarray]) -> float:
    t = time.perf_counter()
    for g in genes:
        fn(g)
    return (time.perf_counter() - t) / len(genes)


def check_agreement(scenario: Scenario, genes: list[np.ndarray]) -> dict:
    nat, ev, evp, sim = NativeEvaluator(scenario), Evaluator(scenario, prefix_reuse=False), \
        Evaluator(scenario, master="python"), \
        SimulateFMU(scenario)
    worst_sim = 0.0
    for g in genes:
        a, b, c = nat.evaluate(g)[0], ev.evaluate(g).total, evp.evaluate(g).total
        if not (a == b == c):
            raise SystemExit(f"fitness disagrees: native {a!r}, evaluator {b!r}, python master {c!r}")
    plain = SimulateFMU(scenario, prepared=False)
    for i, g in enumerate(genes[:4]):
        b, d = ev.evaluate(g).total, (plain if i == 0 else sim).evaluate(g)
        worst_sim = max(worst_sim, abs(b - d) / abs(b))
        if worst_sim > 1e-9:
            raise SystemExit(f"simulate_fmu fitness {d!r} differs from the evaluator's {b!r}")
    ev.close()
    evp.close()
    return {"candidates": len(genes), "simulate_fmu_rel_diff": worst_sim}


ROBUSTNESS = {"det_guard": 0.22, "swing_guard": 50.0, "twin_eps": 1e-6}
"""The robustness measures measured in docs/FIDELITY.md, where a scenario sets none."""


def with_robustness(scenario: Scenario) -> Scenario:
    """``scenario`` with its robustness measures, or ROBUSTNESS where it has none."""
    if scenario.penalty.twin_eps > 0:
        return scenario
    return scenario.with_overrides(penalty=dataclasses.replace(scenario.penalty, **ROBUSTNESS))


def _met(ok: bool) -> str:
    return "" if ok else ": not met"


def bench_evaluation(scenario: Scenario, genes: list[np.ndarray], rounds: int) -> dict:
    """Per-candidate time of each path on ``scenario`` without its robustness measures (the native
    driver has none), and of the Evaluator with them (as ``scenario`` sets them, else as
    ROBUSTNESS) and with the exact law and the clip: what each costs."""
    robust, scenario = with_robustness(scenario), scenario.without_robustness()
    exact = Evaluator(scenario.with_exact_law(), prefix_reuse=False)
    nat, ev, evp, sim = NativeEvaluator(scenario), Evaluator(scenario, prefix_reuse=False), \
        Evaluator(scenario, master="python"), \
        SimulateFMU(scenario)
    evr = Evaluator(robust, prefix_reuse=False)
    plain = SimulateFMU(scenario, prepared=False)
    res: dict[str, list[float]] = {"native": [], "evaluator": [], "evaluator_exact": [], "evaluator_robust": [],
                                   "evaluator_python_master": [], "simulate_fmu": [], "simulate_fmu_file": []}
    for _ in range(rounds):   # interleaved: every round measures every method
        res["native"].append(time_per_eval(nat.evaluate, genes))
        res["evaluator"].append(time_per_eval(ev.evaluate, genes))
        res["evaluator_exact"].append(time_per_eval(exact.evaluate, genes))
        res["evaluator_robust"].append(time_per_eval(evr.evaluate, genes))
        res["evaluator_python_master"].append(time_per_eval(evp.evaluate, genes))
        res["simulate_fmu"].append(time_per_eval(sim.evaluate, genes[:2]))
        res["simulate_fmu_file"].append(time_per_eval(plain.evaluate, genes[:2]))
    for e in (ev, evr, evp, exact):
        e.close()
    return {k: statistics.median(v) for k, v in res.items()} | {"rounds": rounds}


def bench_ga(scenario: Scenario, generations: int, rounds: int, profile: str) -> tuple[dict, dict]:
    """Generations per second in steady state (median of the logbook's per-generation wall
    times, after the first two), over the whole call including the workers' start-up, and
    the master process's CPU time per generation (over the whole call); and the ratios of
    the steady rates within each round (its configurations run back to back, so a slow
    stretch of the machine hits them alike), as (median, lowest, highest) over the rounds.
    Each round also times 720 candidates on 1 and 2 pool workers (``bench_scaling``): what
    two processes give on this machine at that time, to read the GA's scaling against."""
    from sctm_cosim.ga import run_ga

    ceiling: list[float] = []

    configs = {"1 worker": {"workers": 1}, "2 workers": {"workers": 2},
               "Dask, 2 workers": {"workers": 1, "dask_local_workers": 2}}
    out: dict[str, dict[str, list[float]]] = {k: {"steady": [], "whole": [], "master_cpu": []} for k in configs}
    for _ in range(rounds):
        pair = bench_scaling(scenario, 1)
        ceiling.append(pair["1 worker"] / pair["2 workers"])
        for name, kw in configs.items():
            t, c = time.perf_counter(), time.process_time()
            r = run_ga(scenario, generations=generations, seed=1, profile=profile, **kw)
            out[name]["whole"].append(r.generations / (time.perf_counter() - t))
            out[name]["master_cpu"].append((time.process_time() - c) / r.generations)
            walls = [row["wall"] for row in r.logbook if row.get("phase", "ga") == "ga"][2:]
            out[name]["steady"].append(1.0 / statistics.median(walls))
    steady = {k: d["steady"] for k, d in out.items()}
    pairs = {"2 workers / 1 worker": ("2 workers", "1 worker"),
             "Dask / 1 worker": ("Dask, 2 workers", "1 worker"),
             "Dask / 2 workers": ("Dask, 2 workers", "2 workers")}
    ratios = {}
    for name, (a, b) in pairs.items():
        r = [x / y for x, y in zip(steady[a], steady[b])]
        ratios[name] = (statistics.median(r), min(r), max(r))
    r = [g / c for g, c in zip((x / y for x, y in zip(steady["2 workers"], steady["1 worker"])), ceiling)]
    ratios["2 workers / 1 worker, of the ceiling"] = (statistics.median(r), min(r), max(r))
    ratios["ceiling"] = (statistics.median(ceiling), min(ceiling), max(ceiling))
    return {k: {m: statistics.median(v) for m, v in d.items()} for k, d in out.items()}, ratios


def _time_mappers(scenario: Scenario, genes: list[np.ndarray], configs: dict[str, dict], rounds: int) -> dict:
    """Median seconds of one ``mapper(genes)`` call per configuration of ``make_mapper``.  Each
    round opens each mapper in turn (warm-up call, then the timed one), so that a noisy stretch
    of the machine hits them alike and no idle cluster runs beside another back-end's
    measurement (a local Dask cluster's processes keep their event loops going: measured
    beside it, the pool lost 10 %)."""
    from sctm_cosim.backends import make_mapper

    times: dict[str, list[float]] = {k: [] for k in configs}
    for _ in range(rounds):
        for name, kw in configs.items():
            with make_mapper(scenario, prefix_reuse=False, **kw) as mapper:   # each candidate from t = 0
                mapper(genes[:20])   # warm up
                t = time.perf_counter()
                mapper(genes)
                times[name].append(time.perf_counter() - t)
    return {k: statistics.median(v) for k, v in times.items()}


def bench_mappers(scenario: Scenario, rounds: int) -> dict:
    """One batch of 90 candidates (a generation's children) through each mapper, without
    the GA: how far the evaluation back-ends themselves scale."""
    return _time_mappers(scenario, candidates(scenario, 90, seed=3),
                         {"1 worker": {"workers": 1}, "2 workers": {"workers": 2},
                          "Dask, 2 workers": {"dask_local_workers": 2}}, rounds)


def bench_scaling(scenario: Scenario, rounds: int) -> dict:
    """1 against 2 pool workers on 720 candidates in one call: the per-call costs shared
    out, what two processes evaluating side by side give on this machine (the ceiling of
    any parallel GA here)."""
    return _time_mappers(scenario, candidates(scenario, 720, seed=4),
                         {"1 worker": {"workers": 1}, "2 workers": {"workers": 2}}, rounds)


def bench_full_run(scenario: Scenario) -> dict:
    """The full run (the scenario's 100 x 350) with 2 workers, for both profiles."""
    from sctm_cosim.ga import run_ga

    out = {}
    for profile in ("paper", "sctm"):
        t = time.perf_counter()
        r = run_ga(scenario, workers=2, profile=profile)
        out[profile] = {"wall_s": time.perf_counter() - t, "generations": r.generations,
                        "evaluations": r.evaluations, "best": r.best.total}
    return out


def bench_memory(scenario: Scenario, n: int) -> dict:
    import psutil

    proc = psutil.Process()
    ev = Evaluator(scenario, prefix_reuse=False)   # every evaluation a whole run (reuse: bench_reuse_memory)
    genes = candidates(scenario, 50, seed=7)
    for g in genes:   # warm up: first-time allocations are not growth
        ev.evaluate(g)
    gc.collect()
    rss0, fds0 = proc.memory_info().rss, proc.num_fds()
    t = time.perf_counter()
    for i in range(n):
        ev.evaluate(genes[i % len(genes)])
    wall = time.perf_counter() - t
    gc.collect()
    rss1, fds1 = proc.memory_info().rss, proc.num_fds()
    ev.close()
    return {"evaluations": n, "rss_before_mb": rss0 / 2**20, "rss_after_mb": rss1 / 2**20,
            "growth_mb": (rss1 - rss0) / 2**20, "fds_before": fds0, "fds_after": fds1, "wall_s": wall}


def bench_reuse_memory(scenario: Scenario, n: int) -> dict:
    """Resident growth of one Evaluator with prefix reuse over ``n`` distinct random candidates
    (25 kept states each: the store fills to its capacity, then evicts), in a fresh process: in
    this one the allocator would hand back memory the earlier benchmarks freed."""
    import json
    import subprocess

    code = (f"import sys, json; sys.path.insert(0, {str(HERE)!r}); import run_benchmarks as rb; "
            f"from sctm_cosim.scenario import load_scenario; "
            f"print(json.dumps(rb._reuse_memory(load_scenario({scenario.source!r}), {n})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return dict(json.loads(out.stdout.splitlines()[-1]))


def _reuse_memory(scenario: Scenario, n: int) -> dict:
    import psutil

    proc = psutil.Process()
    ev = Evaluator(scenario)
    rng = np.random.default_rng(9)
    ev.evaluate(rng.integers(1, 4, scenario.gene_count))
    gc.collect()
    rss0 = proc.memory_info().rss
    for _ in range(n):
        ev.evaluate(rng.integers(1, 4, scenario.gene_count))
    gc.collect()
    rss1 = proc.memory_info().rss
    kept = len(ev.prefix) if ev.prefix is not None else 0
    ev.close()
    return {"evaluations": n, "kept": kept, "growth_mb": (rss1 - rss0) / 2**20}


CHOICES_HEADING = "## Measurements behind implementation choices"
"""docs/BENCHMARKS.md's last section: one-off measurements, kept by hand, that a rerun leaves as it is."""
KEPT_HEADINGS = ("## Prefix reuse", CHOICES_HEADING)
"""Where the sections this script does not write begin (``prefix_reuse.py`` writes the first)."""


def write_report(path: Path, info: dict) -> None:
    e, agree = info["evaluation"], info["agreement"]
    nat = e["native"]
    lines = [
        "# Benchmarks",
        "",
        f"Generated by `python benchmarks/run_benchmarks.py{' --quick' if info['quick'] else ''}` on "
        f"{info['date']} ({info['machine']}). The machine is shared and noisy: each number is the median "
        f"of {e['rounds']} interleaved rounds, and the ratios are what to read.",
        "",
        f"Scenario `{info['scenario']}` (t_N = 32 s, 0.01 s samples, 1000 genes). The {agree['candidates']} "
        "candidates are half random sequences (about 670 switches each) and half a few long runs.",
        "",
        "## Same fitness",
        "",
        "The native driver, `Evaluator.evaluate` (C and Python master loops) give bit-identical fitness for "
        f"every candidate; `fmpy.simulate_fmu` agrees to a relative {agree['simulate_fmu_rel_diff']:.1e} "
        "(its sums are computed in numpy, in another order).",
        "",
        "## Evaluation",
        "",
        "| path | ms per candidate | evaluations/s | relative to the native limit |",
        "|---|---|---|---|",
    ]
    names = {"native": "native limit (C, no FMI)", "evaluator": "`Evaluator.evaluate` (fmpy, C master loop)",
             "evaluator_exact": "the same with the exact law of eq. (6) and the clip (`dls_lambda = [0, 0, 0]`, "
                                "`smooth_limit = false`)",
             "evaluator_robust": "the same with the robustness measures (twin 1e-6, fragile-use watch 0.22, 50 N)",
             "evaluator_python_master": "`Evaluator(master='python')` (fmpy, Python loop)",
             "simulate_fmu": "`fmpy.simulate_fmu` + input table, FMU unzipped once",
             "simulate_fmu_file": "`fmpy.simulate_fmu('PPRSCTM.fmu', ...)` + input table, as a new user writes it"}
    for k, label in names.items():
        lines.append(f"| {label} | {e[k] * 1e3:.3f} | {1 / e[k]:.0f} | {nat / e[k]:.3f} |")
    lines += [
        "",
        f"Our path is **{nat / e['evaluator']:.2f}** of the native limit (target >= 0.4) and "
        f"**{e['simulate_fmu_file'] / e['evaluator']:.0f} times** faster than `simulate_fmu` called as a new user "
        f"writes it, on the .fmu file (target >= 100{_met(e['simulate_fmu_file'] / e['evaluator'] >= 100)}; with the "
        f"exact law, whose evaluation is cheaper while `simulate_fmu`'s cost is mostly its Python loop, "
        f"{e['simulate_fmu_file'] / e['evaluator_exact']:.0f} times); **{e['simulate_fmu'] / e['evaluator']:.0f} times** "
        "faster than `simulate_fmu` given the unzipped FMU and its model description, which saves it the "
        "unzipping and the XML parsing on every call. What remains there is fmpy's Python loop: one "
        "`fmi2DoStep`, input and output exchange per 0.01 s output interval, 3200 a candidate. "
        f"The native limit itself, no FMI at all, is {e['simulate_fmu_file'] / nat:.0f} times faster than "
        "the first. Both use the laws in their inverse-dynamics form (README, \"Equations and choices\"), "
        "which made the native limit 1.6 times faster than forming M^-1 and Mc as eq. (6) reads.",
        "",
        "The first rows evaluate the scenario as shipped: the smooth closed loop (damped least squares at "
        "every state and the smooth force limit, docs/FIDELITY.md), which costs "
        f"**{e['evaluator'] / e['evaluator_exact']:.2f} times** the exact law with the clip, and without "
        "`[penalty]` robustness measures, as the native driver does; with them (the twin at twice the step "
        f"and the fragile-use watch) a candidate costs **{e['evaluator_robust'] / e['evaluator']:.2f} "
        "times** as much.",
        "",
    ]
    if "ga" in info:
        lines += ["## GA throughput", "",
                  f"`run_ga` on the scenario, population 100, {info['ga_generations']} generations, for the "
                  "paper's GA (profile `paper`) and the default (`sctm`, its GA generations). Steady state: the "
                  "median of the logbook's per-generation wall time after the first two generations; whole call: "
                  "including the start-up of the workers or the cluster; master CPU: the CPU time of the process "
                  "that runs the GA, per generation (with 1 worker it evaluates too). Each round runs the three "
                  "configurations back to back; the table gives the median over the rounds, and the relative "
                  "column the median of each round's own ratio.", "",
                  "| profile | configuration | generations/s, steady | relative to 1 worker | "
                  "generations/s, whole call | master CPU per generation [ms] |",
                  "|---|---|---|---|---|---|"]
        for profile, ga in info["ga"].items():
            rel = info["ga_ratios"][profile]
            relative = {"1 worker": 1.0, "2 workers": rel["2 workers / 1 worker"][0],
                        "Dask, 2 workers": rel["Dask / 1 worker"][0]}
            for k, v in ga.items():
                lines.append(f"| `{profile}` | {k} | {v['steady']:.2f} | {relative[k]:.2f} | "
                             f"{v['whole']:.2f} | {v['master_cpu'] * 1e3:.1f} |")
        m = info["mappers"]
        batch1, batch2 = m["1 worker"], m["2 workers"]

        def spread(profile: str, name: str) -> str:
            mid, lo, hi = info["ga_ratios"][profile][name]
            return f"{mid:.2f} (rounds: {lo:.2f} to {hi:.2f})"
        lines += ["", f"`paper`, 2 workers: **{spread('paper', '2 workers / 1 worker')}** times one worker (target "
                  f">= 1.8); the Dask cluster: **{spread('paper', 'Dask / 2 workers')}** of the process pool "
                  f"(target >= 0.8). In the same rounds, 2 pool workers evaluating 720 candidates were "
                  f"{spread('paper', 'ceiling')} times one (what this machine's two cores gave then), so the "
                  f"GA's 2 workers reached {spread('paper', '2 workers / 1 worker, of the ceiling')} of that."
                  + (f" `sctm`: {spread('sctm', '2 workers / 1 worker')} and {spread('sctm', 'Dask / 2 workers')}."
                     if "sctm" in info["ga_ratios"] else ""),
                  "",
                  "The back-ends alone, one batch of 90 candidates (median of the rounds): "
                  + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in m.items())
                  + f", so 2 workers are **{batch1 / batch2:.2f}x** one worker before the GA adds its own work.",
                  "",
                  f"A `paper` generation is 90 evaluations of {e['evaluator'] * 1e3:.2f} ms, about "
                  f"{batch1 * 1e3:.0f} ms in one process. The GA's own work (selection, variation, hall of fame, "
                  "statistics; the master CPU column less the evaluations, with 1 worker) is a few ms a "
                  "generation. Between two generations, while both workers wait, the master only selects the "
                  "elite (an argsort) and applies the next generation's draws (made beforehand, as index arrays): "
                  "about 0.1 ms. The rest (DEAP fitness, hall of fame, statistics, checkpoint state, the draws of "
                  "the generation after) runs while the next one is evaluated, and on 2 cores what the master does "
                  "then is taken from a worker. The pool's master writes a generation's chunks (each 1/4 of the rows left, down to 2 rows) into one "
                  "pipe from its own thread, and idle workers take them in turn. Dask evaluates through one actor "
                  "per worker, half a generation each (client to worker directly); each call's round trip through "
                  "Dask's event loops and the client's CPU are what it loses against the pool. Why this pool and "
                  "these Dask actors: see \"Back-end choices\" below.", ""]
    if "full" in info:
        f = info["full"]
        lines += ["## The full Case 1 run", "",
                  "100 x 350 (the paper's budget of evaluations) with 2 workers; target < 60 s.", "",
                  "| profile | wall time [s] | evaluations | best fitness (eq. 30) |", "|---|---|---|---|"]
        for profile, v in f.items():
            lines.append(f"| `{profile}` | **{v['wall_s']:.1f}** | {v['evaluations']} | {v['best']:.6g} |")
        lines.append("")
    if "memory" in info:
        m = info["memory"]
        lines += ["## Memory", "",
                  f"{m['evaluations']} evaluations in one process: resident size {m['rss_before_mb']:.1f} MB "
                  f"before, {m['rss_after_mb']:.1f} MB after (growth **{m['growth_mb']:.2f} MB**, target < 5 MB); "
                  f"open files {m['fds_before']} -> {m['fds_after']}.", ""]
        if "reuse_memory" in info:
            r = info["reuse_memory"]
            lines += [f"With prefix reuse, {r['evaluations']} distinct random candidates through one Evaluator "
                      f"keep {r['kept']} states (its capacity) and grow it by **{r['growth_mb']:.1f} MB**.", ""]
    lines += ["## Rerun", "", "```sh", "pip install '.[test]'", "python benchmarks/run_benchmarks.py",
              "```", "",
              "`--quick` runs fewer rounds, a shorter GA and fewer memory evaluations; `--no-full` skips the "
              "full Case 1 run.", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    kept = ""   # prefix_reuse.py's section and the hand-kept one at the end survive a rerun
    old = path.read_text() if path.exists() else ""
    at = [old.index(h) for h in KEPT_HEADINGS if h in old]
    if at:
        kept = "\n" + old[min(at):]
    path.write_text("\n".join(lines) + kept)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "case1.toml")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--no-full", action="store_true", help="skip the full 100 x 350 run")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "BENCHMARKS.md")
    a = p.parse_args()
    s = load_scenario(a.scenario)
    rounds = 3 if a.quick else 7
    genes = candidates(s, 10 if a.quick else 20, seed=1)
    info: dict = {"quick": a.quick, "scenario": s.name, "date": time.strftime("%Y-%m-%d"),
                  "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"}
    print("checking agreement ...", flush=True)
    info["agreement"] = check_agreement(s.without_robustness(), genes)
    print("evaluation ...", flush=True)
    info["evaluation"] = bench_evaluation(s, genes, rounds)
    print(info["evaluation"], flush=True)
    info["ga_generations"] = 6 if a.quick else 40
    print("mappers ...", flush=True)
    info["mappers"] = bench_mappers(s, 3 if a.quick else 9)
    print(info["mappers"], flush=True)
    print("GA throughput ...", flush=True)
    info["ga"], info["ga_ratios"] = {}, {}
    for profile in ("paper", "sctm"):
        info["ga"][profile], info["ga_ratios"][profile] = bench_ga(s, info["ga_generations"],
                                                                   1 if a.quick else 9, profile)
    print(info["ga"], info["ga_ratios"], flush=True)
    if not a.no_full and not a.quick:
        print("full Case 1 run ...", flush=True)
        info["full"] = bench_full_run(s)
        print(info["full"], flush=True)
    print("memory ...", flush=True)
    info["memory"] = bench_memory(s, 3000 if a.quick else 35000)
    info["reuse_memory"] = bench_reuse_memory(s, 300 if a.quick else 2000)
    print(info["memory"], info["reuse_memory"], flush=True)
    write_report(a.out, info)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
