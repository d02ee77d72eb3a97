"""Run-structured variation operators for switching sequences (DEAP-compatible).

A candidate is a list of law numbers (1, 2, 3), one per gene.  Good switching sequences
are made of a few long *runs* (maximal blocks of one law); a gene-wise operator such as
``mutUniformInt`` mostly adds one-gene chatter.  The operators here act on runs instead:
they move a switch, change the law of a run, insert or delete a short run, and cross two
parents over only at switch positions.

Every operator takes an explicit ``rng: random.Random`` (never the global ``random``), so
a run is reproducible from its seed.  Mutations and crossovers modify their arguments in
place and return them in a tuple, like DEAP's ``tools.mut*`` / ``tools.cx*`` (register
them with ``toolbox.register("mutate", mut_runs, rng=rng)``); ``del ind.fitness.values``
is left to the caller, as in DEAP.
"""

from __future__ import annotations

import math
import random
import threading
from typing import MutableSequence, Sequence

import numpy as np

from .evaluation import LAWS, Genes

Individual = MutableSequence[int]


# --------------------------------------------------------------------------- run helpers


def as_genes(ind: Genes) -> np.ndarray:
    """Genes (small ints) as an int8 array: a list through ``bytes`` (faster than ``np.asarray``,
    docs/BENCHMARKS.md), an array as it is, anything else (an int outside 0..255, say) through
    ``np.asarray``."""
    if isinstance(ind, np.ndarray):
        return ind
    try:
        return np.frombuffer(bytes(ind), dtype=np.int8)
    except (TypeError, ValueError):
        return np.asarray(ind)


def switch_positions(ind: Sequence[int]) -> list[int]:
    """Gene indices p (1..n-1) where a new run starts: ind[p] != ind[p - 1]."""
    a = as_genes(ind)
    return (np.flatnonzero(a[1:] != a[:-1]) + 1).tolist()


def runs(ind: Sequence[int]) -> list[tuple[int, int, int]]:
    """The runs of ``ind`` as (law, start, stop) with ``ind[start:stop]`` all equal to law."""
    bounds = [0, *switch_positions(ind), len(ind)]
    return [(ind[a], a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def other_law(law: int, rng: random.Random, laws: Sequence[int] = LAWS) -> int:
    """A law of ``laws`` different from ``law`` (uniformly)."""
    return rng.choice([k for k in laws if k != law])


def _log_uniform_int(rng: random.Random, max_value: int) -> int:
    """An integer in 1..max_value, log-uniformly distributed (small steps are common)."""
    return min(max_value, max(1, int(math.exp(rng.uniform(0.0, math.log(max_value + 1))))))


# --------------------------------------------------------------------------- gene-wise operators


def _bernoulli_positions(n: int, p: float, rng: random.Random) -> list[int]:
    """The indices i < n chosen independently with probability ``p`` each, drawn by skipping
    geometric gaps (about n * p draws instead of n: the GA's master spends its time here)."""
    if p <= 0.0 or n <= 0:
        return []
    if p >= 1.0:
        return list(range(n))
    log_q = math.log1p(-p)
    out: list[int] = []
    i = -1
    while True:
        # P(gap >= k) = P(u <= (1 - p)^k) = (1 - p)^k with u uniform in (0, 1]
        i += 1 + int(math.log(1.0 - rng.random()) / log_q)
        if i >= n:
            return out
        out.append(i)


def uniform_int_mutations(n: int, rng: random.Random, low: int, up: int,
                          indpb: float) -> list[tuple[int, int]]:
    """The (gene, value) changes ``mut_uniform_int`` makes to an individual of n genes,
    drawn as it draws them: they do not depend on the genes."""
    return [(i, rng.randint(low, up)) for i in _bernoulli_positions(n, indpb, rng)]


def mut_uniform_int(ind: Individual, rng: random.Random, low: int, up: int,
                    indpb: float) -> tuple[Individual]:
    """DEAP's ``mutUniformInt``: each gene independently, with probability ``indpb``, gets a
    value drawn uniformly from low..up (possibly its own).  Same distribution, drawn by
    geometric skipping: at indpb = 1/1000 it costs a few draws a child, not a thousand."""
    for i, value in uniform_int_mutations(len(ind), rng, low, up, indpb):
        ind[i] = value
    return (ind,)


def _uniform_draws_bulk(rng: random.Random, n: int) -> np.ndarray:
    """n doubles equal to n successive ``rng.random()`` calls, from one ``getrandbits``: CPython's
    random() is (a * 2^26 + b) / 2^53 with a, b the next two 32-bit Mersenne Twister words
    shifted right by 5 and 6, and getrandbits(32 k) returns the next k words, first word least
    significant.  Used only when ``BULK_DRAWS_EXACT`` confirmed that on this interpreter."""
    words = np.frombuffer(rng.getrandbits(64 * n).to_bytes(8 * n, "little"), dtype="<u4")
    draws: np.ndarray = ((words[0::2] >> 5) * 67108864.0 + (words[1::2] >> 6)) * (1.0 / 9007199254740992.0)
    return draws


def _bulk_draws_exact() -> bool:
    a, b = random.Random(20261213), random.Random(20261213)
    try:
        bulk = _uniform_draws_bulk(b, 257).tolist()
    except Exception:   # noqa: BLE001 - any failure: use the plain loop
        return False
    return bulk == [a.random() for _ in range(257)] and a.getstate() == b.getstate()


BULK_DRAWS_EXACT = _bulk_draws_exact()


def uniform_draws(rng: random.Random, n: int) -> np.ndarray:
    """The next n ``rng.random()`` values as an array, with the generator left where n calls
    leave it (in bulk, where that is verified to give the same numbers)."""
    if n <= 0:
        return np.zeros(0)
    if BULK_DRAWS_EXACT:
        return _uniform_draws_bulk(rng, n)
    return np.array([rng.random() for _ in range(n)])


def uniform_swap_mask(n: int, rng: random.Random, indpb: float) -> np.ndarray:
    """The genes ``cx_uniform`` swaps between two individuals of n genes (a bool mask),
    drawn as it draws them: they do not depend on the genes."""
    return uniform_draws(rng, n) < indpb


_TWO_53 = 9007199254740992.0
_MIRRORS = threading.local()   # one numpy MT19937 per thread, reused (seeding a new one is slow)


def _mirror_of(internal: tuple[int, ...]) -> np.random.MT19937:
    """This thread's numpy MT19937, set to the state ``internal`` of a random.Random."""
    bitgen = getattr(_MIRRORS, "bitgen", None)
    if bitgen is None:
        bitgen = _MIRRORS.bitgen = np.random.MT19937(0)
    bitgen.state = {"bit_generator": "MT19937",
                    "state": {"key": np.fromiter(internal, dtype=np.uint32, count=624), "pos": internal[624]}}
    return bitgen


def _hand_back(rng: random.Random, bitgen: np.random.MT19937, version: int, gauss: float | None) -> None:
    """Set ``rng`` to where its mirror ``bitgen`` has got to."""
    state = bitgen.state["state"]
    rng.setstate((version, (*state["key"].tolist(), int(state["pos"])), gauss))


def _pair_swap_masks_mirrored(pairs: int, n: int, rng: random.Random, rate: float,
                              indpb: float) -> list[tuple[int, np.ndarray]]:
    """``pair_swap_masks`` drawn by numpy's MT19937 from ``rng``'s own state, which is then
    handed back: the same Mersenne Twister words without ``getrandbits``' big integer.  random() < p is tested as x < p * 2^53 on the
    53-bit integer x = (a >> 5) * 2^26 + (b >> 6) it divides by 2^53 (exact both ways)."""
    version, internal, gauss = rng.getstate()
    bitgen = _mirror_of(internal)
    rate_limit, swap_limit = rate * _TWO_53, indpb * _TWO_53
    out = []
    for k in range(pairs):
        a, b = bitgen.random_raw(2).tolist()
        if ((a >> 5) << 26 | b >> 6) < rate_limit:
            words = bitgen.random_raw(2 * n)
            out.append((k, (((words[0::2] >> 5) << 26) | (words[1::2] >> 6)) < swap_limit))
    _hand_back(rng, bitgen, version, gauss)
    return out


def _pair_swap_masks_plain(pairs: int, n: int, rng: random.Random, rate: float,
                           indpb: float) -> list[tuple[int, np.ndarray]]:
    return [(k, uniform_swap_mask(n, rng, indpb)) for k in range(pairs) if rng.random() < rate]


def _choices_mirrored(rng: random.Random, seq: Sequence[int], count: int) -> list[int]:
    """``choices``' draws from a numpy mirror of ``rng``: CPython's choice(seq) takes words w
    until w >> (32 - k) < len(seq), k = len(seq).bit_length(), and picks that index.  The
    words are drawn ahead with a margin, so the mirror is set back and advanced by exactly
    the words used before its state is handed back."""
    m = len(seq)
    shift = np.uint64(32 - m.bit_length())
    version, internal, gauss = rng.getstate()
    bitgen = _mirror_of(internal)
    draws = [bitgen.random_raw(count * (1 << m.bit_length()) // m + 64) >> shift]
    while sum(int(np.count_nonzero(d < m)) for d in draws) < count:
        draws.append(bitgen.random_raw(count // 4 + 64) >> shift)
    indices = np.concatenate(draws)
    accepted = np.flatnonzero(indices < m)[:count]
    bitgen = _mirror_of(internal)
    bitgen.random_raw(int(accepted[-1]) + 1)   # the words used
    _hand_back(rng, bitgen, version, gauss)
    picked: list[int] = np.asarray(seq)[indices[accepted]].tolist()
    return picked


def _mirror_exact() -> bool:
    """Whether both mirrored draws equal the plain loops here, values and generator state
    after them (a pending gauss value included)."""
    def twins(seed: int) -> tuple[random.Random, random.Random]:
        a, b = random.Random(seed), random.Random(seed)
        a.gauss(0.0, 1.0)
        b.gauss(0.0, 1.0)
        return a, b

    try:
        for seed, pairs, n, rate, indpb in ((20261215, 9, 257, 0.6, 0.5), (7, 5, 33, 0.9, 0.123456789)):
            a, b = twins(seed)
            plain, mirrored = _pair_swap_masks_plain(pairs, n, a, rate, indpb), \
                _pair_swap_masks_mirrored(pairs, n, b, rate, indpb)
            if [k for k, _ in plain] != [k for k, _ in mirrored] or a.getstate() != b.getstate() \
                    or any(not np.array_equal(x, y) for (_, x), (_, y) in zip(plain, mirrored)):
                return False
        for seed, seq, count in ((20261215, (1, 2, 3), 5000), (3, (4,), 7), (11, (1, 2, 3, 4, 5), 999)):
            a, b = twins(seed)
            if _choices_mirrored(b, seq, count) != [a.choice(seq) for _ in range(count)] \
                    or a.getstate() != b.getstate():
                return False
    except Exception:   # noqa: BLE001 - any failure: use the plain loops
        return False
    return True


MIRROR_EXACT = _mirror_exact()


def choices(rng: random.Random, seq: Sequence[int], count: int) -> list[int]:
    """``[rng.choice(seq) for _ in range(count)]``, with ``rng`` left where those calls leave
    it; drawn by a numpy mirror of the generator where ``MIRROR_EXACT`` confirmed at import that the numpy mirror gives the same draws."""
    if count <= 0:
        return []
    if not seq:
        raise IndexError("cannot choose from an empty sequence")
    if MIRROR_EXACT and count >= 64:
        return _choices_mirrored(rng, seq, count)
    return [rng.choice(seq) for _ in range(count)]


def pair_swap_masks(pairs: int, n: int, rng: random.Random, rate: float,
                    indpb: float) -> list[tuple[int, np.ndarray]]:
    """DEAP ``varAnd``'s crossover pass with ``cx_uniform`` as its draws: for each of
    ``pairs`` pairs in turn, rng.random() < ``rate`` decides the crossover and then
    ``uniform_swap_mask(n, rng, indpb)`` its genes.  Returns (pair index, mask) for the
    pairs crossed, with ``rng`` left where those calls leave it (mirrored in numpy where
    ``MIRROR_EXACT`` confirmed at import that this gives the same draws)."""
    if MIRROR_EXACT:
        return _pair_swap_masks_mirrored(pairs, n, rng, rate, indpb)
    return _pair_swap_masks_plain(pairs, n, rng, rate, indpb)


def cx_uniform(ind1: Individual, ind2: Individual, rng: random.Random,
               indpb: float) -> tuple[Individual, Individual]:
    """DEAP's ``cxUniform`` drawing from ``rng``: position i is swapped if the i-th of
    min(len) draws is < indpb.  The same draws, the same children and the same generator
    state after it as ``tools.cxUniform`` with ``random`` = rng, with the draws made in bulk
    (the GA master's serial time per generation is mostly here)."""
    for i in np.flatnonzero(uniform_swap_mask(min(len(ind1), len(ind2)), rng, indpb)).tolist():
        ind1[i], ind2[i] = ind2[i], ind1[i]
    return ind1, ind2


def cx_uniform_first(ind1: Individual, ind2: Individual, rng: random.Random, indpb: float) -> Individual:
    """The first child of ``cx_uniform(ind1, ind2, rng, indpb)``, made in ``ind1`` with the same
    draws; ``ind2`` is left as it is (no copy of it needed, half the gene writes)."""
    for i in np.flatnonzero(uniform_swap_mask(min(len(ind1), len(ind2)), rng, indpb)).tolist():
        ind1[i] = ind2[i]
    return ind1


# --------------------------------------------------------------------------- initialisation


def init_segments(n: int, rng: random.Random, min_runs: int = 2, max_runs: int = 6,
                  laws: Sequence[int] = LAWS) -> list[int]:
    """A random sequence of ``n`` genes made of min_runs..max_runs runs.

    The number of runs is uniform, the switch positions are distinct uniform gene indices
    and consecutive runs have different laws (so the run count is exact).
    """
    k = rng.randint(min_runs, max_runs)
    cuts = sorted(rng.sample(range(1, n), k - 1))
    bounds = [0, *cuts, n]
    genes: list[int] = []
    law = rng.choice(list(laws))
    for a, b in zip(bounds[:-1], bounds[1:]):
        genes.extend([law] * (b - a))
        law = other_law(law, rng, laws)
    return genes


# --------------------------------------------------------------------------- mutations


def mut_shift_boundary(ind: Individual, rng: random.Random, max_shift: int = 30,
                       late_bias: float = 0.0) -> tuple[Individual]:
    """Move one switch by 1..max_shift genes (log-uniform, either way), keeping both runs.

    Exactly one switch moves and the runs are unchanged in number and order: the new
    position stays strictly inside the two runs that meet there, and only switches that
    have room are chosen.  ``late_bias`` > 0 prefers later switches
    (weight (1 + late_bias * p / n)).  A sequence with no movable switch is left as it is.
    """
    sw = switch_positions(ind)
    n = len(ind)
    bounds = [0, *sw, n]
    # switch i may go anywhere in lo..hi = bounds[i]+1 .. bounds[i+2]-1 (both runs kept);
    # only switches with lo < hi can move (not both neighbouring runs one gene long)
    movable = [i for i in range(len(sw)) if bounds[i + 2] - bounds[i] > 2]
    if not movable:
        return (ind,)
    if late_bias > 0:
        i = rng.choices(movable, weights=[1 + late_bias * sw[j] / n for j in movable])[0]
    else:
        i = rng.choice(movable)
    p, lo, hi = sw[i], bounds[i] + 1, bounds[i + 2] - 1
    step = _log_uniform_int(rng, max_shift)
    sign = 1 if rng.random() < 0.5 else -1
    new = min(hi, max(lo, p + sign * step))
    if new == p:  # no room that way: go the other way (both runs of one gene: no move)
        new = min(hi, max(lo, p - sign * step))
    if new > p:
        ind[p:new] = [ind[p - 1]] * (new - p)
    elif new < p:
        ind[new:p] = [ind[p]] * (p - new)
    return (ind,)


def mut_flip_run(ind: Individual, rng: random.Random, laws: Sequence[int] = LAWS) -> tuple[Individual]:
    """Give one run (chosen uniformly) another law; it may merge with a neighbour."""
    law, a, b = rng.choice(runs(ind))
    ind[a:b] = [other_law(law, rng, laws)] * (b - a)
    return (ind,)


def mut_insert_run(ind: Individual, rng: random.Random, max_len: int = 40,
                   laws: Sequence[int] = LAWS) -> tuple[Individual]:
    """Overwrite a block of 1..max_len genes (log-uniform) with one law other than the
    law at its start: a short pulse of another controller, or a new switch near an end."""
    n = len(ind)
    length = _log_uniform_int(rng, min(max_len, n))
    a = rng.randrange(0, n - length + 1)
    ind[a:a + length] = [other_law(ind[a], rng, laws)] * length
    return (ind,)


def mut_delete_run(ind: Individual, rng: random.Random) -> tuple[Individual]:
    """Remove one run by extending its left or right neighbour over it (two switches become
    one, or the first/last switch disappears)."""
    rs = runs(ind)
    if len(rs) < 2:
        return (ind,)
    j = rng.randrange(len(rs))
    law, a, b = rs[j]
    if j == 0:
        fill = rs[1][0]
    elif j == len(rs) - 1:
        fill = rs[j - 1][0]
    else:
        fill = rs[j - 1][0] if rng.random() < 0.5 else rs[j + 1][0]
    ind[a:b] = [fill] * (b - a)
    return (ind,)


def mut_hold_suffix(ind: Individual, rng: random.Random, laws: Sequence[int] = LAWS,
                    min_start: int = 1) -> tuple[Individual]:
    """Hold one law from a random gene to the end: ``ind[p:] = law`` with p uniform in
    min_start..n-1 and law uniform in ``laws``.

    Why: once the robot is near the goal, every further switch of a random sequence kicks
    the uncontrolled coordinate away again (law 2 is singular at theta = pi), and gene-wise
    mutation needs hundreds of draws to clear the chatter; this move clears it at once and
    later moves (shift, insert) tune where the hold starts and add corrective pulses.
    """
    n = len(ind)
    if n < 2:
        return (ind,)
    p = rng.randint(min(max(1, min_start), n - 1), n - 1)
    law = rng.choice(list(laws))
    ind[p:] = [law] * (n - p)
    return (ind,)


DEFAULT_MUTATION_WEIGHTS = {"shift": 0.5, "flip": 0.1, "insert": 0.25, "delete": 0.15}


def mut_runs(ind: Individual, rng: random.Random, weights: dict[str, float] | None = None,
             max_shift: int = 30, max_insert: int = 40) -> tuple[Individual]:
    """One run-level mutation chosen by ``weights`` (default DEFAULT_MUTATION_WEIGHTS:
    shift 0.5, flip 0.1, insert 0.25, delete 0.15)."""
    w = weights or DEFAULT_MUTATION_WEIGHTS
    kind = rng.choices(list(w), weights=list(w.values()))[0]
    if kind == "shift":
        return mut_shift_boundary(ind, rng, max_shift)
    if kind == "flip":
        return mut_flip_run(ind, rng)
    if kind == "insert":
        return mut_insert_run(ind, rng, max_insert)
    if kind == "delete":
        return mut_delete_run(ind, rng)
    raise ValueError(f"unknown mutation {kind!r}")


# --------------------------------------------------------------------------- crossover


def cx_switch_points(ind1: Individual, ind2: Individual, rng: random.Random,
                     points: int = 2) -> tuple[Individual, Individual]:
    """One- or two-point crossover whose cut points are switch positions of either parent.

    Cutting where a parent already switches creates at most one new switch per cut, so the
    children keep the parents' runs.  With fewer candidate cuts than ``points`` (or none)
    the parents are returned unchanged.
    """
    if len(ind1) != len(ind2):
        raise ValueError("parents of different lengths")
    cands = sorted(set(switch_positions(ind1)) | set(switch_positions(ind2)))
    if len(cands) < points:
        return ind1, ind2
    cuts = sorted(rng.sample(cands, points))
    a, b = (cuts[0], len(ind1)) if points == 1 else (cuts[0], cuts[1])
    ind1[a:b], ind2[a:b] = ind2[a:b], ind1[a:b]
    return ind1, ind2
