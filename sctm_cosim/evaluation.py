"""Evaluate a switching sequence through PPRSCTM.fmu: fitness of eq. (30)
and full trajectories.

The fast path crosses the FMI boundary once per law switch: the FMU
accumulates the squared errors and the obstacle penalty at every sample
instant, and the evaluator weights those running sums (eq. 32 switches the
weights once, so the sums are read at the switch and at the end).
"""

from __future__ import annotations

import ctypes
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import numpy.typing as npt

from .dwell import hold_min_dwell
from .fmus import FMUError, FMUInstance, SetCall, fmu_path, package_file
from .prefix import KeptState, PrefixSettings, PrefixStore
from .scenario import Scenario
from .scenario_fmu import obstacle_values
from .scores import FAILED_FITNESS, weighted_sums

STATE_NAMES = ("x", "y", "theta", "vx", "vy", "omega")
SQ_ERR_NAMES = tuple(f"sq_err_sum[{i}]" for i in range(1, 7))
LAWS = (1, 2, 3)
"""Gene values: law numbers exactly as the FMU's `controller` input takes them."""
Genes = Sequence[int] | npt.NDArray[np.integer[Any]]
"""A candidate's genes (one law number per gene): a list, or an int array as the GA keeps them."""


@dataclass(frozen=True)
class Evaluation:
    """Fitness of one candidate and its parts (eq. 30)."""

    total: float
    tracking: float
    penalty: float
    collisions: int  # sample instants with P_Total(k) > 0
    final_state: tuple[float, ...]
    switches: int
    error: str | None = None
    fragile: int = 0  # sample instants closing an interval of fragile law use (penalty guards)
    sensitivity: float | None = None  # the twin's final deviation (twin_deviation); None: no twin
    # Evaluator(energy=True): PPRSCTM's effort_sum [N^2 s], energy_sum [J], saturated_time [s]
    effort: float | None = None
    energy: float | None = None
    saturated_time: float | None = None
    # how deep inside the ellipses the penalised obstacle centres were, summed (PPRSCTM's penalty_depth)
    depth: float = 0.0
    # prefix reuse: the seconds of the horizon taken from a kept FMU state, not simulated
    reused: float = field(default=0.0, compare=False)

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class Trajectory:
    """A simulated run at t = 0 and every sample instant (and every switch)."""

    time: np.ndarray      # (T,)
    states: np.ndarray    # (T, 6): x, y, theta, vx, vy, omega
    forces: np.ndarray    # (T, 2): fx, fy at that state under the active law
    law: np.ndarray       # (T,): law active during the step that ended there
    sample: np.ndarray    # (T,) bool: the row is a sample instant k >= 1
    saturated: np.ndarray  # (T,) bool: a force hit f_max during the step


def fmu_start_values(s: Scenario) -> dict[str, float | int | bool]:
    """The PPRSCTM parameters and start values that a scenario sets."""
    r, c = s.robot, s.controller
    v: dict[str, float | int | bool] = {
        "m_x": r.m_x, "m_y": r.m_y, "m": r.m, "l_g": r.l_g, "I": r.I,
        "d_x": r.d_x, "d_y": r.d_y, "d_theta": r.d_theta,
        "f_max": c.f_max, "det_min": c.det_min,
        "smooth_limit": c.smooth_limit, "dls_sigma": c.dls_sigma,
        "det_guard": s.penalty.det_guard, "swing_guard": s.penalty.swing_guard,
        "twin_eps": s.penalty.twin_eps,
        "step_size": s.timing.integrator_step, "sample_period": s.timing.sample_period,
        "n_obstacles": len(s.obstacles), "arm_length": s.links[2].length, "min_dwell": s.min_dwell,
    }
    for name, value in zip(("x0", "y0", "theta0", "vx0", "vy0", "omega0"), (*s.q0, *s.qd0)):
        v[name] = value
    for name, value in zip(("x_d", "y_d", "theta_d", "vx_d", "vy_d", "omega_d"), (*s.goal_q, *s.goal_qd)):
        v[name] = value
    for i in range(3):
        v[f"dls_lambda[{i + 1}]"] = c.dls_lambda[i]
        v[f"Kp[{i + 1}]"] = c.Kp[i]
        v[f"Kv[{i + 1}]"] = c.Kv[i]
    for i, link in enumerate(s.links):
        a, b = link.semi_axes(s.penalty.margin)
        v[f"ellipse_a[{i + 1}]"], v[f"ellipse_b[{i + 1}]"] = a, b
        v[f"check_link[{i + 1}]"] = bool(link.checked)
    v.update(obstacle_values(s))
    return v


_MASTER: Callable[..., int] | None = None
_MASTER_FREE: Callable[..., int] | None = None
MASTER_CHUNK_STEPS = 200_000
"""A candidate of more RK4 steps is run by the C master in pieces of at most this many (about
0.1 s each), so that a signal is answered while it runs (``Evaluator._pieces``)."""


def load_master() -> Callable[..., int]:
    """The C master loop (native/libsctm_master), built with the FMUs."""
    global _MASTER, _MASTER_FREE
    if _MASTER is None:
        path = package_file(f"native/{_shared_name('sctm_master')}")
        if path is None:
            raise FileNotFoundError("native/libsctm_master is missing: it is built with the FMUs by "
                                    "`pip install .`; or use Evaluator(..., master='python')")
        lib = ctypes.CDLL(str(path))
        fn = lib.sctm_master_run
        fn.restype = ctypes.c_int
        vp = ctypes.c_void_p
        fn.argtypes = [vp, vp, vp, vp, ctypes.c_uint, ctypes.c_int, vp, vp, ctypes.c_int,
                       ctypes.POINTER(ctypes.c_double), ctypes.c_int, ctypes.POINTER(ctypes.c_uint),
                       ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double),
                       vp, ctypes.c_int, vp, vp, ctypes.c_int]
        free = lib.sctm_master_free_states
        free.restype = ctypes.c_int
        free.argtypes = [vp, vp, ctypes.c_int, vp]
        _MASTER = fn
        _MASTER_FREE = free
    return _MASTER


def _shared_name(base: str) -> str:
    if sys.platform == "win32":
        return f"{base}.dll"
    return f"lib{base}.dylib" if sys.platform == "darwin" else f"lib{base}.so"


def run_starts(genes: np.ndarray) -> np.ndarray:
    """The genes where the runs of equal genes start (the first is 0)."""
    starts = np.empty(len(genes), dtype=bool)
    starts[0] = True
    np.not_equal(genes[1:], genes[:-1], out=starts[1:])
    return np.flatnonzero(starts)


def switch_points(genes: np.ndarray, gene_duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Start times and laws of the runs of equal genes."""
    starts = run_starts(genes)
    return starts * gene_duration, genes[starts]


class Evaluator:
    """Holds one PPRSCTM instance for a scenario and evaluates candidates on it.

    Each candidate starts from fmi2Reset, or from a kept state of a prefix it shares with an
    earlier candidate (prefix reuse), which gives bit for bit the same result, so evaluations
    are independent and repeatable.  Use as a context manager, or call close().
    """

    def __init__(self, scenario: Scenario, fmu: str | Path | None = None, master: str = "c",
                 energy: bool = False, prefix_reuse: bool | PrefixSettings = True, policy: Any = None) -> None:
        """``energy``: also sum the control effort, the mechanical energy and the time saturated
        (PPRSCTM's energy_sums: one more law evaluation a sample); the fitness is the same.
        ``prefix_reuse``: keep FMU states at switches and start a candidate from its longest
        kept prefix (``prefix.PrefixStore``; True: ``PrefixSettings.for_genes``); needs the C
        master, and is off for a candidate the master runs in pieces.  ``policy``: a
        ``policy.Policy`` that PPRSCTM runs instead of the genes' laws (its parameters join the
        start values; switches and the trajectory's law come from the FMU; no prefix reuse; the
        scenario's robustness measures are off: they rank the GA's schedules)."""
        self.scenario = scenario = scenario if policy is None else scenario.without_robustness()
        self.energy = bool(energy)
        self.policy = policy
        self.start_values = (fmu_start_values(scenario) | ({"energy_sums": True} if energy else {})
                             | (policy.fmu_parameters() if policy is not None else {}))
        """The parameters and start values set on the FMU before each candidate (replace the dict,
        not its items, to change them: it is prepared again when it is another object)."""
        self._prepared_for: dict[str, float | int | bool] | None = None
        self._prepared: list[SetCall] = []
        self.fmu = FMUInstance(fmu or fmu_path("PPRSCTM"), instance_name=f"sctm_{scenario.name}")
        f = self.fmu
        t = scenario.timing
        self.t_end = t.t_end
        self.n_samples = t.n_samples
        self.gene_duration = scenario.gene_duration
        self.t_split = (scenario.weights.switch_sample - 1) * t.sample_period
        self._w = tuple(float(x) for x in scenario.weights.w)
        self._w_star = tuple(float(x) for x in scenario.weights.w_star)
        self._zeta = float(scenario.penalty.zeta)
        self._controller_vr = f.vrs(["controller"])
        self._law = (ctypes.c_int * 1)()
        self._sums_vr = f.vrs([*SQ_ERR_NAMES, "penalty_sum"])
        # The running sums are read at the weight switch (if inside the run) and the end.
        self._read_times = (ctypes.c_double * (2 if self.t_split > 0 else 1))(
            *([self.t_split] if self.t_split > 0 else []), self.t_end)
        self._reads_c = (ctypes.c_double * (7 * len(self._read_times)))()
        self._reads: Sequence[Sequence[float]] = []
        if master not in ("c", "python"):
            raise ValueError(f"master = {master!r}: choose 'c' (the C loop) or 'python'")
        self._master = load_master() if master == "c" else None
        if self._master is not None:
            self._fn_do_step = f.function_pointer("fmi2DoStep")
            self._fn_set_integer = f.function_pointer("fmi2SetInteger")
            self._fn_get_real = f.function_pointer("fmi2GetReal")
        self._state_vr = f.vrs([*STATE_NAMES, "twin_deviation", "penalty_depth"])
        self._state = (ctypes.c_double * 8)()
        self._counts_vr = f.vrs(["penalised_samples", "sample_count", "fragile_samples"])
        self._counts = (ctypes.c_int * 3)()
        self._energy_vr = f.vrs(["effort_sum", "energy_sum", "saturated_time"])
        self._energy = (ctypes.c_double * 3)()
        self._traj_vr = f.vrs([*STATE_NAMES, "fx", "fy"])
        self._traj_out = (ctypes.c_double * 8)()
        self._traj_view = np.ctypeslib.as_array(self._traj_out)   # the same memory, as numpy
        self._sat_vr = f.vrs(["saturated"])
        self._sat = (ctypes.c_int * 1)()
        self._policy_vr = f.vrs(["active_law", "switch_count"])
        self._policy_out = (ctypes.c_int * 2)()
        self.prefix: PrefixStore | None = None
        """The kept states (None: prefix reuse is off)."""
        if prefix_reuse is not False and self._master is not None and policy is None:
            self._keep_prefixes(prefix_reuse if isinstance(prefix_reuse, PrefixSettings)
                                else PrefixSettings.for_genes(scenario.gene_count))
        self._whole_call = self.t_end / t.integrator_step <= MASTER_CHUNK_STEPS
        self._resumed_at = 0.0   # the last candidate's start time (prefix reuse), for Evaluation.reused

    def _keep_prefixes(self, settings: PrefixSettings) -> None:
        self._to_free: list[int] = []
        # the reads still to do after a resume that has done the first k, and their buffer
        self._read_times_np = np.array(self._read_times)
        self._suffix_reads = [((ctypes.c_double * (len(self._read_times) - k))(*self._read_times[k:]),
                               (ctypes.c_double * (7 * (len(self._read_times) - k)))())
                              for k in range(len(self._read_times) + 1)]
        self.prefix = PrefixStore(settings, self.scenario.gene_count)
        self._fn_get_state = self.fmu.function_pointer("fmi2GetFMUstate")
        self._fn_free_state = self.fmu.function_pointer("fmi2FreeFMUstate")
        self._set_state = self.fmu.set_fmu_state_raw

    # -- candidates -------------------------------------------------------
    def check_genes(self, genes: Genes) -> npt.NDArray[np.int64]:
        """Genes as an int array; refuses a wrong length or a law number out of 0..3."""
        g = np.asarray(genes)
        n = self.scenario.gene_count
        if g.ndim != 1 or g.shape[0] != n:
            raise ValueError(f"a candidate needs {n} genes (scenario {self.scenario.name}), got shape {g.shape}")
        if g.dtype.kind not in "iu":
            if not np.all(np.isfinite(g)) or np.any(g != np.round(g)):
                raise ValueError("genes must be whole law numbers 1, 2, 3 (0 = actuators off)")
            g = g.astype(np.int64)
        if g.min() < 0 or g.max() > 3:   # two reductions; the masks only to name the gene
            bad = np.flatnonzero((g < 0) | (g > 3))
            raise ValueError(
                f"gene {bad[0]} is {g[bad[0]]}: a gene is a law number 1 = (x, y), 2 = (y, theta), "
                "3 = (x, theta), or 0 = actuators off"
            )
        g = g.astype(np.int64, copy=False)
        return hold_min_dwell(g, self.scenario.min_dwell_genes)   # the schedule the FMU may run

    def _start(self) -> None:
        if self._prepared_for is not self.start_values:   # built once, not per candidate
            self._prepared = self.fmu.prepare_values(self.start_values)
            self._prepared_for = self.start_values
        self.fmu.start(self._prepared, stop_time=self.t_end)

    def evaluate(self, genes: Genes) -> Evaluation:
        """Fitness of eq. (30) for one switching sequence.

        A failing simulation (FMU error, non-finite state) gives FAILED_FITNESS
        with the FMU's reason in `error`; it never raises for a valid sequence.
        """
        g = self.check_genes(genes)
        starts = run_starts(g)
        laws = g[starts]
        bounds = np.empty(len(starts) + 1)   # the switch times and t_end
        np.multiply(starts, self.gene_duration, out=bounds[:-1])
        bounds[-1] = self.t_end
        f = self.fmu
        comp = f.component
        self._resumed_at = 0.0
        try:
            if self.prefix is not None and self._whole_call:
                self._run_reusing(g, starts, bounds, laws)
            else:
                self._start()
                if self._master is not None:
                    self._run_c(bounds, laws)
                else:
                    self._run_python(bounds, laws)
            f.check(f.get_real_raw(comp, self._state_vr, 8, self._state), "fmi2GetReal")
            f.check(f.get_integer_raw(comp, self._counts_vr, 3, self._counts), "fmi2GetInteger")
            if self.energy:
                f.check(f.get_real_raw(comp, self._energy_vr, 3, self._energy), "fmi2GetReal")
            if self.policy is not None:
                f.check(f.get_integer_raw(comp, self._policy_vr, 2, self._policy_out), "fmi2GetInteger")
        except FMUError as exc:
            return Evaluation(FAILED_FITNESS, FAILED_FITNESS, FAILED_FITNESS, 0,
                              (math.nan,) * 6, len(starts) - 1, error=str(exc), reused=self._resumed_at)
        if self._counts[1] != self.n_samples:
            raise RuntimeError(f"the FMU took {self._counts[1]} samples, expected {self.n_samples}")
        reads = self._reads
        before = reads[0] if len(reads) == 2 else [0.0] * 7
        total, tracking, penalty = weighted_sums(before, reads[-1], self._w, self._w_star, self._zeta)
        twin = self.scenario.penalty.twin_eps
        effort, energy, saturated = (tuple(self._energy) if self.energy else (None, None, None))
        switches = int(self._policy_out[1]) if self.policy is not None else len(starts) - 1
        return Evaluation(total, tracking, penalty, int(self._counts[0]), tuple(self._state[:6]),
                          switches, fragile=int(self._counts[2]),
                          sensitivity=self._state[6] if twin > 0 else None,
                          effort=effort, energy=energy, saturated_time=saturated, depth=self._state[7],
                          reused=self._resumed_at)

    def _run_reusing(self, g: np.ndarray, starts: np.ndarray, bounds: np.ndarray, laws: np.ndarray) -> None:
        """The C master run from the candidate's longest kept prefix (or from t = 0: the time it
        starts at is ``_resumed_at``), keeping the states at its save points beyond it."""
        store = self.prefix
        assert store is not None
        if self._prepared_for is not self.start_values:   # other parameters: no kept state is valid
            self._free_states(store.clear(), now=True)
        key = g.astype(np.int8).tobytes()
        points = store.save_points(starts)
        hit = store.find(key, starts, points)
        first = 0
        before: tuple[tuple[float, ...], ...] = ()
        if hit is None:
            self._start()
        else:
            i, kept = hit
            self.fmu.check(self._set_state(self.fmu.component, kept.state), "fmi2SetFMUstate")
            first, before, points = int(points[i]), kept.reads, points[i + 1:]
        self._resumed_at = float(bounds[first])
        done = len(before)   # the reads before t0 (those at times <= t0)
        read_times, out = self._suffix_reads[done]
        states = (ctypes.c_void_p * len(points))()
        try:
            self._master_call(bounds[first:], laws[first:], read_times, out,
                              (points - first - 1).astype(np.int32), states)
        finally:
            reads = (*before, *(tuple(out[k * 7:(k + 1) * 7]) for k in range(len(read_times))))
            if len(points):   # reached states (a failed run keeps those before its failure)
                made = np.searchsorted(self._read_times_np, bounds[points], side="right").tolist()
                self._free_states(store.add_all(key, [
                    KeptState(state, j, reads[:m]) for state, j, m in zip(states, starts[points].tolist(), made)
                    if state is not None]))
        self._reads = reads

    def _free_states(self, states: list[int], now: bool = False) -> None:
        """Free kept states, in batches of one C call."""
        self._to_free += states
        if self._to_free and (now or len(self._to_free) >= 256):
            assert _MASTER_FREE is not None
            batch = (ctypes.c_void_p * len(self._to_free))(*self._to_free)
            self._to_free = []
            self.fmu.check(_MASTER_FREE(self.fmu.component, self._fn_free_state, len(batch), batch),
                           "fmi2FreeFMUstate")

    def _run_c(self, bounds: np.ndarray, laws: np.ndarray) -> None:
        """The switch loop in C (native/libsctm_master), same FMI calls as _run_python; a long
        candidate in pieces (``_pieces``)."""
        pieces = self._pieces(bounds, laws)
        if len(pieces) == 1:
            self._master_call(bounds, laws, self._read_times, self._reads_c)
            self._reads = [self._reads_c[i * 7:(i + 1) * 7] for i in range(len(self._read_times))]
            return
        reads: list[list[float]] = []
        for piece, piece_laws in pieces:
            times = [t for t in self._read_times if piece[0] < t <= piece[-1]]
            out = (ctypes.c_double * (7 * len(times)))()
            self._master_call(piece, piece_laws, (ctypes.c_double * len(times))(*times), out)
            reads += [out[i * 7:(i + 1) * 7] for i in range(len(times))]
        self._reads = reads

    def _pieces(self, bounds: np.ndarray, laws: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """The candidate as consecutive master calls of at most MASTER_CHUNK_STEPS RK4 steps each, so
        the interpreter runs (and answers a signal) between them.  The cuts are sample instants,
        where the FMU's steps land anyway: the integration is bit for bit the one of a single call."""
        h, ts = self.scenario.timing.integrator_step, self.scenario.timing.sample_period
        if self.t_end / h <= MASTER_CHUNK_STEPS:
            return [(bounds, laws)]
        every = max(1, int(MASTER_CHUNK_STEPS * h / ts))
        cuts = np.arange(every, self.n_samples, every) * ts   # k * T, as the FMU computes them
        merged = np.union1d(bounds, cuts)
        merged_laws = laws[np.searchsorted(bounds, merged[:-1], side="right") - 1]
        edges = [0, *np.searchsorted(merged, cuts).tolist(), len(merged) - 1]
        return [(merged[a:b + 1], merged_laws[a:b]) for a, b in zip(edges[:-1], edges[1:]) if b > a]

    def _master_call(self, bounds: np.ndarray, laws: np.ndarray, read_times: ctypes.Array[ctypes.c_double],
                     out: ctypes.Array[ctypes.c_double], save_after: np.ndarray | None = None,
                     states: ctypes.Array[ctypes.c_void_p] | None = None) -> None:
        """One C master run; with ``save_after`` (segment indices), the states after those
        segments into ``states``."""
        assert self._master is not None   # only called with the C master loaded (_run_c)
        n = len(laws)
        t = np.ascontiguousarray(bounds, dtype=np.float64)
        v = np.ascontiguousarray(laws, dtype=np.int32)
        failed_at = ctypes.c_double()
        n_saves = 0 if save_after is None else len(save_after)
        st = self._master(
            self.fmu.component, self._fn_do_step, self._fn_set_integer, self._fn_get_real,
            self._controller_vr[0], n, t.ctypes.data, v.ctypes.data,
            len(read_times), read_times, 7, self._sums_vr, out, ctypes.byref(failed_at),
            self._fn_get_state if n_saves else None, n_saves,
            save_after.ctypes.data if n_saves else None, states if n_saves else None,   # type: ignore[union-attr]
            0 if self.prefix is not None else 1)
        if st > 1:
            raise FMUError(f"FMI call at t = {failed_at.value} returned {st}: {self.fmu.log.take()}")

    def _run_python(self, bounds: np.ndarray, laws: np.ndarray) -> None:
        """The switch loop in Python through fmpy's ctypes functions."""
        f = self.fmu
        comp = f.component
        do_step, set_int, get_real = f.do_step_raw, f.set_integer_raw, f.get_real_raw
        law, law_vr = self._law, self._controller_vr
        read_times = list(self._read_times)
        reads: list[list[float]] = []
        out = (ctypes.c_double * 7)()
        t = float(bounds[0])
        j = 0
        for end, k in zip(bounds[1:].tolist(), laws.tolist()):
            law[0] = k
            if set_int(comp, law_vr, 1, law) > 1:
                raise FMUError(f"fmi2SetInteger(controller = {k}): {f.log.take()}")
            while j < len(read_times) and read_times[j] <= end:
                if read_times[j] > t:
                    if do_step(comp, t, read_times[j] - t, 1) > 1:
                        raise FMUError(f"fmi2DoStep at t = {t}: {f.log.take()}")
                    t = read_times[j]
                f.check(get_real(comp, self._sums_vr, 7, out), "fmi2GetReal")
                reads.append(list(out))
                j += 1
            if end > t:
                if do_step(comp, t, end - t, 1) > 1:
                    raise FMUError(f"fmi2DoStep at t = {t}: {f.log.take()}")
                t = end
        self._reads = reads

    def simulate(self, genes: Genes) -> Trajectory:
        """The trajectory of one switching sequence at every sample instant.

        Raises FMUError if the simulation fails (with the FMU's reason).
        """
        g = self.check_genes(genes)
        times, laws = switch_points(g, self.gene_duration)
        ts = self.scenario.timing.sample_period
        sample_times = np.arange(1, self.n_samples + 1) * ts
        points = np.union1d(sample_times, times[1:])
        is_sample = np.isin(points, sample_times)
        f = self.fmu
        comp = f.component
        self._start()
        rows = len(points) + 1   # filled in place: a long run's rows are not Python objects
        values = np.empty((rows, 8))
        law_out = np.zeros(rows, dtype=np.int64)
        saturated = np.zeros(rows, dtype=bool)
        saturated[0] = self._read_row(values[0])
        law_at = np.searchsorted(times, points, side="left") - 1   # law active on (t_prev, t]
        t = 0.0
        current = None
        for row, (t_next, li) in enumerate(zip(points.tolist(), law_at.tolist()), start=1):
            k = int(laws[max(li, 0)])
            if k != current:
                self._law[0] = k
                f.check(f.set_integer_raw(comp, self._controller_vr, 1, self._law), f"fmi2SetInteger(controller = {k})")
                current = k
            f.check(f.do_step_raw(comp, t, t_next - t, 1), f"fmi2DoStep at t = {t}")
            t = t_next
            saturated[row] = self._read_row(values[row])
            if self.policy is None:
                law_out[row] = k
            else:   # the law the policy had in force at the end of the step
                f.check(f.get_integer_raw(comp, self._policy_vr, 2, self._policy_out), "fmi2GetInteger")
                law_out[row] = self._policy_out[0]
        return Trajectory(time=np.r_[0.0, points], states=values[:, :6], forces=values[:, 6:8], law=law_out,
                          sample=np.r_[False, is_sample], saturated=saturated)

    def _read_row(self, out: np.ndarray) -> bool:
        """The state and forces into ``out`` (8 values); returns the saturated flag."""
        f = self.fmu
        f.check(f.get_real_raw(f.component, self._traj_vr, 8, self._traj_out), "fmi2GetReal")
        f.check(f.get_boolean_raw(f.component, self._sat_vr, 1, self._sat), "fmi2GetBoolean")
        out[:] = self._traj_view
        return bool(self._sat[0])

    def close(self) -> None:
        """Free the FMU instance (and with it every kept state)."""
        if self.prefix is not None:   # the instance frees its states
            self.prefix.clear()
            self._to_free = []
        self.fmu.close()

    def __enter__(self) -> "Evaluator":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
