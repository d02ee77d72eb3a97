"""Seed schedules (issue #18, last item): ``run_ga(init_from=...)`` and ``sctm-cosim run
--init-from FILE`` put schedules in place of the first members of the random initial population,
for every profile, without changing the generator's draws.

Scenario: the shared reduced Case 1 (3.2 s, 100 genes, population 12, elite 4, 4 generations;
ga_helpers.small_scenario): a run takes about 0.1 s.
"""

from __future__ import annotations

import hashlib
import json
import random
from pathlib import Path

import numpy as np
import pytest

from sctm_cosim.checkpoint import read_checkpoint
from sctm_cosim.cli import main
from sctm_cosim.ga import PROFILES, GAProfile, Seed, run_ga, selection_score
from sctm_cosim.ga.algorithm import Algorithm
from sctm_cosim.ga.elitist import ElitistGA
from sctm_cosim.scenario import Scenario, load_scenario

from cli_helpers import run_cli, write_small_scenario  # noqa: E402
from ga_helpers import rows, same_result, small_scenario  # noqa: E402

SEED = 7


@pytest.fixture(scope="module")
def small() -> Scenario:
    return small_scenario()


@pytest.fixture(scope="module")
def strong(small: Scenario) -> tuple[int, ...]:
    """A schedule better than the short runs find: the paper GA's best after 30 generations."""
    return tuple(int(g) for g in run_ga(small, seed=99, profile="paper", generations=30).best_genes)


def weak(small: Scenario) -> tuple[int, ...]:
    return (1,) * (small.gene_count // 2) + (3,) * (small.gene_count - small.gene_count // 2)


def genes_of(population) -> list[tuple[int, ...]]:
    return [tuple(int(g) for g in ind) for ind in population]


def write_schedule(path: Path, laws, duration: float = 0.032) -> Path:
    """A best_sequence.csv (write_run's format)."""
    lines = ["gene,t_start,t_end,law"] + [f"{i},{i * duration!r},{(i + 1) * duration!r},{law}"
                                           for i, law in enumerate(laws)]
    path.write_text("\n".join(lines) + "\n")
    return path


# --------------------------------------------------------------------------- the initial population


@pytest.mark.parametrize("profile", list(PROFILES))
def test_the_seeds_replace_the_first_members_of_the_initial_population(small: Scenario, strong, profile, tmp_path):
    """Every registered profile: generation 0 is the unseeded run's random draws with its first
    members replaced by the seeds, the seeds are evaluated like every member, and the generator
    ends generation 0 where the unseeded run's does."""
    seeds = [strong, weak(small)]
    settings = PROFILES[profile].apply(small.ga)
    draws = PROFILES[profile].algorithm.make_toolbox(settings, small.gene_count, random.Random(SEED)).population(
        n=settings.population)
    result = run_ga(small, seed=SEED, profile=profile, generations=0, init_from=seeds, checkpoint=tmp_path / "s.pkl")
    got = genes_of(result.population)   # "pareto" sorts generation 0 by its ranking: compare as multisets
    assert sorted(got) == sorted(seeds + genes_of(draws)[len(seeds):])
    if profile != "pareto":
        assert got[:2] == seeds
    assert all(ind.evaluation.ok and ind.fitness.valid for ind in result.population if tuple(ind) in seeds)
    assert [s.genes for s in result.init_from] == seeds and result.init_from[0].source is None
    run_ga(small, seed=SEED, profile=profile, generations=0, checkpoint=tmp_path / "u.pkl")
    assert read_checkpoint(tmp_path / "s.pkl").rng_state == read_checkpoint(tmp_path / "u.pkl").rng_state


class Unseeded(ElitistGA):
    """The paper's GA drawing generation 0 itself, as an algorithm written without seeds would."""

    def initial_population(self):
        return self.toolbox.population(n=self.config.settings.population)


def test_an_algorithm_that_ignores_the_seeds_is_refused(small: Scenario, monkeypatch):
    """An algorithm must start from Algorithm.initial_population; one that does not is stopped
    after generation 0 rather than run unseeded."""
    monkeypatch.setitem(PROFILES, "unseeded", GAProfile("unseeded", "ignores seeds", algorithm=Unseeded))
    with pytest.raises(RuntimeError, match="'unseeded' .* did not seed its initial population"):
        run_ga(small, seed=SEED, profile="unseeded", generations=1, init_from=[weak(small)])
    assert run_ga(small, seed=SEED, profile="unseeded", generations=1).generations == 1   # unseeded: as before


@pytest.mark.parametrize("profile", ["paper", "quick", "sctm"])
def test_elitist_profiles_end_no_worse_than_the_seed(small: Scenario, strong, profile):
    """The seed is evaluated in generation 0 and elitism keeps the best: every later population's
    best (and the paper GA's result) is at least as good as the seed, which beats the unseeded run."""
    score = PROFILES[profile].algorithm.score
    gen0 = run_ga(small, seed=SEED, profile=profile, generations=0, init_from=[strong])
    seed_value = next(ind.fitness.values[0] for ind in gen0.population if tuple(ind) == strong)
    seeded = run_ga(small, seed=SEED, profile=profile, generations=6, init_from=[strong])
    unseeded = run_ga(small, seed=SEED, profile=profile, generations=6)
    assert min(ind.fitness.values[0] for ind in seeded.population) <= seed_value   # in the GA's ranking
    assert selection_score(seeded.hall_of_fame[0].evaluation) <= selection_score(gen0.hall_of_fame[0].evaluation)
    if profile != "sctm":   # eq. (30) ranks: every generation's best and the result are the seed's or better
        assert all(rec["min"] <= seed_value for rec in seeded.logbook)
        assert score(seeded.best) <= seed_value < score(unseeded.best)


# --------------------------------------------------------------------------- reproducibility


@pytest.mark.parametrize("profile", ["paper", "sctm", "pareto"])
def test_the_same_seed_and_schedules_give_the_same_run(small: Scenario, strong, profile):
    a = run_ga(small, seed=SEED, profile=profile, generations=3, init_from=[strong, weak(small)])
    b = run_ga(small, seed=SEED, profile=profile, generations=3,
               init_from=[Seed(np.array(strong, dtype=np.int8)), np.array(weak(small))])
    same_result(a, b)
    assert rows(a) != rows(run_ga(small, seed=SEED, profile=profile, generations=3))   # the seeds count


@pytest.mark.parametrize("profile", list(PROFILES))
def test_without_seeds_the_run_is_the_one_before_seeds_existed(small: Scenario, profile, monkeypatch, tmp_path):
    """No seeds: the same logbook, best and hall of fame as generation 0 drawn by the toolbox
    directly (the code before init_from), and a checkpoint without an ``init_from`` record."""
    generations = 3
    new = run_ga(small, seed=SEED, profile=profile, generations=generations, init_from=[],
                 checkpoint=tmp_path / "new.pkl")
    monkeypatch.setattr(Algorithm, "initial_population",
                        lambda self: self.toolbox.population(n=self.config.settings.population))
    old = run_ga(small, seed=SEED, profile=profile, generations=generations, checkpoint=tmp_path / "old.pkl")
    same_result(new, old)
    a, b = read_checkpoint(tmp_path / "new.pkl"), read_checkpoint(tmp_path / "old.pkl")
    assert "init_from" not in a.settings and a.settings == b.settings and a.rng_state == b.rng_state
    assert new.init_from == ()


def test_a_resumed_seeded_run_ends_as_the_uninterrupted_one_and_keeps_its_seeds(small: Scenario, strong, tmp_path):
    seeds = [Seed(strong, "strong.csv"), Seed(weak(small), "weak.csv")]
    whole = run_ga(small, seed=SEED, profile="sctm", generations=6, init_from=seeds)
    path = tmp_path / "c.pkl"

    def stop_at_2(gen: int, best: float) -> None:
        if gen == 2:
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError, match="stop"):
        run_ga(small, seed=SEED, profile="sctm", generations=6, init_from=seeds, checkpoint=path, progress=stop_at_2)
    assert read_checkpoint(path).settings["init_from"] == [{"genes": "".join(map(str, s.genes)), "source": s.source}
                                                           for s in seeds]
    resumed = run_ga(small, checkpoint=path, resume=True)
    same_result(resumed, whole)
    assert resumed.init_from == tuple(seeds)
    with pytest.raises(ValueError, match="resumed from .* has its population already: resume without init_from"):
        run_ga(small, checkpoint=path, resume=True, init_from=seeds)


@pytest.mark.parametrize("init_from, message", [
    ([(1, 2, 3)], r"init_from\[0\]: 3 genes, but the scenario has 100: give a schedule of this scenario"),
    ([(1,) * 100, (1,) * 99 + (0,)], r"init_from\[1\]: gene 99 has law 0, not one of the GA's laws 1, 2, 3"),
    ([Seed((4,) * 100, "four.csv")], r"four.csv: gene 0 has law 4, not one of the GA's laws 1, 2, 3"),
    ([np.full(100, 1.0)], r"init_from\[0\]: a seed schedule is a sequence of whole law numbers"),
    ([(1,) * 100] * 13, r"13 seed schedules for a population of 12: give at most 12"),
])
def test_bad_seeds_are_refused_before_anything_runs(small: Scenario, init_from, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        run_ga(small, seed=SEED, profile="paper", init_from=init_from, checkpoint=tmp_path / "c.pkl")
    assert not (tmp_path / "c.pkl").exists()


# --------------------------------------------------------------------------- the command line


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    """cli_helpers' small.toml: small_scenario's case with population 12, elite 4, 3 generations."""
    return write_small_scenario(tmp_path_factory.mktemp("scen"))


def _refused(args: list[str], capsys) -> str:
    assert main(args) == 2
    return capsys.readouterr().err.strip().splitlines()[-1]


def test_bad_init_files_are_refused_before_the_run_folder_exists(scenario_file: Path, tmp_path: Path, capsys):
    out = tmp_path / "run"
    good = write_schedule(tmp_path / "good.csv", [1] * 100)
    short = write_schedule(tmp_path / "short.csv", [1] * 99)
    off = write_schedule(tmp_path / "off.csv", [1] * 50 + [0] * 50)
    text = tmp_path / "text.csv"
    text.write_text("gene,t_start,t_end,law\n0,0,0.032,x\n")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00law")
    cases = {
        str(short): f"--init-from: {short}: 99 genes, but the scenario has 100; --init-from takes a schedule "
                    "of this scenario: a best_sequence.csv",
        str(off): f"--init-from: {off.resolve()}: gene 50 has law 0, not one of the GA's laws 1, 2, 3",
        str(text): f"--init-from: {text}: every law must be a whole number",
        str(binary): f"--init-from: cannot read the sequence file {binary}",
        str(tmp_path / "missing.csv"): f"--init-from {tmp_path / 'missing.csv'}: no such file; --init-from takes",
        str(tmp_path): f"--init-from: the sequence file {tmp_path} is not a regular file",
    }
    for bad, message in cases.items():
        line = _refused(["run", str(scenario_file), "--out", str(out), "--workers", "1", "--init-from", str(good),
                         "--init-from", bad], capsys)
        assert line.startswith("sctm-cosim run: error: ") and message in line, (bad, line)
        assert "laws 1, 2, 3" in line or "GA's laws" in line    # the fix
        assert not out.exists()
    line = _refused(["run", str(scenario_file), "--out", str(out), "--workers", "1",
                     *[arg for _ in range(13) for arg in ("--init-from", str(good))]], capsys)
    assert "13 seed schedules for a population of 12: give at most 12" in line and not out.exists()


def test_run_init_from_end_to_end(scenario_file: Path, strong, tmp_path: Path, capsys):
    """Two files seed a `paper` run in a subprocess: its result is run_ga's with the same seeds,
    summary.json and report.html name the files; --init-from is refused with --resume, and with
    --force when the file is one the run folder's results would replace."""
    a = write_schedule(tmp_path / "a.csv", strong)
    b = write_schedule(tmp_path / "b.csv", weak(small_scenario()))
    out = tmp_path / "run"
    args = ["run", str(scenario_file), "--profile", "paper", "--seed", "3", "--workers", "1", "--no-plots"]
    r = run_cli(*args, "--out", str(out), "--init-from", str(a), "--init-from", str(b), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["init_from"] == [{"file": str(p.resolve()), "laws_sha256": hashlib.sha256(
        "".join(map(str, laws)).encode()).hexdigest()} for p, laws in ((a, strong), (b, weak(small_scenario())))]
    laws = [int(line.split(",")[3]) for line in (out / "best_sequence.csv").read_text().splitlines()[1:]]
    api = run_ga(load_scenario(scenario_file), seed=3, profile="paper", init_from=[strong, weak(small_scenario())])
    assert laws == [int(g) for g in api.best_genes] and summary["evaluations"] == api.evaluations
    assert summary["fitness"]["total"] <= api.best.total * (1 + 1e-12)
    assert f"--init-from {a.resolve()} --init-from {b.resolve()}" in (out / "report.html").read_text()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    line = _refused([*args, "--out", str(out), "--resume", "--init-from", str(a)], capsys)
    assert "--init-from seeds a new run's initial population, but --resume continues" in line
    assert "resume without --init-from" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    line = _refused([*args, "--out", str(out), "--force", "--init-from", str(out / "best_sequence.csv")], capsys)
    assert "--force would delete" in line and "an input of this command" in line   # the seed file
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert main(["run", str(scenario_file), "--out", str(tmp_path / "plain"), "--workers", "1", "--no-plots",
                 "--generations", "1", "-q"]) == 0
    assert json.loads((tmp_path / "plain" / "summary.json").read_text())["init_from"] is None
