"""The generic partly stable law of fmu_src/model/psc.h (psc_control) against
numpy's eq. (6) for systems other than the PPR robot: random symmetric
positive definite M(q) with n = 2 .. 6 and m_u = 1 .. n - 1 actuators, every
choice of controlled coordinates.

psc_control solves eq. (6) in its inverse-dynamics form (no M^-1) and gets
det(Mc) from Jacobi's complementary-minor identity; numpy here takes eq. (6)
literally: N = rows `controlled` of inv(M), Mc = N's actuated columns,
F = solve(Mc, s*'' + N h), q'' = solve(M, [F; 0] - h)."""

from __future__ import annotations

import ctypes
import itertools
from pathlib import Path

import numpy as np
import pytest

from conftest import compile_shared

ROOT = Path(__file__).resolve().parents[1]
MAX_N = 6   # PSC_MAX_N in fmu_src/model/psc.h


@pytest.fixture(scope="module")
def psc(tmp_path_factory: pytest.TempPathFactory):
    f = compile_shared(tmp_path_factory.mktemp("psc"), "psc_wrapper", [ROOT / "tests" / "c" / "psc_wrapper.c"],
                       "-Wall", "-Wextra", "-Werror").psc_control_export
    dp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
    f.argtypes = [ctypes.c_int, ctypes.c_int, ip, dp, ctypes.c_double, dp, dp, ctypes.c_double,
                  ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_int, dp, dp, dp, ip]
    f.restype = None
    return f


def control(psc, M, h, controlled, sdd, det_min, f_max, dls_lambda=0.0, smooth=False, sigma=0.0):
    """psc_control through ctypes: (F, q'', det, near_singular, saturated)."""
    n, mu = len(h), len(controlled)
    d = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    M_, h_, s_ = d(M), d(h), d(sdd)
    c_ = np.ascontiguousarray(controlled, dtype=np.intc)
    F, qdd, det, flags = np.zeros(mu), np.zeros(n), ctypes.c_double(), np.zeros(2, dtype=np.intc)
    ptr = lambda a, t=ctypes.c_double: a.ctypes.data_as(ctypes.POINTER(t))  # noqa: E731
    psc(n, mu, ptr(c_, ctypes.c_int), ptr(M_), float(np.linalg.det(M)), ptr(h_), ptr(s_), det_min, dls_lambda,
        sigma, f_max, int(smooth), ptr(F), ptr(qdd), ctypes.byref(det), ptr(flags, ctypes.c_int))
    return F, qdd, det.value, bool(flags[0]), bool(flags[1])


def eq6(M, h, controlled, sdd, det_min, f_max, dls_lambda=0.0, smooth=False, sigma=0.0):
    """Eq. (6) as written, with damped least squares below det_min (or everywhere with
    dls_lambda > 0, faded by exp(-s^2 / (2 sigma^2)) with s Mc's smaller singular value where
    sigma > 0 and m_u <= 2) and the clip (or the smooth limit F / sqrt(1 + (F / f_max)^2))."""
    mu = len(controlled)
    N = np.linalg.inv(M)[list(controlled), :]
    Mc, rhs = N[:, :mu], sdd + N @ h
    det = np.linalg.det(Mc)
    if abs(det) >= det_min and not dls_lambda > 0:
        F = np.linalg.solve(Mc, rhs)
    else:
        lam = dls_lambda if dls_lambda > 0 else det_min ** (1.0 / mu)
        if dls_lambda > 0 and sigma > 0 and mu <= 2:
            s_min = np.linalg.svd(Mc, compute_uv=False).min()
            lam = max(lam * np.exp(-0.5 * s_min**2 / sigma**2), det_min ** (1.0 / mu))
        lam2 = lam**2
        F = Mc.T @ np.linalg.solve(Mc @ Mc.T + lam2 * np.eye(mu), rhs)
    F = F / np.sqrt(1.0 + (F / f_max) ** 2) if smooth else np.clip(F, -f_max, f_max)
    qdd = np.linalg.solve(M, np.concatenate([F, np.zeros(len(h) - mu)]) - h)
    return F, qdd, det


def random_system(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.5 * np.eye(n), rng.normal(size=n)


# every controlled set (mu = n: fully actuated), and for each size one in descending order
CASES = [(n, mu, c) for n in range(2, MAX_N + 1) for mu in range(1, n + 1)
         for c in itertools.combinations(range(n), mu)]
CASES += [(n, mu, tuple(reversed(c))) for n in range(2, MAX_N + 1) for mu in range(2, n + 1)
          for c in list(itertools.combinations(range(n), mu))[:1]]


@pytest.mark.parametrize("n,mu,controlled", CASES, ids=[f"n{n}-mu{mu}-{''.join(map(str, c))}"
                                                        for n, mu, c in CASES])
def test_generic_law_equals_eq6(psc, n, mu, controlled):
    """Unclipped, clipped, damped-least-squares and damped-everywhere (dls_lambda)
    cases: F and q'' equal numpy's eq. (6) to 1e-9 (relative to 1 + |.|), det
    equals det(Mc), the controlled coordinates get s*'' exactly where nothing is
    clipped or damped, and the flags say which case it was."""
    rng = np.random.default_rng([n, mu, *controlled])
    seen = set()
    for trial in range(60):
        M, h = random_system(rng, n)
        sdd = rng.normal(size=mu)
        det_true = np.linalg.det(np.linalg.inv(M)[list(controlled), :][:, :mu])
        # trial % 5: 0 = free, 1 = guard above |det| (damped least squares), 2 = tight clip,
        # 3 = damped least squares at every state (dls_lambda), the guard not crossed,
        # 4 = 3 with the smooth limit, tight, 5 = 3 with the damping faded (dls_sigma)
        det_min = 1e-12 if trial % 6 != 1 else 2.0 * abs(det_true) + 1e-3
        f_max = 1e6 if trial % 6 not in (2, 4) else 0.05
        lam = 0.0 if trial % 6 < 3 else float(rng.uniform(0.05, 1.0))
        smooth = trial % 6 == 4
        sigma = float(rng.uniform(0.1, 1.0)) if trial % 6 == 5 else 0.0
        F, qdd, det, near, sat = control(psc, M, h, controlled, sdd, det_min, f_max, lam, smooth, sigma)
        F_ref, qdd_ref, det_ref = eq6(M, h, controlled, sdd, det_min, f_max, lam, smooth, sigma)
        assert abs(det - det_ref) <= 1e-9 * abs(det_ref) + 1e-14, (det, det_ref)
        assert near == (abs(det_ref) < det_min)
        if smooth:
            assert np.all(np.abs(F) < f_max)
        else:
            assert sat == bool(np.any(np.abs(F_ref) >= f_max * (1 - 1e-12)))
        np.testing.assert_allclose(F, F_ref, rtol=1e-9, atol=1e-9 * (1 + np.abs(F_ref).max()))
        np.testing.assert_allclose(qdd, qdd_ref, rtol=1e-9, atol=1e-9 * (1 + np.abs(qdd_ref).max()))
        if not near and not sat and not lam:
            np.testing.assert_array_equal(qdd[list(controlled)], sdd)
        if lam and not sigma:   # damped: the servo is met only approximately, never exactly
            assert np.abs(F - np.linalg.solve(np.linalg.inv(M)[list(controlled), :][:, :mu],
                                              sdd + np.linalg.inv(M)[list(controlled), :] @ h)).max() > 0
        seen.add((near, sat))
    assert {(False, False), (True, False)} <= seen and any(s for _, s in seen), seen


def test_exactly_singular_law_is_damped_even_with_no_guard(psc):
    """The PPR robot at theta = 0 under law 2 (y, theta): det(Mc) is exactly 0.  With
    det_min = 0 it must still count as singular and give a q'' that satisfies
    M q'' + h = [F; 0] (not s*'' with a made-up free acceleration)."""
    m_x, m_y, m, l_g, inertia = 0.5, 0.8, 0.5, 0.2, 6.7e-3
    M = np.array([[m_x + m_y + m, 0.0, 0.0], [0.0, m_y + m, m * l_g], [0.0, m * l_g, m * l_g**2 + inertia]])
    h = np.array([-0.3, 0.01, 0.02])
    F, qdd, det, near, sat = control(psc, M, h, (1, 2), np.array([1.0, 2.0]), 0.0, 50.0)
    assert det == 0.0 and near and not sat
    np.testing.assert_allclose(M @ qdd + h, [F[0], F[1], 0.0], atol=1e-12)


def test_damped_everywhere_law_is_continuous_through_the_singularity(psc):
    """Law 2 of the PPR robot as theta crosses 0: the exact law's x force changes sign
    through infinity (clipped: a jump from one limit to the other), the law damped at
    every state with dls_lambda = 0.1 moves through 0 with a bounded slope, and equals
    numpy's damped least squares on both sides."""
    m_x, m_y, m, l_g, inertia = 0.5, 0.8, 0.5, 0.2, 6.7e-3
    h, sdd = np.array([0.0, 0.0, 0.0]), np.array([1.0, -15.0])

    def mass(th):
        a = m * l_g
        return np.array([[m_x + m_y + m, 0.0, -a * np.sin(th)], [0.0, m_y + m, a * np.cos(th)],
                         [-a * np.sin(th), a * np.cos(th), m * l_g**2 + inertia]])
    ths = np.linspace(-0.02, 0.02, 80)   # theta = 0 itself not among them
    exact = np.array([control(psc, mass(t), h, (1, 2), sdd, 1e-9, 50.0)[0][0] for t in ths])
    damped = np.array([control(psc, mass(t), h, (1, 2), sdd, 1e-9, 50.0, 0.1)[0][0] for t in ths])
    assert exact.max() == 50.0 and exact.min() == -50.0
    assert np.abs(np.diff(exact)).max() == 100.0   # the jump between the limits
    assert np.abs(damped).max() < 50.0 and np.abs(np.diff(damped)).max() < 1.0
    for t, f in zip(ths[::10], damped[::10]):
        np.testing.assert_allclose(f, eq6(mass(t), h, (1, 2), sdd, 1e-9, 50.0, 0.1)[0][0], rtol=1e-9, atol=1e-12)
