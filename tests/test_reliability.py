"""The evaluation driver over long runs and after failures: no growth in
memory or open files, no leftover temporary folders, a failed candidate
does not affect the next one."""

from __future__ import annotations

import dataclasses
import gc
import glob
import math
import tempfile
from pathlib import Path

import numpy as np
import psutil
import pytest

from sctm_cosim.evaluation import FAILED_FITNESS, Evaluator
from sctm_cosim.prefix import PrefixSettings
from sctm_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def short(name: str = "case1", **changes):
    s = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    s = s.with_overrides(timing=dataclasses.replace(s.timing, t_end=0.32), gene_count=10,
                         weights=dataclasses.replace(s.weights, switch_sample=16))
    return s.with_overrides(**changes) if changes else s


def test_35000_evaluations_do_not_grow_memory_or_open_files() -> None:
    proc = psutil.Process()
    rng = np.random.default_rng(3)
    genes = [rng.integers(1, 4, 10) for _ in range(64)]
    with Evaluator(short(), prefix_reuse=False) as ev:   # every evaluation a whole run
        for g in genes:
            ev.evaluate(g)
        gc.collect()
        rss0, fds0 = proc.memory_info().rss, proc.num_fds()
        first = [ev.evaluate(g).total for g in genes]
        for i in range(35_000):
            ev.evaluate(genes[i % 64])
        gc.collect()
        rss1, fds1 = proc.memory_info().rss, proc.num_fds()
        again = [ev.evaluate(g).total for g in genes]
    assert again == first                     # the instance does not drift over a long run
    assert fds1 == fds0
    assert (rss1 - rss0) < 5 * 2**20, f"resident size grew by {(rss1 - rss0) / 2**20:.2f} MB"


def test_kept_states_stay_within_the_capacity_over_35000_new_candidates() -> None:
    """Prefix reuse with a store that churns (every candidate new, a state at every switch):
    evicted states are freed, so the resident size stays bounded by the capacity."""
    proc = psutil.Process()
    rng = np.random.default_rng(4)
    with Evaluator(short(), prefix_reuse=PrefixSettings(every=1, capacity=256)) as ev:
        for _ in range(2000):   # fill the store and the allocator's pools
            ev.evaluate(rng.integers(1, 4, 10))
        gc.collect()
        rss0 = proc.memory_info().rss
        for _ in range(35_000):
            ev.evaluate(rng.integers(1, 4, 10))
        gc.collect()
        rss1 = proc.memory_info().rss
        assert ev.prefix is not None and len(ev.prefix) == 256
    assert (rss1 - rss0) < 5 * 2**20, f"resident size grew by {(rss1 - rss0) / 2**20:.2f} MB"


def test_evaluators_open_and_close_without_leftovers() -> None:
    proc = psutil.Process()
    pattern = str(Path(tempfile.gettempdir()) / "sctm_fmu_*")
    with Evaluator(short()):
        pass
    gc.collect()
    fds0, dirs0 = proc.num_fds(), set(glob.glob(pattern))
    for _ in range(40):
        with Evaluator(short()) as ev:
            ev.evaluate(np.ones(10, dtype=int))
    gc.collect()
    assert proc.num_fds() == fds0
    assert set(glob.glob(pattern)) == dirs0, "unpacked FMU folders were left behind"


def test_a_failed_candidate_is_worst_and_the_next_one_is_unaffected() -> None:
    # Gains and a force limit within the FMU's ranges but far too stiff for the 0.01 s step: RK4
    # diverges until the state overflows (within 0.05 s). The same Evaluator then gets a valid
    # scenario's candidate through reset.
    s = short("psc")
    stiff = {f"{g}[{i}]": 1e3 for g in ("Kp", "Kv") for i in (1, 2, 3)} | {"f_max": 1e6}
    bad_s = short("psc", controller=dataclasses.replace(s.controller, Kp=(1e3,) * 3, Kv=(1e3,) * 3, f_max=1e6))
    good = np.array([1] * 10)
    with Evaluator(bad_s) as broken:
        failed = broken.evaluate(good)
        assert failed.total == FAILED_FITNESS and not failed.ok
        assert "non-finite" in failed.error and "fmi2DoStep" in failed.error
        assert all(math.isnan(x) for x in failed.final_state)
        assert broken.evaluate(good) == failed          # failing is repeatable, not sticky garbage
    bad = np.array([2] * 10)
    with Evaluator(s) as ev, Evaluator(s) as fresh:
        valid = ev.start_values
        ev.start_values = dict(valid, **stiff)   # one failing candidate ...
        failed = ev.evaluate(bad)
        ev.start_values = valid                  # ... then valid ones again
        assert failed.total == FAILED_FITNESS and not failed.ok
        assert "non-finite" in failed.error and "fmi2DoStep" in failed.error
        assert all(math.isnan(x) for x in failed.final_state)
        after = ev.evaluate(good)
        assert after.ok and after == fresh.evaluate(good)


@pytest.mark.parametrize("genes,words", [
    (np.array([1] * 9), "needs 10 genes"),
    (np.ones((2, 10), dtype=int), "needs 10 genes"),
    (np.array([1, 2, 3, 4, 1, 1, 1, 1, 1, 1]), "gene 3 is 4"),
    (np.array([1, 1, -1, 1, 1, 1, 1, 1, 1, 1]), "gene 2 is -1"),
    (np.array([1.0] * 9 + [1.5]), "whole law numbers"),
    (np.array([1.0] * 9 + [np.nan]), "whole law numbers"),
    (np.array([255] * 10, dtype=np.uint8), "gene 0 is 255"),
])
def test_an_invalid_candidate_is_refused_naming_the_gene(genes, words) -> None:
    with Evaluator(short()) as ev:
        with pytest.raises(ValueError, match=words):
            ev.evaluate(genes)
        ok = ev.evaluate(np.array([2.0] * 10))   # whole numbers of another type are laws
        assert ok == ev.evaluate(np.full(10, 2, dtype=np.uint8)) == ev.evaluate([2] * 10)
