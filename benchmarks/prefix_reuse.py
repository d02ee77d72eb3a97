"""Prefix reuse and cost curves (issue #14): full Case 1 runs with reuse on and off side by side,
the share of simulated time saved, whole runs against the native from-scratch limit, and how the
cost grows with genes, horizon and population.  Writes its section of docs/BENCHMARKS.md and
docs/figures/cost_curves.png.

    python benchmarks/prefix_reuse.py [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from native import NativeEvaluator  # noqa: E402
from run_benchmarks import CHOICES_HEADING, candidates, time_per_eval  # noqa: E402  (puts tests/ on the path)
from ga_helpers import rows  # noqa: E402

from sctm_cosim.evaluation import Evaluator, run_starts  # noqa: E402
from sctm_cosim.ga import GAResult, run_ga  # noqa: E402
from sctm_cosim.scenario import Scenario, load_scenario  # noqa: E402

ROOT = HERE.parent
REUSE_HEADING = "## Prefix reuse"
"""This script's section of docs/BENCHMARKS.md (run_benchmarks.py keeps it on a rerun)."""


def same_run(a: GAResult, b: GAResult) -> bool:
    """Same logbook (but wall), best sequence and fitness."""
    return rows(a) == rows(b) and np.array_equal(a.best_genes, b.best_genes) and a.best == b.best


def full_runs(scenario: Scenario, generations: int | None) -> dict:
    """Per profile and worker count: reuse off, then on, back to back, same seed."""
    out = {}
    for profile in ("paper", "sctm"):
        for workers in (1, 2):
            walls, results = {}, {}
            for reuse in (False, True):
                t = time.perf_counter()
                results[reuse] = run_ga(scenario, generations=generations, seed=1, profile=profile,
                                        workers=workers, prefix_reuse=reuse)
                walls[reuse] = time.perf_counter() - t
            on = results[True]
            out[(profile, workers)] = {"off_s": walls[False], "on_s": walls[True],
                                       "speedup": walls[False] / walls[True], "share": on.reused_share,
                                       "evaluations": on.evaluations, "same": same_run(results[False], on)}
            print(profile, workers, out[(profile, workers)], flush=True)
    return out


def run_candidates(scenario: Scenario, profile: str, generations: int | None) -> list[np.ndarray]:
    """Every candidate a serial run evaluates (the run is deterministic: the timed runs evaluate
    the same ones)."""
    seen: list[np.ndarray] = []
    evaluate = Evaluator.evaluate

    def logging_evaluate(self: Evaluator, genes):   # type: ignore[no-untyped-def]
        seen.append(np.array(genes, dtype=np.int8))
        return evaluate(self, genes)

    Evaluator.evaluate = logging_evaluate   # type: ignore[method-assign]
    try:
        run_ga(scenario, generations=generations, seed=1, profile=profile, workers=1)
    finally:
        Evaluator.evaluate = evaluate   # type: ignore[method-assign]
    return seen


def against_native(scenario: Scenario, generations: int | None, full: dict, sample: int) -> dict:
    """A whole serial run with reuse (evaluations/s, GA included) against the native driver
    evaluating a sample of the same run's candidates from t = 0."""
    out = {}
    native = NativeEvaluator(scenario)
    for profile in ("paper", "sctm"):
        genes = run_candidates(scenario, profile, generations)
        picked = [genes[i] for i in np.linspace(0, len(genes) - 1, min(sample, len(genes))).astype(int)]
        per_native = statistics.median(time_per_eval(native.evaluate, picked) for _ in range(3))
        run = full[(profile, 1)]
        per_run = run["on_s"] / run["evaluations"]
        out[profile] = {"native_ms": per_native * 1e3, "run_ms": per_run * 1e3, "ratio": per_native / per_run}
        print(profile, out[profile], flush=True)
    return out


def rk4_steps(scenario: Scenario, genes: np.ndarray) -> int:
    """RK4 steps of one candidate: the sample instants and the switches off them (each cuts a step)
    (integrator step = sample period in these scenarios)."""
    ts = scenario.timing.sample_period
    switches = run_starts(genes)[1:] * scenario.gene_duration
    off_grid = np.abs(switches / ts - np.round(switches / ts)) > 1e-9
    return int(scenario.timing.n_samples + np.count_nonzero(off_grid))


def per_candidate(scenario: Scenario, n: int, rounds: int) -> dict:
    """ms per candidate from t = 0 (Evaluator, reuse off; native) and the mean RK4 steps."""
    genes = candidates(scenario, n, seed=11)
    ev = Evaluator(scenario, prefix_reuse=False)
    nat = NativeEvaluator(scenario)
    times = {"evaluator": [], "native": []}
    for _ in range(rounds):
        times["evaluator"].append(time_per_eval(ev.evaluate, genes))
        times["native"].append(time_per_eval(nat.evaluate, genes))
    ev.close()
    return {k: statistics.median(v) * 1e3 for k, v in times.items()} | {
        "steps": float(np.mean([rk4_steps(scenario, g) for g in genes])),
        "samples": scenario.timing.n_samples}


def slope(x: list[float], y: list[float]) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def cost_curves(scenario: Scenario, quick: bool) -> dict:
    n, rounds = (6, 2) if quick else (20, 5)
    genes = {}
    for g in (100, 1000, 10000):
        genes[g] = per_candidate(scenario.with_overrides(gene_count=g), n, rounds)
        print("genes", g, genes[g], flush=True)
    horizon = {}
    for t_end in (8.0, 32.0, 128.0):
        s = scenario.with_overrides(timing=dataclasses.replace(scenario.timing, t_end=t_end),
                                    weights=dataclasses.replace(scenario.weights, switch_sample=max(
                                        1, int(scenario.weights.switch_sample * t_end / scenario.timing.t_end))))
        horizon[t_end] = per_candidate(s, n, rounds)
        print("t_end", t_end, horizon[t_end], flush=True)
    budget = 1600 if quick else 8000
    population = {}
    for pop in (50, 100, 400, 800):
        s = scenario.with_overrides(ga=dataclasses.replace(scenario.ga, population=pop, elite=min(4, pop // 10)))
        gens = budget // pop - 1
        walls = {}
        for reuse in (False, True):
            t = time.perf_counter()
            r = run_ga(s, generations=gens, seed=1, profile="paper", workers=1, prefix_reuse=reuse)
            walls[reuse] = time.perf_counter() - t
        population[pop] = {"evaluations": r.evaluations, "off_s": walls[False], "on_s": walls[True],
                           "share": r.reused_share}
        print("population", pop, population[pop], flush=True)
    return {"genes": genes, "horizon": horizon, "population": population, "budget": budget}


def figure(curves: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
    for ax, key, label in ((axes[0], "genes", "genes (t_N = 32 s)"), (axes[1], "horizon", "t_N [s] (1000 genes)")):
        xs = list(curves[key])
        for path_name, style in (("evaluator", "o-"), ("native", "s--")):
            ax.loglog(xs, [curves[key][x][path_name] for x in xs], style, label=path_name)
        ax.loglog(xs, [curves[key][x]["steps"] * curves[key][xs[0]]["native"] / curves[key][xs[0]]["steps"]
                       for x in xs], ":", color="grey", label="proportional to RK4 steps")
        ax.set_xlabel(label)
        ax.set_ylabel("ms per candidate (from t = 0)")
        ax.legend(fontsize=8)
    pops = list(curves["population"])
    for name, style in (("off_s", "o-"), ("on_s", "s-")):
        axes[2].loglog(pops, [curves["population"][p][name] for p in pops], style,
                       label="reuse " + ("off" if name == "off_s" else "on"))
    axes[2].set_xlabel(f"population ({curves['budget']} evaluations)")
    axes[2].set_ylabel("whole run [s] (paper GA, 1 worker)")
    axes[2].legend(fontsize=8)
    from matplotlib.ticker import NullFormatter
    for ax, xs in zip(axes, (list(curves["genes"]), list(curves["horizon"]), pops)):
        ax.set_xticks(xs, [f"{x:g}" for x in xs])   # the measured points, plainly labelled
        ax.xaxis.set_minor_formatter(NullFormatter())
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def section(info: dict) -> list[str]:
    full, nat, c = info["full"], info["native"], info["curves"]
    lines = [REUSE_HEADING, "",
             f"Generated by `python benchmarks/prefix_reuse.py{' --quick' if info['quick'] else ''}` on "
             f"{info['date']}. Each pair ran back to back with seed 1, so the ratios are what to read. "
             "Reuse keeps an FMU state at the first switch at or after every 40th gene (25 a sequence), "
             "at most 4096 states an Evaluator (about 9 MB: the FMU's 1120-byte copy of a state, its "
             "prefix as the key and the bookkeeping, measured in the Memory section), and a candidate starts from its longest kept prefix that ends at one of its own "
             "switches (`sctm_cosim/prefix.py` says why that is exact).", "",
             f"### The {'full ' if info['generations'] is None else ''}Case 1 run, reuse on and off", "",
             "| profile | workers | off [s] | on [s] | faster | simulated time saved | same results |",
             "|---|---|---|---|---|---|---|"]
    targets = {"paper": 3.0, "sctm": 1.6}
    for (profile, workers), r in full.items():
        met = "" if r["speedup"] >= targets[profile] else f" (target {targets[profile]}x: not met)"
        lines.append(f"| {profile} | {workers} | {r['off_s']:.1f} | {r['on_s']:.1f} | **{r['speedup']:.2f}x**{met} "
                     f"| {100 * r['share']:.1f} % | {'yes' if r['same'] else '**no**'} |")
    scaling = {profile: full[(profile, 1)]["on_s"] / full[(profile, 2)]["on_s"] for profile in targets}
    lines += ["", "Same results: the same logbook (but its wall times), best sequence and fitness with "
              "reuse on and off. The share saved is the run's own count (`summary.json`: "
              "`prefix_reuse.reused_share`). With reuse, 2 workers against 1: "
              + ", ".join(f"{p} **{r:.2f}x**" for p, r in scaling.items())
              + " (target for sctm 1.8x" + ("" if scaling["sctm"] >= 1.8 else ": not met") + "). Each worker "
              "keeps its own states: with 2 workers the share saved is about 2 points lower than serial "
              "(a child's parent was often evaluated by the other worker), too little to be worth sending "
              "states with the candidates or routing them to their parent's worker.", "",
              "### Whole runs against the native limit", "",
              "| profile | native from t = 0 [ms a candidate] | whole run with reuse [ms an evaluation] | ratio |",
              "|---|---|---|---|"]
    for profile, r in nat.items():
        met = "" if r["ratio"] > 1.0 else " (target > 1: not met)"
        lines.append(f"| {profile} | {r['native_ms']:.3f} | {r['run_ms']:.3f} | **{r['ratio']:.2f}**{met} |")
    lines += ["", "The native driver evaluates a sample of the same run's candidates, each from t = 0 "
              "and without FMI; the run's figure includes its GA and, for `sctm`, the final pick.", "",
              "### How cost grows", "", "![cost curves](figures/cost_curves.png)", "",
              "| varied | value | RK4 steps | Evaluator [ms] | native [ms] |", "|---|---|---|---|---|"]
    for key, unit in (("genes", " genes"), ("horizon", " s")):
        for x, r in c[key].items():
            lines.append(f"| {key} | {x:g}{unit} | {r['steps']:.0f} | {r['evaluator']:.3f} | {r['native']:.3f} |")
    slopes = {key: (slope([r["steps"] for r in c[key].values()], [r["evaluator"] for r in c[key].values()]),
                    slope([r["samples"] for r in c[key].values()], [r["evaluator"] for r in c[key].values()]))
              for key in ("genes", "horizon")}
    lines += ["", f"Fitted log-log slopes of the Evaluator's time: against the RK4 steps "
              f"{slopes['genes'][0]:.2f} (genes varied) and {slopes['horizon'][0]:.2f} (horizon varied); "
              f"against the samples {slopes['horizon'][1]:.2f} (horizon varied). The cost is linear in the "
              "RK4 steps, and a step is cut at every switch off the sample grid: half the candidates are "
              "random sequences, whose switches grow with the genes (10000 genes at t_N = 32 s switch about "
              "6700 times, more than the 3200 samples), and the same number of switches weighs less on a "
              "longer horizon. So time against the genes alone rises, and against the samples alone it "
              "rises with a slope below 1.", "",
              "| population | evaluations | reuse off [s] | reuse on [s] | saved |", "|---|---|---|---|---|"]
    for pop, r in c["population"].items():
        lines.append(f"| {pop} | {r['evaluations']} | {r['off_s']:.1f} | {r['on_s']:.1f} | {100 * r['share']:.1f} % |")
    pops = list(c["population"])
    lines += ["", f"At a fixed budget of about {c['budget']} evaluations the whole run's time against the "
              f"population has slopes {slope(pops, [r['off_s'] for r in c['population'].values()]):.2f} (off) "
              f"and {slope(pops, [r['on_s'] for r in c['population'].values()]):.2f} (on): it is the "
              "evaluations that cost, not the population.", ""]
    return lines


def write(path: Path, lines: list[str]) -> None:
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    head, tail = text, ""
    if REUSE_HEADING in text:
        head = text[:text.index(REUSE_HEADING)]
        rest = text[text.index(REUSE_HEADING):]
        tail = rest[rest.index(CHOICES_HEADING):] if CHOICES_HEADING in rest else ""
    elif CHOICES_HEADING in text:
        head, tail = text[:text.index(CHOICES_HEADING)], text[text.index(CHOICES_HEADING):]
    path.write_text(head.rstrip("\n") + "\n\n" + "\n".join(lines) + ("\n" + tail if tail else ""))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="20 generations instead of the full runs; fewer rounds")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "BENCHMARKS.md")
    a = p.parse_args()
    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    generations = 20 if a.quick else None
    info = {"quick": a.quick, "date": time.strftime("%Y-%m-%d"), "generations": generations}
    info["full"] = full_runs(s, generations)
    info["native"] = against_native(s, generations, info["full"], 300 if a.quick else 2000)
    info["curves"] = cost_curves(s, a.quick)
    figure(info["curves"], a.out.parent / "figures" / "cost_curves.png")
    write(a.out, section(info))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
