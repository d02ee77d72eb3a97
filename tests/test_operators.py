"""Run-structured operators and the compass-search refinement (no FMU needed)."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from deap import tools

from sctm_cosim import operators as ops
from sctm_cosim.ga import bind_rng

N = 200


def from_runs(spec) -> list[int]:
    """A gene list from (law, length) pairs."""
    return [law for law, length in spec for _ in range(length)]

def _seq(seed: int, structured: bool = True) -> list[int]:
    rng = random.Random(seed)
    if structured:
        return ops.init_segments(N, rng, 2, 8)
    return [rng.randint(1, 3) for _ in range(N)]


MUTATIONS = {
    "shift": lambda ind, rng: ops.mut_shift_boundary(ind, rng),
    "flip": lambda ind, rng: ops.mut_flip_run(ind, rng),
    "insert": lambda ind, rng: ops.mut_insert_run(ind, rng),
    "delete": lambda ind, rng: ops.mut_delete_run(ind, rng),
    "runs": lambda ind, rng: ops.mut_runs(ind, rng),
    "hold": lambda ind, rng: ops.mut_hold_suffix(ind, rng),
}


def test_runs_round_trip():
    g = [1, 1, 2, 3, 3, 3, 1]
    assert ops.switch_positions(g) == [2, 3, 6]
    assert ops.runs(g) == [(1, 0, 2), (2, 2, 3), (3, 3, 6), (1, 6, 7)]
    assert from_runs([(law, b - a) for law, a, b in ops.runs(g)]) == g


@pytest.mark.parametrize("seed", range(20))
def test_init_segments(seed):
    rng = random.Random(seed)
    g = ops.init_segments(N, rng, 2, 6)
    assert len(g) == N and set(g) <= set(ops.LAWS)
    assert 2 <= len(ops.runs(g)) <= 6


@pytest.mark.parametrize("name", MUTATIONS)
@pytest.mark.parametrize("seed", range(30))
@pytest.mark.parametrize("structured", [True, False])
def test_mutations_keep_length_and_alphabet(name, seed, structured):
    ind = _seq(seed, structured)
    out = MUTATIONS[name](ind, random.Random(seed))
    assert isinstance(out, tuple) and out[0] is ind  # in place, DEAP style
    assert len(ind) == N and set(ind) <= set(ops.LAWS)


@pytest.mark.parametrize("seed", range(30))
def test_hold_suffix_keeps_the_prefix_and_holds_one_law_to_the_end(seed):
    before = _seq(seed, structured=False)
    ind = list(before)
    ops.mut_hold_suffix(ind, random.Random(seed), min_start=10)
    assert any(ind[:p] == before[:p] and len(set(ind[p:])) == 1 for p in range(10, N))


def test_hold_suffix_start_covers_the_horizon():
    rng = random.Random(0)
    starts = []
    for _ in range(400):
        ind = [0] * N   # 0 is no law: the held suffix is exactly the genes that changed
        ops.mut_hold_suffix(ind, rng)
        starts.append(min(i for i, g in enumerate(ind) if g != 0))
        assert set(ind[starts[-1]:]) <= set(ops.LAWS) and len(set(ind[starts[-1]:])) == 1
    assert min(starts) < N // 10 and max(starts) > N - N // 10


@pytest.mark.parametrize("name", MUTATIONS)
def test_mutations_deterministic(name):
    a, b = _seq(3), _seq(3)
    MUTATIONS[name](a, random.Random(42))
    MUTATIONS[name](b, random.Random(42))
    assert a == b


@pytest.mark.parametrize("seed", range(50))
@pytest.mark.parametrize("structured", [True, False])
def test_shift_moves_exactly_one_switch(seed, structured):
    ind = _seq(seed, structured)
    before = ops.switch_positions(ind)
    laws_before = [r[0] for r in ops.runs(ind)]
    ops.mut_shift_boundary(ind, random.Random(seed), max_shift=10)
    after = ops.switch_positions(ind)
    assert [r[0] for r in ops.runs(ind)] == laws_before   # same runs, same order
    assert len(after) == len(before)
    moved = [(p, q) for p, q in zip(before, after) if p != q]
    assert len(moved) == 1 and 1 <= abs(moved[0][0] - moved[0][1]) <= 10


def test_shift_with_no_room_is_identity():
    ind = [1, 2, 1, 2, 3, 1]
    ops.mut_shift_boundary(ind, random.Random(0))
    assert ind == [1, 2, 1, 2, 3, 1]


def test_shift_without_switch_is_identity():
    ind = [2] * N
    ops.mut_shift_boundary(ind, random.Random(0))
    assert ind == [2] * N


@pytest.mark.parametrize("seed", range(30))
def test_crossover_cuts_at_switches(seed):
    a, b = _seq(seed), _seq(seed + 100)
    a0, b0 = list(a), list(b)
    cands = set(ops.switch_positions(a0)) | set(ops.switch_positions(b0))
    c1, c2 = ops.cx_switch_points(a, b, random.Random(seed))
    assert len(c1) == len(c2) == N and set(c1) | set(c2) <= set(ops.LAWS)
    # every gene comes from the same position of one parent, and the children are complementary
    assert all({x, y} == {p, q} for x, y, p, q in zip(c1, c2, a0, b0))
    # new switches of a child only at the cut points, which are switches of a parent
    new = set(ops.switch_positions(c1)) - set(ops.switch_positions(a0)) - set(ops.switch_positions(b0))
    assert new <= cands
    d1, d2 = ops.cx_switch_points(list(a0), list(b0), random.Random(seed))
    assert (d1, d2) == (c1, c2)


# --------------------------------------------------------------------------- gene-wise mutation


def test_mut_uniform_int_edge_rates():
    ind = [0] * 50
    ops.mut_uniform_int(ind, random.Random(1), 1, 3, 0.0)
    assert ind == [0] * 50
    ops.mut_uniform_int(ind, random.Random(1), 2, 2, 1.0)
    assert ind == [2] * 50


def test_mut_uniform_int_has_deaps_distribution():
    """Each gene independently with probability indpb, the value uniform in low..up: the
    number, the positions and the values of the mutated genes over many children (5 sigma /
    chi-square bounds; a biased skip, e.g. never index 0 or off by one, fails them)."""
    rng = random.Random(11)
    n, p, trials = 500, 0.01, 4000
    per_pos = np.zeros(n)
    values = {1: 0, 2: 0, 3: 0}
    for _ in range(trials):
        ind = [0] * n
        ops.mut_uniform_int(ind, rng, 1, 3, p)
        for i, g in enumerate(ind):
            if g:
                per_pos[i] += 1
                values[g] += 1
    total, expected = per_pos.sum(), n * p * trials
    assert abs(total - expected) < 5 * math.sqrt(expected * (1 - p))
    bins = per_pos.reshape(10, -1).sum(axis=1)
    assert ((bins - total / 10) ** 2 / (total / 10)).sum() < 40   # chi-square, 9 dof
    for i in (0, n - 1):   # both ends as likely as any gene
        assert abs(per_pos[i] - p * trials) < 5 * math.sqrt(p * trials)
    assert ((np.array(list(values.values())) - total / 3) ** 2 / (total / 3)).sum() < 25  # 2 dof


# --------------------------------------------------------------------------- uniform crossover


@pytest.mark.parametrize("bulk", [True, False])
@pytest.mark.parametrize("indpb", [0.0, 0.3, 0.5, 1.0])
@pytest.mark.parametrize("sizes", [(1000, 1000), (7, 10), (10, 7), (0, 5), (1, 1)])
def test_cx_uniform_is_deaps_cxuniform_draw_for_draw(monkeypatch, bulk, indpb, sizes):
    """The same children and the same generator state afterwards as DEAP's cxUniform, in
    bulk and in the plain loop used where bulk drawing is not verified."""
    monkeypatch.setattr(ops, "BULK_DRAWS_EXACT", bulk and ops.BULK_DRAWS_EXACT)
    for seed in range(5):
        src = random.Random(100 + seed)
        a = [src.randint(1, 3) for _ in range(sizes[0])]
        b = [src.randint(1, 3) for _ in range(sizes[1])]
        ra, rb = random.Random(seed), random.Random(seed)
        expected = bind_rng(tools.cxUniform, ra)(list(a), list(b), indpb)
        got = ops.cx_uniform(list(a), list(b), rb, indpb)
        assert [list(x) for x in got] == [list(x) for x in expected]
        assert ra.getstate() == rb.getstate()


@pytest.mark.parametrize("sizes", [(1000, 1000), (7, 10), (10, 7), (0, 5)])
def test_cx_uniform_first_is_the_first_child_of_cx_uniform(sizes):
    """The sctm profile keeps only cx_uniform's first child: cx_uniform_first makes it with the
    same draws and leaves the second parent as it was."""
    for seed, indpb in enumerate((0.0, 0.3, 0.5, 1.0)):
        src = random.Random(200 + seed)
        a = [src.randint(1, 3) for _ in range(sizes[0])]
        b = [src.randint(1, 3) for _ in range(sizes[1])]
        ra, rb = random.Random(seed), random.Random(seed)
        first, _ = ops.cx_uniform(list(a), list(b), ra, indpb)
        b_copy = list(b)
        assert ops.cx_uniform_first(list(a), b_copy, rb, indpb) == first
        assert b_copy == b and ra.getstate() == rb.getstate()


def test_bulk_draws_are_verified_on_this_interpreter():
    """CPython's random() and getrandbits() fit the bulk path here (else it would fall back
    to the plain loop, correct but slower)."""
    assert ops.BULK_DRAWS_EXACT
    r1, r2 = random.Random(3), random.Random(3)
    assert ops.uniform_draws(r1, 1001).tolist() == [r2.random() for _ in range(1001)]
    assert r1.getstate() == r2.getstate()


@pytest.mark.parametrize("mirror", [True, False])
@pytest.mark.parametrize("rate, indpb", [(0.6, 0.5), (0.95, 0.1), (0.3, 1 / 3), (1.0, 0.0), (0.0, 0.5)])
def test_pair_swap_masks_are_varands_crossover_draws(monkeypatch, mirror, rate, indpb):
    """The crossover pass's draws, computed independently: for each pair, DEAP's
    ``random() < cxpb`` and then ``tools.cxUniform``'s ``random() < indpb`` per gene, all
    from one generator; the same decisions, masks and generator state afterwards."""
    monkeypatch.setattr(ops, "MIRROR_EXACT", mirror and ops.MIRROR_EXACT)
    for seed in range(4):
        ours, ref = random.Random(seed), random.Random(seed)
        ours.random()   # not at a fresh generator's first word
        ref.random()
        got = ops.pair_swap_masks(23, 301, ours, rate, indpb)
        expected = []
        for k in range(23):
            if ref.random() < rate:
                expected.append((k, [ref.random() < indpb for _ in range(301)]))
        assert [k for k, _ in got] == [k for k, _ in expected]
        assert all(mask.dtype == bool and mask.tolist() == want for (_, mask), (_, want) in zip(got, expected))
        assert ours.getstate() == ref.getstate()


def test_the_numpy_mirror_is_verified_on_this_interpreter():
    """numpy's MT19937 takes over and hands back random.Random's state exactly here (else
    pair_swap_masks and choices would use the plain loops, correct but slower)."""
    assert ops.MIRROR_EXACT


@pytest.mark.parametrize("mirror", [True, False])
@pytest.mark.parametrize("seq, count", [((1, 2, 3), 3000), ((1, 2, 3), 5), ((7,), 200), ((1, 2, 3, 4, 5, 6, 7, 8), 999),
                                        ((2, 9, 4, 4, 1), 64), ((1, 2), 0)])
def test_choices_are_rng_choice_draw_for_draw(monkeypatch, mirror, seq, count):
    monkeypatch.setattr(ops, "MIRROR_EXACT", mirror and ops.MIRROR_EXACT)
    for seed in range(3):
        ours, ref = random.Random(seed), random.Random(seed)
        ours.random()
        ref.random()
        assert ops.choices(ours, seq, count) == [ref.choice(seq) for _ in range(count)]
        assert ours.getstate() == ref.getstate()


def test_choices_from_an_empty_sequence_fail_as_rng_choice_does():
    with pytest.raises(IndexError, match="empty"):
        ops.choices(random.Random(1), (), 100)
