"""ctypes binding of the native driver (libsctm_native): the same C model and controller as
PPRSCTM.fmu with no FMI boundary: the limit the benchmarks compare against, and the policy's
training episodes (bit for bit PPRSCTM's own loop)."""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import Any

import numpy as np

from .fmus import FMU_DIR_ENV, package_file
from .scenario import Scenario
from .scenario_fmu import obstacle_values

MAX_OBSTACLES = 32
MAX_VERTICES = 128


class PPRParams(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("m_x", "m_y", "m", "l_g", "I", "d_x", "d_y", "d_theta")]


class SCTMSettings(ctypes.Structure):
    """Mirror of SCTMSettings in fmu_src/model/sctm.h (size checked at load)."""

    _fields_ = [
        ("robot", PPRParams),
        ("Kp", ctypes.c_double * 3), ("Kv", ctypes.c_double * 3), ("goal", ctypes.c_double * 6),
        ("f_max", ctypes.c_double), ("det_min", ctypes.c_double),
        ("n_obstacles", ctypes.c_int),
        ("obstacle_x", ctypes.c_double * MAX_OBSTACLES), ("obstacle_y", ctypes.c_double * MAX_OBSTACLES),
        ("obstacle_kind", ctypes.c_int * MAX_OBSTACLES), ("obstacle_first", ctypes.c_int * MAX_OBSTACLES),
        ("obstacle_count", ctypes.c_int * MAX_OBSTACLES),
        ("vertex_x", ctypes.c_double * MAX_VERTICES), ("vertex_y", ctypes.c_double * MAX_VERTICES),
        ("ellipse_a", ctypes.c_double * 3), ("ellipse_b", ctypes.c_double * 3),
        ("check_link", ctypes.c_int * 3),
        ("arm_length", ctypes.c_double),
        ("det_guard", ctypes.c_double), ("swing_guard", ctypes.c_double),
        ("dls_lambda", ctypes.c_double * 3), ("dls_sigma", ctypes.c_double), ("smooth_limit", ctypes.c_int),
        ("energy_sums", ctypes.c_int),
    ]


POLICY_RULES, POLICY_INPUTS = 12, 6


class SCTMPolicy(ctypes.Structure):
    """Mirror of SCTMPolicy in fmu_src/model/policy.h (size checked at load)."""

    _fields_ = [
        ("n_rules", ctypes.c_int), ("inference", ctypes.c_int), ("used", ctypes.c_int * POLICY_INPUTS),
        ("centre", (ctypes.c_double * POLICY_INPUTS) * POLICY_RULES),
        ("width", (ctypes.c_double * POLICY_INPUTS) * POLICY_RULES),
        ("law", ctypes.c_int * POLICY_RULES), ("hysteresis", ctypes.c_double), ("dwell", ctypes.c_double),
    ]

    @classmethod
    def of(cls, policy: Any) -> "SCTMPolicy":
        """The C struct of a ``sctm_cosim.policy.Policy``."""
        from .policy.spec import INFERENCES, INPUTS

        p = cls()
        p.n_rules, p.inference = len(policy.rules), INFERENCES.index(policy.inference)
        p.used[:] = [int(name in policy.inputs) for name in INPUTS]
        for r, rule in enumerate(policy.rules):
            p.centre[r][:] = list(rule.centre)
            p.width[r][:] = list(rule.width)
            p.law[r] = rule.law
        p.hysteresis, p.dwell = policy.hysteresis, policy.dwell
        return p


def library_path() -> Path:
    """The library beside the FMUs of $SCTM_COSIM_FMU_DIR (a CMake build folder), else the package's."""
    override = os.environ.get(FMU_DIR_ENV)
    path = (Path(override) / "libsctm_native.so") if override else package_file("native/libsctm_native.so")
    if path is None or not path.is_file():
        raise FileNotFoundError(f"{path or 'libsctm_native.so'} is missing: it is built by `pip install .` "
                                "(or a full CMake build of fmu_src)")
    return path


class NativeEvaluator:
    """Fitness of eq. (30) computed entirely in C, for the same candidates."""

    def __init__(self, scenario: Scenario) -> None:
        lib = ctypes.CDLL(str(library_path()))
        if lib.sctm_native_settings_size() != ctypes.sizeof(SCTMSettings):
            raise RuntimeError("SCTMSettings mirror does not match the C struct: update sctm_cosim/native.py")
        f = lib.sctm_native_fitness
        f.restype = ctypes.c_int
        dp = ctypes.POINTER(ctypes.c_double)
        f.argtypes = [ctypes.POINTER(SCTMSettings), dp, ctypes.c_double, ctypes.c_double,
                      ctypes.POINTER(ctypes.c_int), ctypes.c_int, ctypes.c_double, ctypes.c_double,
                      dp, dp, ctypes.c_double, dp, ctypes.POINTER(ctypes.c_int)]
        self._f = f
        self._lib = lib
        self._scenario = scenario
        s = scenario
        r = s.robot
        st = SCTMSettings()
        st.robot = PPRParams(r.m_x, r.m_y, r.m, r.l_g, r.I, r.d_x, r.d_y, r.d_theta)
        st.Kp[:] = list(s.controller.Kp)
        st.Kv[:] = list(s.controller.Kv)
        st.goal[:] = [*s.goal_q, *s.goal_qd]
        st.f_max, st.det_min = s.controller.f_max, s.controller.det_min
        st.n_obstacles = len(s.obstacles)
        for name, value in obstacle_values(s).items():   # "vertex_x[3]" -> st.vertex_x[2]
            field, index = name.rstrip("]").split("[")
            getattr(st, field)[int(index) - 1] = value
        for i, link in enumerate(s.links):
            st.ellipse_a[i], st.ellipse_b[i] = link.semi_axes(s.penalty.margin)
            st.check_link[i] = int(link.checked)
        st.arm_length = s.links[2].length
        st.det_guard, st.swing_guard = s.penalty.det_guard, s.penalty.swing_guard
        st.dls_lambda[:] = list(s.controller.dls_lambda)
        st.dls_sigma = s.controller.dls_sigma
        st.smooth_limit = int(s.controller.smooth_limit)
        self._settings = st
        self._z0 = (ctypes.c_double * 6)(*s.q0, *s.qd0)
        self._w = (ctypes.c_double * 6)(*s.weights.w)
        self._ws = (ctypes.c_double * 6)(*s.weights.w_star)
        self._args = (s.timing.integrator_step, s.timing.sample_period)
        self._n = s.gene_count
        self._gd = s.gene_duration
        self._t_split = (s.weights.switch_sample - 1) * s.timing.sample_period
        self._zeta = s.penalty.zeta
        self._genes = (ctypes.c_int * self._n)()
        self._out = ctypes.c_double()
        self._coll = ctypes.c_int()
        self._episode: Any = None

    def policy_episode(self, policy: Any, start: Any = None) -> tuple[float, int, int, list[float]]:
        """(fitness, collisions, switches, final state) of the scenario under ``policy`` (a
        ``Policy``, or its ``SCTMPolicy`` to skip the conversion), from ``start`` (the 6 start
        state values; None: the scenario's)."""
        lib = self._lib
        f = self._episode
        if f is None:
            if lib.sctm_native_policy_size() != ctypes.sizeof(SCTMPolicy):
                raise RuntimeError("SCTMPolicy mirror does not match the C struct: update sctm_cosim/native.py")
            f = lib.sctm_native_policy_episode
            dp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
            f.argtypes = [ctypes.POINTER(SCTMSettings), ctypes.POINTER(SCTMPolicy), dp, ctypes.c_double,
                          ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double, dp, dp, ctypes.c_double,
                          dp, dp, ip, ip]
            self._episode = f
        s = self._scenario
        z = (ctypes.c_double * 6)()
        z0 = self._z0 if start is None else (ctypes.c_double * 6)(*[float(v) for v in start])
        collisions, switches = ctypes.c_int(), ctypes.c_int()
        c_policy = policy if isinstance(policy, SCTMPolicy) else SCTMPolicy.of(policy)
        rc = f(ctypes.byref(self._settings), ctypes.byref(c_policy), z0, self._args[0],
               self._args[1], s.timing.t_end, self._t_split, s.min_dwell, self._w, self._ws, self._zeta, z,
               ctypes.byref(self._out), ctypes.byref(collisions), ctypes.byref(switches))
        return (self._out.value if rc == 0 else float("inf")), collisions.value, switches.value, list(z)

    def evaluate(self, genes: Any) -> tuple[float, int]:
        """(fitness, collisions) of one switching sequence; inf if it failed."""
        self._genes[:] = np.asarray(genes, dtype=np.int64).tolist()
        rc = self._f(ctypes.byref(self._settings), self._z0, self._args[0], self._args[1], self._genes,
                     self._n, self._gd, self._t_split, self._w, self._ws, self._zeta,
                     ctypes.byref(self._out), ctypes.byref(self._coll))
        return (self._out.value if rc == 0 else float("inf")), self._coll.value
