"""Regenerate docs/REPRODUCTION.md from real runs: Fig. 3, and Case 1 and
Case 2 with the paper's GA settings (seeds 1-5) and with our default profile
(seeds 1-10), each result checked by the exact clearance test and by the
convergence check (a run meets the targets only if its converged result does).

    python scripts/reproduce.py                 # all runs (~30 min on 2 cores)
    python scripts/reproduce.py --seeds 1 2     # fewer seeds, every profile
    python scripts/reproduce.py --reuse         # rebuild the report from runs/reproduction/

Every run is a normal run folder under runs/reproduction/ (summary.json,
trajectory, figures), so any number in the report can be traced to one.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from sctm_cosim.convergence import check_convergence  # noqa: E402
from sctm_cosim.evaluation import Evaluator  # noqa: E402
from sctm_cosim.ga import DEFAULT_PROFILE, PROFILES, run_ga  # noqa: E402
from sctm_cosim.geometry import clearance  # noqa: E402
from sctm_cosim.plotting import plot_fitness, plot_single_laws, plot_states, plot_xy  # noqa: E402
from sctm_cosim.results import read_run, write_run  # noqa: E402
from sctm_cosim.scenario import load_scenario  # noqa: E402

DOCS = ROOT / "docs"
FIGS = DOCS / "figures"
RUNS = ROOT / "runs" / "reproduction"
CASES = ("case1", "case2")
TOL = 1e-3
SEEDS = {"paper": [1, 2, 3, 4, 5], "sctm": list(range(1, 11))}


def run_one(case: str, profile: str, seed: int, workers: int) -> Path:
    scenario = load_scenario(ROOT / "scenarios" / f"{case}.toml")
    out = RUNS / f"{case}-{profile}-seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    r = run_ga(scenario, seed=seed, workers=workers, profile=profile)
    wall = time.perf_counter() - t
    with Evaluator(scenario) as ev:
        evaluation = ev.evaluate(r.best_genes)
        traj = ev.simulate(r.best_genes)
    clr = clearance(traj.time, traj.states, scenario)
    report = check_convergence(scenario, r.best_genes, nominal=(evaluation, traj)).to_json()
    write_run(out, scenario, r.best_genes, evaluation, traj, [dict(x) for x in r.logbook],
              {"seed": seed, "profile": profile, "generations": r.generations, "evaluations": r.evaluations,
               "failed_evaluations": r.failed, "wall_time_s": wall,
               "evaluations_per_second": r.evaluations / wall, "workers": workers}, clr, convergence=report)
    return out


def row(run_dir: Path) -> dict:
    s = json.loads((run_dir / "summary.json").read_text())
    pos = max(s["final_position_error"].values())
    vel = max(s["final_velocity"].values())
    conv = s.get("convergence") or {}
    step = [v["deviation"] for v in conv.get("variants", []) if v["name"].startswith("h/")]
    meets = bool(s["collision_free"]) and pos <= TOL and vel <= TOL
    return {
        "dir": run_dir, "seed": s["seed"], "fitness": s["fitness"]["total"], "tracking": s["fitness"]["tracking"],
        "penalty": s["fitness"]["penalty"], "pos": pos, "vel": vel, "switches": s["switches"],
        "clearance": s["min_clearance"], "free": s["collision_free"], "wall": s["wall_time_s"],
        "eps": s["evaluations_per_second"], "evaluations": s["evaluations"],
        "meets": meets, "converged": bool(conv.get("converged")),
        "step_dev": max(step) if step else None,
        "meets_converged": meets and bool(conv.get("converged")) and bool(conv.get("meets_targets")),
    }


def fig3() -> tuple[Path, list[str]]:
    s = load_scenario(ROOT / "scenarios" / "psc.toml")
    held = {k: np.full(s.gene_count, k) for k in (1, 2, 3)}
    with Evaluator(s) as ev:
        runs = {k: (ev.evaluate(g), ev.simulate(g)) for k, g in held.items()}
    trajs = {k: tr for k, (_, tr) in runs.items()}
    path = plot_single_laws(trajs, s, FIGS / "fig3_single_laws.png")
    lines = ["| law | controls | x(32 s) | y(32 s) | theta(32 s) | vx, vy, omega (32 s) | largest abs(F) [N] "
             "| h/5, h/10 off by | start, params off by | converged |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    names = {1: "x, y", 2: "y, theta", 3: "x, theta"}
    for k, tr in trajs.items():
        x, y, th, vx, vy, w = tr.states[-1]
        rep = check_convergence(s, held[k], nominal=runs[k])
        step = max(v.deviation for v in rep.variants if v.name.startswith("h/"))
        pert = max(v.deviation for v in rep.variants if v.name.startswith(("start", "params")))
        lines.append(f"| {k} | {names[k]} | {x:.3g} | {y:.3g} | {th:.3g} | {vx:.3g}, {vy:.3g}, {w:.3g} | "
                     f"{np.abs(tr.forces).max():.3g} | {step:.2g} | {pert:.2g} | {'yes' if rep.converged else 'NO'} |")
    lines += ["", fig3_text(s, trajs) + " The figure's numbers hold at h/5 and h/10 to the column's distance; "
              "a law the check calls not converged moves that much under a 1e-6 perturbation of the start or "
              "the parameters (its free coordinate drifts)."]
    return path, lines


def fig3_text(s, trajs: dict) -> str:
    """What each law alone did, counted from its trajectory against the goal."""
    coords = ("x", "y", "theta")
    goal = np.asarray(s.goal_q)
    out = []
    for k, tr in trajs.items():
        controlled = {1: (0, 1), 2: (1, 2), 3: (0, 2)}[k]
        free = ({0, 1, 2} - set(controlled)).pop()
        err = np.abs(tr.states[-1, :3] - goal)
        reached = [coords[i] for i in controlled if err[i] <= TOL]
        missed = [f"{coords[i]} ends {err[i]:.2g} from it" for i in controlled if err[i] > TOL]
        part = f"law {k} brings {' and '.join(reached) if reached else 'neither of its coordinates'} to the goal"
        part += (" (" + ", ".join(missed) + ")") if missed else ""
        part += (f" and leaves {coords[free]} at {tr.states[-1, free]:.3g} moving at "
                 f"{tr.states[-1, 3 + free]:.2g}")
        out.append(part)
    return ("Each law alone, with psc.toml's law (docs/FIDELITY.md): " + "; ".join(out) + ". Law 2's goal "
            "theta = 0 is its own singularity (sin theta = 0), where the damped law has little authority over "
            "theta and the free X carriage drifts; with the exact law and the clip its force saturates there, and "
            "law 2 held does not converge as the integrator step shrinks (docs/FIDELITY.md), so this figure "
            "shows the damped law.")


def fmt(x: float) -> str:
    return "-" if x is None else f"{x:.4g}"


def table(rows: list[dict]) -> list[str]:
    out = ["| seed | fitness | tracking | penalty | max abs(q - q_d) | max abs(q') | switches | min clearance [m] "
           "| collision-free | targets met at h | h/5, h/10 off by | converged | targets met, converged "
           "| wall [s] | evals/s |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['seed']} | {fmt(r['fitness'])} | {fmt(r['tracking'])} | {fmt(r['penalty'])} | "
                   f"{r['pos']:.2e} | {r['vel']:.2e} | {r['switches']} | {fmt(r['clearance'])} | "
                   f"{'yes' if r['free'] else 'NO'} | {'yes' if r['meets'] else 'no'} | "
                   f"{'-' if r['step_dev'] is None else format(r['step_dev'], '.2g')} | "
                   f"{'yes' if r['converged'] else 'NO'} | {'**yes**' if r['meets_converged'] else 'no'} | "
                   f"{r['wall']:.1f} | {r['eps']:.0f} |")
    med = {k: statistics.median(r[k] for r in rows) for k in ("fitness", "pos", "vel", "wall", "eps", "clearance")}
    worst = {"fitness": max(r["fitness"] for r in rows), "pos": max(r["pos"] for r in rows),
             "vel": max(r["vel"] for r in rows), "wall": max(r["wall"] for r in rows),
             "eps": min(r["eps"] for r in rows), "clearance": min(r["clearance"] for r in rows)}
    for label, d in (("median", med), ("worst", worst)):
        out.append(f"| **{label}** | {fmt(d['fitness'])} | | | {d['pos']:.2e} | {d['vel']:.2e} | | "
                   f"{fmt(d['clearance'])} | | | | | | {d['wall']:.1f} | {d['eps']:.0f} |")
    return out


def figures_for(case: str, profile: str, rows: list[dict]) -> list[str]:
    """The X-Y plane and the states of the median-fitness seed among the converged ones (all
    seeds if none converged: the caption says so), so a figure shows a step-converged result."""
    converged = [r for r in rows if r["converged"]]
    ranked = sorted(converged or rows, key=lambda r: r["fitness"])
    med = ranked[len(ranked) // 2]
    data = read_run(med["dir"])
    clr = clearance(data.trajectory.time, data.trajectory.states, data.scenario)
    xy = plot_xy(data.trajectory, data.scenario, FIGS / f"{case}_{profile}_xy.png", clr)
    st = plot_states(data.trajectory, data.scenario, FIGS / f"{case}_{profile}_states.png")
    which = "converged seeds" if converged else "seeds (none converged: the figures live on integration error)"
    return [f"Median of the {which}, seed {med['seed']}, of `{profile}`:", "",
            f"![{case} {profile} X-Y plane](figures/{xy.name})", f"![{case} {profile} states](figures/{st.name})", ""]


def hold_starts(n: int) -> list[int]:
    """39 evenly spaced start genes 1/40 .. 39/40 of the way (fewer for short sequences)."""
    return sorted({max(1, round(k * n / 40)) for k in range(1, 40)} - {n})


def held_tail_effect(results: dict, profile: str) -> str:
    """For each collision-free ``profile`` result: the best single hold move (law 1 or 3
    from one of ``hold_starts`` genes to the end) that stays collision-free, and by how
    much it lowers the fitness: how much the chattering tail costs."""
    factors = []
    starts: list[int] = []
    for case in CASES:
        for r in results[case, profile]:
            if r["penalty"] != 0:
                continue
            data = read_run(r["dir"])
            starts = hold_starts(len(data.genes))
            best = r["fitness"]
            with Evaluator(data.scenario) as ev:
                for start in starts:
                    for law in (1, 3):
                        genes = data.genes.copy()
                        genes[start:] = law
                        e = ev.evaluate(genes)
                        if e.ok and e.collisions == 0:
                            best = min(best, e.total)
            factors.append(r["fitness"] / best)
    if not factors:
        return ""
    k = len(starts)
    return (f"On the collision-free `{profile}` results, the best such single hold (law 1 or 3 from one of {k} "
            f"evenly spaced genes to the end, {2 * k} evaluations) lowers the fitness {statistics.median(factors):.1f} "
            f"times (median of {len(factors)}; {min(factors):.1f} to {max(factors):.1f} times).")


def findings(results: dict, profiles: list[str]) -> list[str]:
    """What the runs say against the paper's claims, counted from the rows."""
    out = ["## Findings", ""]
    for prof in profiles:
        rows = [r for case in CASES for r in results[case, prof]]
        free = sum(r["free"] for r in rows)
        meets = sum(r["meets"] for r in rows)
        final = sum(r["pos"] <= TOL and r["vel"] <= TOL for r in rows)
        conv = sum(r["converged"] for r in rows)
        robust = sum(r["meets_converged"] for r in rows)
        out.append(f"- `{prof}`: collision-free by the exact check on {free} of {len(rows)} runs, final state "
                   f"within {TOL} on {final}, all targets at the step found on {meets}; the convergence check "
                   f"passes on {conv}, and the converged result meets every target on **{robust} of {len(rows)}**.")
    gap = [r for case in CASES for prof in profiles for r in results[case, prof] if r["penalty"] == 0 and not r["free"]]
    out.append(f"- Runs with no penalised sample but an exact collision (the 0.01 s sampling or the ellipse "
               f"inflation letting a collision through): {len(gap)}. The margin d = 0.1 m exceeds the obstacle "
               "radius 0.08 m, so a sample outside the inflated ellipse is clear of the disc.")
    if "paper" in profiles:
        rows = [r for case in CASES for r in results[case, "paper"]]
        coll = [r for r in rows if not r["free"]]
        if coll:
            out.append(f"- Where the paper-settings GA collides ({len(coll)} runs), its best sequence keeps penalised "
                       "samples: at zeta = 1e4 per sample, a few samples inside the obstacle cost less than the "
                       "detour costs in the tracking term, so eq. (30) itself prefers them. The paper's Figs. 7 and "
                       "9 show avoidance; here avoidance with the paper's settings depends on the seed.")
        out.append("- The paper claims the state converges to the goal (Figs. 5, 6). With its settings the final "
                   f"errors reach {TOL} on {sum(r['pos'] <= TOL and r['vel'] <= TOL for r in rows)} of {len(rows)} runs "
                   "here: the GA stalls once the 10 elites take over (see the evolution plots).")
    if len(profiles) >= 2:
        p0, p1 = profiles[:2]
        pairs = [(r0, r1) for case in CASES for r0, r1 in zip(results[case, p0], results[case, p1])]
        wins = sum(r1["fitness"] < r0["fitness"] for r0, r1 in pairs)
        all_met = sum(r1["meets_converged"] and r1["fitness"] < r0["fitness"] for r0, r1 in pairs)
        out.append(f"- `{p1}` has a lower eq. (30) fitness than `{p0}` (same seed) on {wins} of {len(pairs)} runs, "
                   f"and meets every target (collision-free, final state within {TOL}, converged, lower fitness "
                   f"than `{p0}`) on {all_met} of {len(pairs)} (seeds both profiles ran).")
        if p1 == "sctm":
            out.append("- What makes the difference: near the goal every further switch of a random sequence kicks "
                       "the uncontrolled coordinate away again (law 2 is singular at theta = pi and saturates), so "
                       "the paper-settings GA keeps a chattering tail that costs most of its eq. (30) after "
                       "t = 16 s, where the weights are 1000 times larger. `sctm`'s hold move (one law from a "
                       "random gene to the end) removes it at once. " + held_tail_effect(results, p0))
        default = "the default of `sctm-cosim run` and `run_ga`" if DEFAULT_PROFILE == p1 else "not the default"
        rows1 = [r for case in CASES for r in results[case, p1]]
        robust1 = sum(r["meets_converged"] for r in rows1)
        verdict = ("its converged result meets every target on every run" if robust1 == len(rows1)
                   else f"its converged result misses them on {len(rows1) - robust1} of {len(rows1)} runs, "
                        "see the tables")
        out.append(f"- `{p1}` is {default}; {verdict}.")
    out.append("")
    return out


def seed_text(a: argparse.Namespace) -> str:
    if a.seeds:
        return "seeds " + ", ".join(map(str, a.seeds))
    return "; ".join(f"`{p}` seeds {SEEDS.get(p, SEEDS['paper'])[0]}-{SEEDS.get(p, SEEDS['paper'])[-1]}"
                     for p in a.profiles)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=None,
                   help="seeds of every profile (default: paper 1-5, sctm 1-10)")
    p.add_argument("--profiles", nargs="+", default=["paper", "sctm"])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--reuse", action="store_true", help="use existing run folders, run only missing ones")
    a = p.parse_args()
    for prof in a.profiles:
        if prof not in PROFILES:
            sys.exit(f"unknown profile {prof}: {', '.join(PROFILES)}")
    FIGS.mkdir(parents=True, exist_ok=True)
    results: dict[tuple[str, str], list[dict]] = {}
    for case in CASES:
        for prof in a.profiles:
            rows = []
            for seed in (a.seeds or SEEDS.get(prof, SEEDS["paper"])):
                d = RUNS / f"{case}-{prof}-seed{seed}"
                if not (a.reuse and (d / "summary.json").is_file()):
                    print(f"{case} {prof} seed {seed} ...", flush=True)
                    d = run_one(case, prof, seed, a.workers)
                rows.append(row(d))
            results[case, prof] = rows
    fig3_path, fig3_lines = fig3()
    lines = ["# Reproduction of Udawatta et al. (2002)", "",
             f"Generated by `python scripts/reproduce.py` on {time.strftime('%Y-%m-%d')} from real runs "
             f"({seed_text(a)}, {a.workers} worker processes); each row is a run folder "
             "under `runs/reproduction/`. Targets: collision-free by the exact clearance check, "
             f"final max abs(q - q_d) <= {TOL} (m, rad) and max abs(q') <= {TOL}, met by the converged result: "
             "the best sequence passes the convergence check (docs/FIDELITY.md: finer integrator steps h/5 "
             "and h/10 and 1e-6 perturbations of the start and the parameters move its final state by at "
             "most 1e-4) and meets the targets in every variant.", "",
             "## Fig. 3: each partly stable law alone from Case 1's start", "",
             f"![Fig. 3](figures/{fig3_path.name})", "", *fig3_lines, ""]
    for case in CASES:
        lines += [f"## {case}", ""]
        for prof in a.profiles:
            rows = results[case, prof]
            lines += [f"### profile `{prof}`: {PROFILES[prof]}", "", *table(rows), "",
                      f"Targets met at the step found on {sum(r['meets'] for r in rows)} of {len(rows)} seeds; "
                      f"by the converged result on {sum(r['meets_converged'] for r in rows)} of {len(rows)}.", "",
                      *figures_for(case, prof, rows)]
        if len(a.profiles) >= 2:
            p0, p1 = a.profiles[:2]
            best0 = min(results[case, p0], key=lambda r: r["fitness"])
            best1 = min(results[case, p1], key=lambda r: r["fitness"])
            hist = plot_fitness(read_run(best0["dir"]).logbook, FIGS / f"{case}_evolution.png",
                                other=read_run(best1["dir"]).logbook, labels=(p0, p1))
            pairs = list(zip(results[case, p0], results[case, p1]))
            wins = sum(r1["fitness"] < r0["fitness"] for r0, r1 in pairs)
            lines += ["Evolution histories (best seed of each profile, same budget of evaluations):", "",
                      f"![{case} evolution](figures/{hist.name})", "",
                      f"`{p1}` has the lower fitness on {wins} of {len(pairs)} seeds both ran. The best `paper` seed may be one "
                      "that collides. In `sctm`'s history the last rows are its refinement, whose objective also "
                      "pulls the final state to the goal: eq. (30) may rise there, and the mean is over the "
                      "refinement's candidate batches.", ""]
    lines += findings(results, a.profiles)
    (DOCS / "REPRODUCTION.md").write_text("\n".join(lines))
    print(f"wrote {DOCS / 'REPRODUCTION.md'}")


if __name__ == "__main__":
    main()
