"""Rounding a relaxed law weighting to a schedule (issue #18, the third bullet).

Per gene interval j the relaxed problem gives weights ``alpha[j]`` over the L laws (>= 0, sum 1); a
schedule picks one law per interval, a one-hot ``omega[j]``. After Sager, Bock and Reinelt (2009) and
Sager, Jung and Kirches (2011) it is judged by its accumulated deviation ``D_k = sum_{j<k} (alpha_j -
omega_j) dt_j``: relaxed and rounded trajectories differ by at most a Lipschitz constant times
``max_k |D_k|_inf``. ``sum_up_rounding`` (SUR) keeps that below (1/2 + ... + 1/L) max dt but may
switch at every interval; ``cia_rounding`` (combinatorial integral approximation; pycombina is not on
the package index, so this is our own) minimises it subject to at most ``max_switches`` switches.

How. Within a run of law l, D's component l falls and the others rise, so ``|D|_inf`` peaks at the
ends of runs. On a uniform grid D after k intervals depends only on how many each law got, a lattice
point: the schedules with deviation <= eta are the lattice paths in a tube of half-width eta around
the relaxed integral, and a DP over (k, counts, last law) gives the fewest switches such a path
needs. Bisection over the values a deviation can take (``|a - n|``, a a relaxed integral, n an
integer) gives the exact optimum ("dp": proven, up to 1e-9 dt). A pass costs N times the tube's
section (~(2 eta)^(L-1)) states; above ``max_states`` (few switches, fractional alpha) DPs on coarser
grids (exact among schedules switching at block edges) first tighten the incumbent. Otherwise, and on
a non-uniform grid, a depth-first branch and bound over the intervals runs ("bnb", pycombina-like:
bound = deviation so far, children in SUR order, each node tries keeping its law to the end, a node
with one switch left is solved in closed form), proven only if it ends within ``node_limit`` nodes;
with one or two switches it runs first, as it usually ends. Incumbents: the best constant law, SUR on
grids coarsened until it respects the switch limit, and on a non-uniform grid the DP's schedule for
the grid taken as uniform.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
Counts = npt.NDArray[np.signedinteger[Any]]
"""Fewest switches per lattice state (int16; int32 past 32766), shape (L, W, ..., W): last law, then
the first L-1 counts as offsets in the tube's box."""
Windows = list[tuple[slice, ...]]   # per law, where in the padded buffer a step reads from

NEG_CLIP = 1e-9   # weights down to -NEG_CLIP (solver noise) are clipped to 0, lower ones are errors
SUM_TOL = 1e-9    # how far a row of alpha may sum away from 1
DP_TOL = 1e-9     # slack of the lattice DP's tube, in units of dt: its optimum is exact up to this


@dataclass(frozen=True)
class CIAResult:
    """A schedule from ``cia_rounding``: its law per interval, its max accumulated deviation (time units,
    as ``deviation``), its switch count, whether it is proven the minimum under the switch limit, the
    work done (DP lattice states, B&B nodes) and the method that gave it ("dp", "bnb", "constant")."""

    schedule: IntArray
    deviation: float
    switches: int
    proven_optimal: bool
    nodes: int
    method: str


def _check_alpha(alpha: npt.ArrayLike) -> FloatArray:
    """``alpha`` as a float (N, L) array, tiny negatives clipped; a clear ValueError otherwise."""
    a = np.array(alpha, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"alpha must be a 2-D array (intervals, laws), non-empty; got shape {a.shape}")
    if (bad := np.argwhere(~np.isfinite(a))).size:
        raise ValueError(f"alpha has a non-finite entry {a[tuple(bad[0])]} at interval {bad[0][0]}, "
                         f"column {bad[0][1]}")
    if (neg := np.argwhere(a < -NEG_CLIP)).size:
        raise ValueError(f"alpha has a negative entry {a[tuple(neg[0])]:.3g} at interval {neg[0][0]}, column "
                         f"{neg[0][1]} (weights must be >= 0; only down to -{NEG_CLIP:g} is clipped)")
    sums = a.sum(axis=1)
    if (off := np.flatnonzero(np.abs(sums - 1.0) > SUM_TOL)).size:
        raise ValueError(f"alpha's row {off[0]} sums to {float(sums[off[0]]):.12g}, not 1 (within "
                         f"{SUM_TOL:g}); {off.size} row(s) are off")
    return np.clip(a, 0.0, None)


def _check(alpha: npt.ArrayLike, dt: float | npt.ArrayLike, laws: Sequence[int]
           ) -> tuple[FloatArray, FloatArray, IntArray]:
    """All three inputs checked: alpha (N, L); dt (N,) positive and finite, a scalar meaning a uniform
    grid; laws (L,), the distinct law numbers of alpha's columns."""
    a, d = _check_alpha(alpha), np.array(dt, dtype=np.float64)
    n = a.shape[0]
    d = np.full(n, float(d)) if d.ndim == 0 else d
    if d.shape != (n,):
        raise ValueError(f"dt must be a number or an array of {n} interval lengths (one per row of alpha), "
                         f"got shape {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ValueError(f"dt must be positive and finite, got {d[~(np.isfinite(d) & (d > 0))][0]}")
    lw = np.array(laws)
    if lw.ndim != 1 or lw.size != a.shape[1]:
        raise ValueError(f"laws must name one law per column of alpha: {a.shape[1]} column(s) but laws = "
                         f"{np.atleast_1d(lw).tolist()}")
    if not np.issubdtype(lw.dtype, np.integer) or np.unique(lw).size != lw.size:
        raise ValueError(f"laws must be distinct integers, got {lw.tolist()}")
    return a, d, lw.astype(np.int64)


def _columns(schedule: npt.ArrayLike, laws: IntArray, n: int) -> IntArray:
    """A schedule of law numbers as column indices of alpha; ValueError on a wrong length or law."""
    s = np.asarray(schedule)
    if s.shape != (n,):
        raise ValueError(f"schedule must have one law per interval ({n}), got shape {s.shape}")
    cols = np.full(n, -1, dtype=np.int64)
    for c, law in enumerate(laws):
        cols[s == law] = c
    if np.any(cols < 0):
        raise ValueError(f"schedule has law {s[cols < 0][0].item()!r}, not one of {laws.tolist()}")
    return cols


def _max_dev(w: FloatArray, dt: FloatArray, cols: IntArray) -> float:
    """max_k |D_k|_inf for weighted alpha ``w = alpha * dt`` and column indices ``cols``."""
    d = w.copy()
    d[np.arange(cols.size), cols] -= dt
    return float(np.max(np.abs(np.cumsum(d, axis=0)), initial=0.0))


def deviation(alpha: npt.ArrayLike, schedule: npt.ArrayLike, dt: float | npt.ArrayLike,
              laws: Sequence[int] = (1, 2, 3)) -> float:
    """The max over k and the laws of |sum_{j<k} (alpha_j - omega_j) dt_j| for the one-hot ``omega`` of
    ``schedule`` (law numbers), in time units: what both roundings bound. By the run argument of the
    module docstring it is also the max over continuous time."""
    a, d, lw = _check(alpha, dt, laws)
    return _max_dev(a * d[:, None], d, _columns(schedule, lw, a.shape[0]))


def switches(schedule: npt.ArrayLike) -> int:
    """How many times consecutive entries of ``schedule`` differ."""
    s = np.asarray(schedule).ravel()
    return int(np.count_nonzero(s[1:] != s[:-1]))


def _sur_cols(w: FloatArray, dt: FloatArray) -> IntArray:
    """SUR on weighted alpha: each interval takes the column with the largest accumulated relaxed-minus-
    chosen integral, the lowest column on a tie (within 1e-12 dt, for determinism)."""
    acc = np.zeros(w.shape[1])
    cols = np.empty(w.shape[0], dtype=np.int64)
    for j in range(w.shape[0]):
        acc += w[j]
        cols[j] = c = int(np.flatnonzero(acc >= acc.max() - 1e-12 * dt[j])[0])
        acc[c] -= dt[j]
    return cols


def sum_up_rounding(alpha: npt.ArrayLike, dt: float | npt.ArrayLike,
                    laws: Sequence[int] = (1, 2, 3)) -> IntArray:
    """Sum-up rounding of ``alpha`` to a schedule of law numbers. Its max accumulated deviation is at
    most (1/2 + 1/3 + ... + 1/L) max(dt) for any alpha (the tight SUR constant for L laws, after Sager
    et al.), but it switches as often as alpha asks."""
    a, d, lw = _check(alpha, dt, laws)
    return lw[_sur_cols(a * d[:, None], d)]


def _incumbent(w: FloatArray, dt: FloatArray, max_sw: int) -> IntArray:
    """A good schedule with at most ``max_sw`` switches, cheaply: the best of the constant laws (the exact
    CIA for max_sw = 0) and of SUR on blocks of 1, 2, 4, ... intervals up to N/(max_sw + 1) (which
    cannot switch too often) that keep within the limit."""
    n = w.shape[0]
    consts = [np.full(n, c, dtype=np.int64) for c in range(w.shape[1])]
    best = min(consts, key=lambda cols: _max_dev(w, dt, cols))
    best_dev = _max_dev(w, dt, best)
    widest = -(-n // (max_sw + 1))
    sizes = sorted({min(2 ** i, widest) for i in range(int(math.log2(max(widest, 1))) + 2)})
    for b in sizes:
        blk = np.arange(n, dtype=np.int64) // b
        wb = np.zeros((int(blk[-1]) + 1, w.shape[1]))
        np.add.at(wb, blk, w)
        cols = _sur_cols(wb, np.bincount(blk, weights=dt).astype(np.float64))[blk]
        if switches(cols) <= max_sw and (dev := _max_dev(w, dt, cols)) < best_dev:
            best, best_dev = cols, dev
    return best


PAD = 2   # border of the DP's buffer: a step moves a count offset by -2..1 (-2 if a clipped negative dips)


@dataclass(frozen=True)
class _Tube:
    """The lattice of a uniform grid for a deviation eta (in units of dt): ``a[k]`` the relaxed integral
    after k intervals, ``lo``/``up`` per k and law the integer counts within eta of it; a state is a
    law and the first L-1 counts as offsets from ``lo`` in a box of side ``width``."""

    a: FloatArray
    lo: IntArray
    up: IntArray
    width: int
    grids: IntArray

    @staticmethod
    def make(a: FloatArray, eta: float) -> _Tube:
        """The tube of half-width eta (plus DP_TOL) around ``a``, shape (N+1, L)."""
        r = eta + DP_TOL
        k = np.arange(a.shape[0])[:, None]
        lo = np.maximum(np.ceil(a - r), 0).astype(np.int64)
        up = np.minimum(np.floor(a + r), k).astype(np.int64)
        width = int(math.floor(2 * r)) + 1
        return _Tube(a, lo, up, width, np.indices((width,) * (a.shape[1] - 1), dtype=np.int64))

    def outside(self, k0: int, k1: int) -> BoolArray:
        """Per step k in [k0, k1), the box points whose counts (the last law's too) leave the tube."""
        lo, up = self.lo[k0:k1], self.up[k0:k1]
        box = (slice(None),) + (None,) * (lo.shape[1] - 1)
        rest = (np.arange(k0, k1) - lo[:, :-1].sum(axis=1))[box]
        gsum = self.grids.sum(axis=0)[None]
        bad = (gsum < rest - up[:, -1][box]) | (gsum > rest - lo[:, -1][box])
        for i in range(lo.shape[1] - 1):
            bad |= self.grids[i][None] > (up[:, i] - lo[:, i])[box]
        return np.asarray(bad, dtype=np.bool_)

    def shifts(self, k: int, cache: dict[tuple[int, ...], Windows]) -> Windows:
        """Per law l, the window of step k's padded buffer holding, at each box point of step k+1, the
        value at counts minus e_l (memoised in ``cache`` by the move of ``lo``)."""
        dl = tuple((self.lo[k + 1, :-1] - self.lo[k, :-1]).tolist())
        if dl not in cache:
            cache[dl] = [tuple(slice(PAD + x - (i == law), PAD + x - (i == law) + self.width)
                               for i, x in enumerate(dl)) for law in range(len(dl) + 1)]
        return cache[dl]


def _step(m: Counts, pad: Counts, shifts: Windows, bad: BoolArray, inf: int) -> Counts:
    """Fewest switches per state after k+1 intervals from those after k (``m``): law l reaches counts n
    from n - e_l, free if it was l already, one switch more otherwise. ``pad``: a scratch buffer with
    an ``inf`` border; ``bad``: the states outside the tube."""
    s0 = m.min(axis=0)
    np.add(s0, m > s0, out=pad[(slice(None),) + (slice(PAD, -PAD),) * (m.ndim - 1)])
    out = np.empty_like(m)
    for law, window in enumerate(shifts):
        out[law] = pad[(law,) + window]
    np.copyto(out, m.dtype.type(inf), where=bad)   # values stay <= inf: no cap needed
    return out


def _forward(tube: _Tube, m: Counts, k0: int, k1: int, inf: int) -> Iterator[Counts]:
    """The DP arrays after k0+1, ..., k1 intervals, starting from ``m`` after k0."""
    pad = np.full(tuple(s + 2 * PAD if i else s for i, s in enumerate(m.shape)), inf, m.dtype)
    chunk = max(1, 2 ** 18 // m[0].size)
    cache: dict[tuple[int, ...], Windows] = {}
    for c0 in range(k0, k1, chunk):
        bad = tube.outside(c0 + 1, min(c0 + chunk, k1) + 1)
        for k in range(c0, min(c0 + chunk, k1)):
            m = _step(m, pad, tube.shifts(k, cache), bad[k - c0], inf)
            yield m


def _feasible(tube: _Tube, max_sw: int, every: int) -> tuple[bool, int, dict[int, Counts]]:
    """Whether some schedule keeps |D|_inf within the tube with at most ``max_sw`` switches, the steps
    the pass took (it stops once no state is left) and the DP arrays every ``every`` steps."""
    n, n_laws = tube.a.shape[0] - 1, tube.a.shape[1]
    inf = max_sw + 1
    m = np.full((n_laws,) + (tube.width,) * (n_laws - 1), inf, np.int16 if inf < 2 ** 15 - 1 else np.int32)
    m[(slice(None),) + (0,) * (n_laws - 1)] = 0   # before the first interval: any law, no switch yet
    saved = {0: m}
    for k, m in enumerate(_forward(tube, m, 0, n, inf), start=1):
        if k % every == 0:
            saved[k] = m
        if k % 8 == 0 and m.min() > max_sw:
            return False, k, saved
    saved[n] = m
    return bool(m.min() <= max_sw), n, saved


def _backtrack(tube: _Tube, max_sw: int, saved: dict[int, Counts], every: int) -> IntArray:
    """The schedule (columns) of a feasible tube, from the end back: a state's predecessor has the same
    switch count and law, or one switch fewer and another law. Arrays between two saved ones are
    recomputed, so memory stays at about 2 sqrt(N) arrays."""
    n, n_laws = tube.a.shape[0] - 1, tube.a.shape[1]
    inf = max_sw + 1
    end = saved[n]
    law, *idx = (int(i) for i in np.unravel_index(int(np.argmin(end)), end.shape))
    counts = np.asarray(idx, dtype=np.int64) + tube.lo[n, :-1]
    value = int(end[(law, *idx)])
    cols = np.empty(n, dtype=np.int64)
    for seg in range((n - 1) // every, -1, -1):
        k0 = seg * every
        arrays = [saved[k0], *_forward(tube, saved[k0], k0, min(k0 + every, n), inf)]
        for k in range(min(k0 + every, n), k0, -1):
            cols[k - 1] = law
            if law < n_laws - 1:
                counts[law] -= 1
            prev = arrays[k - 1 - k0][(slice(None), *(counts - tube.lo[k - 1, :-1]))]
            if prev[law] != value:
                value -= 1
                law = int(np.flatnonzero(prev == value)[0])
    return cols


def _candidates(a: FloatArray, hi: float) -> FloatArray:
    """Every value <= hi of |a_{k,i} - n| for an integer n in [0, k], sorted, merged within DP_TOL: the
    optimal deviation (in dt units) is one of them."""
    k = np.arange(1, a.shape[0])[:, None, None]
    n = np.floor(a[1:, :, None]) + np.arange(-math.ceil(hi) - 1, math.ceil(hi) + 2)
    v = np.abs(a[1:, :, None] - n)
    v = np.sort(np.append(v[(v <= hi + DP_TOL) & (n >= 0) & (n <= k)], 0.0))
    return np.asarray(v[np.append(True, np.diff(v) > DP_TOL)], dtype=np.float64)


def _dp_cost(n: int, n_laws: int, eta: float) -> int:
    """Lattice states one DP pass visits for deviation eta (dt units)."""
    return int(n * n_laws * (math.floor(2 * (eta + DP_TOL)) + 1) ** (n_laws - 1))


def _dp_exact(alpha: FloatArray, max_sw: int, hi_cols: IntArray) -> tuple[IntArray, int]:
    """The CIA optimum on a uniform grid (dt = 1) by bisection over the candidate deviations, each a DP
    feasibility pass; ``hi_cols``: a schedule within the switch limit to start from."""
    n = alpha.shape[0]
    a = np.vstack([np.zeros(alpha.shape[1]), np.cumsum(alpha, axis=0)])
    ones = np.ones(n)
    hi = _max_dev(alpha, ones, hi_cols)
    cands = _candidates(a, hi)
    every = max(1, math.isqrt(n))
    lo_i, hi_i, states = -1, cands.size - 1, 0
    best: tuple[_Tube, dict[int, Counts]] | None = None
    while hi_i - lo_i > 1:
        mid = (lo_i + hi_i) // 2
        tube = _Tube.make(a, float(cands[mid]))
        ok, steps, saved = _feasible(tube, max_sw, every)
        states += _dp_cost(steps, alpha.shape[1], float(cands[mid]))
        if ok:
            hi_i, best = mid, (tube, saved)
        else:
            lo_i = mid
    if best is None:
        return hi_cols, states
    cols = _backtrack(best[0], max_sw, best[1], every)
    return (cols if _max_dev(alpha, ones, cols) <= hi else hi_cols), states


def _coarse_dp(a: FloatArray, max_sw: int, hi: float, max_states: int) -> IntArray | None:
    """On a uniform grid (dt = 1), the exact DP over blocks of b intervals, b about the smallest whose
    pass fits ``max_states`` (``hi``: a deviation reached on the fine grid); the intervals after the last
    full block keep the last law. The best schedule switching at block edges only; None if b = N/4
    does not fit."""
    n = a.shape[0]
    b = 2
    while b <= n // 4 and _dp_cost(n // b, a.shape[1], hi / b) > max_states:
        b += 1
    while b <= n // 4:
        nb = n // b
        ab = a[: nb * b].reshape(nb, b, -1).mean(axis=1)
        start = _incumbent(ab, np.ones(nb), max_sw)
        if _dp_cost(nb, a.shape[1], _max_dev(ab, np.ones(nb), start)) <= max_states:
            cb, _ = _dp_exact(ab, max_sw, start)
            return np.append(np.repeat(cb, b), np.full(n - nb * b, cb[-1]))
        b = math.ceil(1.5 * b)
    return None


def _last_switch(cums: tuple[FloatArray, FloatArray, FloatArray], d: list[float], law: int, k: int,
                 bound: float) -> tuple[float, int, int, int]:
    """The best completion after interval k (law ``law``, accumulated deviation ``d``) with one more
    switch: ``law`` on k+1..j-1, then c != law on j..N-1. By the run argument only D at the switch and
    at the end count, and D at the switch leaves ``bound`` for good once it does, so only the j before
    are weighed. ``cums``: prefix sums of w and dt, and per law the running max of dt minus w.
    Returns (its max |D|_inf after k, j, c, how many j were weighed); inf if none beats ``bound``."""
    w_cum, t_cum, t_minus = cums
    n = t_cum.size - 1
    lim = [int(np.searchsorted(w_cum[:, i], bound - d[i] + w_cum[k + 1, i]))
           for i in range(len(d)) if i != law]
    lim.append(int(np.searchsorted(t_minus[:, law], bound + d[law] + t_minus[k + 1, law])))
    j = np.arange(k + 1, min(n, *lim))
    if j.size == 0:
        return math.inf, n, law, 0
    at = np.asarray(d) + (w_cum[j] - w_cum[k + 1])
    at[:, law] -= t_cum[j] - t_cum[k + 1]
    end = at + (w_cum[n] - w_cum[j])
    peak, rest_t, mag = np.abs(at).max(axis=1), t_cum[n] - t_cum[j], np.abs(end)
    best = (math.inf, n, law, int(j.size))
    for c in range(at.shape[1]):
        if c == law:
            continue
        np.maximum(peak, np.abs(end[:, c] - rest_t), out=at[:, c])   # at[:, c] is scratch now
        v = at[:, c] if mag.shape[1] == 1 else np.maximum(at[:, c], np.delete(mag, c, 1).max(1))
        i = int(np.argmin(v))
        if v[i] < best[0]:
            best = (float(v[i]), int(j[i]), c, int(j.size))
    return best


def _bnb(w: FloatArray, dt: FloatArray, max_sw: int, start: IntArray, node_limit: int
         ) -> tuple[IntArray, bool, int]:
    """Depth-first branch and bound over the intervals from the incumbent ``start``: a node is
    (interval, law, D after it, switches, deviation so far), cut once that deviation reaches the
    incumbent's. Every node tries keeping its law to the end; a node with one switch left is solved
    exactly (``_last_switch``; it counts as 20 nodes plus one per ten completions weighed, about its
    cost). Returns the best schedule, whether the tree was exhausted (then it is optimal), the nodes."""
    n, n_laws = w.shape
    w_cum = np.vstack([np.zeros(n_laws), np.cumsum(w, axis=0)])
    t_cum = np.append(0.0, np.cumsum(dt))
    cums = (w_cum, t_cum, np.maximum.accumulate(t_cum[:, None] - w_cum, axis=0))
    wl, dtl = w.tolist(), dt.tolist()
    rest_w, rest_t = (w_cum[n] - w_cum).tolist(), (t_cum[n] - t_cum).tolist()
    best, best_dev = start.copy(), _max_dev(w, dt, start)
    tol = 1e-12 * float(dt.max())
    path, nodes = [0] * n, 0
    stack = [(0, c, [0.0] * n_laws, 0, 0.0) for c in sorted(range(n_laws), key=lambda c: (wl[0][c], -c))]
    while stack:
        if nodes >= node_limit:
            return best, False, nodes
        k, law, before, sw, dev = stack.pop()
        nodes += 1
        d = [b + x for b, x in zip(before, wl[k])]
        d[law] -= dtl[k]
        dev = max(dev, max(map(abs, d)))
        if dev >= best_dev - tol:
            continue
        path[k] = law
        end = [x + r for x, r in zip(d, rest_w[k + 1])]
        end[law] -= rest_t[k + 1]
        if (v := max(dev, max(map(abs, end)))) < best_dev - tol:   # keep `law` to the end
            best_dev, best = v, np.array(path[: k + 1] + [law] * (n - k - 1), dtype=np.int64)
        if k == n - 1 or sw == max_sw:
            continue
        if sw == max_sw - 1:
            v, j, c, weighed = _last_switch(cums, d, law, k, best_dev - tol)
            nodes += 20 + weighed // 10   # about its cost in nodes
            if max(v, dev) < best_dev - tol:
                best_dev = max(v, dev)
                best = np.array(path[: k + 1] + [law] * (j - k - 1) + [c] * (n - j), dtype=np.int64)
            continue
        score = [x + y for x, y in zip(d, wl[k + 1])]
        for c in sorted(range(n_laws), key=lambda c: (score[c], -c)):   # the best is popped first
            stack.append((k + 1, c, d, sw + (c != law), dev))
    return best, True, nodes


def _lattice(a: FloatArray, max_sw: int, start: IntArray, max_states: int) -> tuple[IntArray, bool, int]:
    """On a uniform grid (dt = 1): the exact DP if one pass fits ``max_states`` lattice states, else
    coarse DPs improve ``start`` (a tighter tube) until it fits. Returns the schedule, whether it is
    the exact optimum, and the DP states visited."""
    (n, n_laws), ones = a.shape, np.ones(a.shape[0])
    hi = _max_dev(a, ones, start)
    for _ in range(4):
        if _dp_cost(n, n_laws, hi) <= max_states:
            cols, states = _dp_exact(a, max_sw, start)
            return cols, True, states
        coarse = _coarse_dp(a, max_sw, hi, max_states)
        if coarse is None or _max_dev(a, ones, coarse) >= hi:
            break
        start, hi = coarse, _max_dev(a, ones, coarse)
    return start, False, 0


def _uniform_auto(a: FloatArray, max_sw: int, start: IntArray, max_states: int, node_limit: int
                  ) -> tuple[IntArray, bool, int, str]:
    """Method "auto" on a uniform grid (dt = 1): with one or two switches the B&B first (it usually
    finishes: a node with one switch left is solved in closed form), then ``_lattice``, and if that is
    not exact the B&B from its schedule."""
    ones, work = np.ones(a.shape[0]), 0
    if max_sw <= 2:
        start, proven, work = _bnb(a, ones, max_sw, start, node_limit)
        if proven:
            return start, True, work, "bnb"
    cols, exact, states = _lattice(a, max_sw, start, max_states)
    if exact:
        return cols, True, work + states, "dp"
    cols, proven, nodes = _bnb(a, ones, max_sw, cols, node_limit)
    return cols, proven, work + nodes, "bnb"


def cia_rounding(alpha: npt.ArrayLike, dt: float | npt.ArrayLike, max_switches: int,
                 laws: Sequence[int] = (1, 2, 3), *, method: str = "auto",
                 max_states: int = 60_000_000, node_limit: int = 150_000) -> CIAResult:
    """Combinatorial integral approximation: the schedule with at most ``max_switches`` law changes that
    minimises the max accumulated deviation from ``alpha`` (see the module docstring). ``method``:
    "auto" (on a uniform grid the exact DP when a pass visits at most ``max_states`` lattice states,
    maybe after coarse DPs tightened the tube; else the B&B), "dp" (uniform grid only, whatever the
    cost) or "bnb" (at most ``node_limit`` nodes; proven only if the tree is exhausted). The switch
    limit always holds; max_switches = 0 gives the best constant law."""
    a, d, lw = _check(alpha, dt, laws)
    if isinstance(max_switches, bool) or not isinstance(max_switches, (int, np.integer)) or max_switches < 0:
        raise ValueError(f"max_switches must be a non-negative integer, got {max_switches!r}")
    if method not in ("auto", "dp", "bnb"):
        raise ValueError(f"method must be 'auto', 'dp' or 'bnb', got {method!r}")
    n, n_laws = a.shape
    max_sw = min(int(max_switches), n - 1)
    uniform = bool(np.all(np.abs(d - d[0]) <= 1e-12 * d[0]))
    if method == "dp" and not uniform:
        raise ValueError("method='dp' needs a uniform grid (one dt for every interval)")
    w = a * d[:, None]
    start = _incumbent(w, d, max_sw)
    if max_sw == 0 or n_laws == 1:
        cols, proven, nodes, used = start, True, n_laws, "constant"
    elif method == "dp":
        (cols, nodes), proven, used = _dp_exact(a, max_sw, start), True, "dp"
    elif method == "auto" and uniform:
        cols, proven, nodes, used = _uniform_auto(a, max_sw, start, max_states, node_limit)
    else:
        if method == "auto" and max_sw > 2:   # the uniform-grid optimum: a good start if near-uniform
            guess = _lattice(a, max_sw, _incumbent(a, np.ones(n), max_sw), max_states)[0]
            start = min((start, guess), key=lambda cols: _max_dev(w, d, cols))
        (cols, proven, nodes), used = _bnb(w, d, max_sw, start, node_limit), "bnb"
    return CIAResult(lw[cols], _max_dev(w, d, cols), switches(cols), proven, nodes, used)
