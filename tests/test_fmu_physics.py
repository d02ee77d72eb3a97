"""Physics of the FMUs against invariants and an independent numpy model.

* PPRPlant without damping and forces conserves kinetic energy and x/y
  momentum to RK4 accuracy, with the error shrinking at 4th order;
  with damping the energy decreases at every communication point.
* PPRPlant's M(q) and h(q, q') equal numpy_model's: trajectories from random
  states, parameters and forces agree with a numpy RK4 to 1e-12 (relative),
  and a tiny step gives q'' = M^-1 (F - h) to O(h).
* PPRSCTM under each law alone from Case 1's start (Fig. 3 behaviour) drives
  its two coordinates to the goal and leaves the third uncontrolled, and the
  whole 20 s trajectory equals numpy's eq. (6) to 1e-9 (relative).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import numpy_model as nm
from conftest import run

STATE = ["x", "y", "theta", "vx", "vy", "omega"]
CASE1_START = np.array([0.5, 0.5, 1.0, 0.0, 0.0, 0.0])


def initial(z) -> dict:
    return dict(zip(["x0", "y0", "theta0", "vx0", "vy0", "omega0"], map(float, z)))


def rel_err(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b) / (1.0 + np.abs(b))))


# ------------------------------------------------------------------ numpy model itself

def test_momentum_closed_form_is_first_rows_of_M_qdot():
    rng = np.random.default_rng(1)
    for _ in range(50):
        r = nm.Robot(*rng.uniform(0.1, 2.0, 5), *rng.uniform(0.0, 0.1, 3))
        z = rng.uniform(-3, 3, 6)
        np.testing.assert_allclose(nm.momentum(r, z), nm.momentum_closed_form(r, z), rtol=1e-14, atol=1e-14)


def test_numpy_model_conserves_momentum_exactly_in_continuous_time():
    """d/dt (M q')_{x,y} = (F - h + M' q')_{x,y} = 0 when F = 0 and d = 0."""
    rng = np.random.default_rng(2)
    r = nm.Robot(d_x=0.0, d_y=0.0, d_theta=0.0)
    for _ in range(20):
        z = rng.uniform(-3, 3, 6)
        a = nm.qdd(r, z, np.zeros(2))
        th, w = z[2], z[5]
        dM = np.array([[0, 0, -r.m * r.l_g * math.cos(th) * w], [0, 0, -r.m * r.l_g * math.sin(th) * w]])
        dp = nm.mass_matrix(r, th)[:2] @ a + dM @ z[3:]
        np.testing.assert_allclose(dp, 0.0, atol=1e-12)


# ------------------------------------------------------------------ conservation laws

CONSERVATIVE = dict(d_x=0.0, d_y=0.0, d_theta=0.0, fx=0.0, fy=0.0)
Z0_MOVING = np.array([0.5, 0.5, 1.0, 0.3, -0.2, 6.0])


def invariant_errors(plant, step_size: float) -> tuple[float, float, float]:
    """Max drift of (E, p_x, p_y) over 4 s (communication points every 0.2 s)."""
    r = nm.Robot(d_x=0.0, d_y=0.0, d_theta=0.0)
    with plant.instantiate() as inst:
        rows = run(inst, {**CONSERVATIVE, **initial(Z0_MOVING), "step_size": step_size}, 0.2, 20, record=STATE)
    E0, p0 = nm.kinetic_energy(r, Z0_MOVING), nm.momentum_closed_form(r, Z0_MOVING)
    zs = np.array(rows)
    dE = max(abs(nm.kinetic_energy(r, z) - E0) for z in zs)
    dp = np.max(np.abs(np.array([nm.momentum_closed_form(r, z) for z in zs]) - p0), axis=0)
    return dE, dp[0], dp[1]


def test_energy_and_momentum_conserved_at_fourth_order(plant):
    """E = 1/2 q'^T M q' (0.37 J here), p_x = (m_x+m_y+m) vx - m l_g sin(th) w and
    p_y = (m_y+m) vy + m l_g cos(th) w drift by < 1e-7 relative at h = 0.0025,
    and the order log2(err(h)/err(h/2)) estimated from h = 0.01, 0.005, 0.0025
    lies in [3.5, 4.5] for each of the three invariants."""
    errs = np.array([invariant_errors(plant, h) for h in (0.01, 0.005, 0.0025)])
    r = nm.Robot(d_x=0.0, d_y=0.0, d_theta=0.0)
    scale = np.array([nm.kinetic_energy(r, Z0_MOVING), *np.abs(nm.momentum_closed_form(r, Z0_MOVING))])
    assert np.all(errs[-1] / scale < 1e-7), errs
    assert np.all(errs[-1] > 1e-14), "drift at round-off level: the order estimate would be meaningless"
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all((orders > 3.5) & (orders < 4.5)), f"estimated orders {orders} (rows: h pairs; cols: E, p_x, p_y)"


def test_energy_decreases_monotonically_with_damping(plant):
    """Table 1 damping (d_x = d_y = 0.001, d_theta = 0.01), no forces, moving start:
    E(t_k+1) < E(t_k) at every one of 1000 communication points, and E falls overall."""
    r = nm.Robot()
    vals = {**r.as_dict(), "fx": 0.0, "fy": 0.0, **initial(Z0_MOVING)}
    with plant.instantiate() as inst:
        zs = np.array(run(inst, vals, 0.01, 1000, record=STATE))
    E = np.array([nm.kinetic_energy(r, z) for z in [Z0_MOVING, *zs]])
    assert np.all(np.diff(E) < 0.0), np.flatnonzero(np.diff(E) >= 0.0)
    assert E[-1] < 0.9 * E[0]


def test_the_passive_joint_s_balance_holds_under_any_forces(plant):
    """The unactuated joint's equation, integrated once (docs/POLICY.md): with J = I + m l_g^2,
    P = J w + d_theta th + m l_g (cos(th) vy - sin(th) vx) changes only by
    dP/dt = -m l_g w (cos(th) vx + sin(th) vy), whatever the carriage forces. Checked on
    PPRPlant under piecewise-constant random forces with Table 1 damping: the change of P
    equals the trapezoid integral of the right-hand side to 1e-6 of its size."""
    r = nm.Robot()
    rng = np.random.default_rng(5)
    dt, n = 0.001, 3000
    schedule = {k: {"fx": float(rng.uniform(-3, 3)), "fy": float(rng.uniform(-3, 3))} for k in range(0, n, 250)}
    z0 = np.array([0.1, -0.2, 0.7, 0.0, 0.0, 0.0])
    with plant.instantiate() as inst:
        rows = run(inst, {**r.as_dict(), **initial(z0), "step_size": dt}, dt, n, schedule=schedule, record=STATE)
    x, y, th, vx, vy, w = np.array([z0, *rows]).T
    J, c = r.I + r.m * r.l_g ** 2, r.m * r.l_g
    P = J * w + r.d_theta * th + c * (np.cos(th) * vy - np.sin(th) * vx)
    g = -c * w * (np.cos(th) * vx + np.sin(th) * vy)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * dt * (g[1:] + g[:-1]))])
    change = P - P[0]
    assert np.max(np.abs(change)) > 1e-3, "the forces did not move P: the check would be empty"
    assert np.max(np.abs(change - integral)) < 1e-6 * np.max(np.abs(change)), np.max(np.abs(change - integral))


# ------------------------------------------------------------------ M and h at random states

def random_case(rng):
    r = nm.Robot(m_x=rng.uniform(0.1, 2), m_y=rng.uniform(0.1, 2), m=rng.uniform(0.1, 2),
                 l_g=rng.uniform(0.05, 0.5), I=rng.uniform(1e-3, 0.05),
                 d_x=rng.uniform(0, 0.5), d_y=rng.uniform(0, 0.5), d_theta=rng.uniform(0, 0.1))
    z = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi, 1),
                        rng.uniform(-2, 2, 2), rng.uniform(-6, 6, 1)])
    f = rng.uniform(-5, 5, 2)
    return r, z, f


@pytest.mark.parametrize("step_size, substeps", [(0.01, 1), (0.0025, 4)])
def test_plant_trajectory_matches_numpy_rk4_at_random_states(plant, step_size, substeps):
    """25 random (parameters, state, force) cases, 10 communication steps of
    0.01 each: the FMU and numpy RK4 with the same steps agree to 1e-12
    (|a - b| <= 1e-12 (1 + |b|)) in all six state variables."""
    rng = np.random.default_rng(12345)
    worst = 0.0
    for case in range(25):
        r, z0, f = random_case(rng)
        vals = {**r.as_dict(), **initial(z0), "fx": f[0], "fy": f[1], "step_size": step_size}
        with plant.instantiate() as inst:
            rows = run(inst, vals, 0.01, 10, record=STATE)
        rhs = nm.plant_rhs(r, f)
        z = z0.copy()
        for k in range(10):
            h = ((k + 1) * 0.01 - k * 0.01) / substeps
            for _ in range(substeps):
                z = nm.rk4(rhs, z, h)
            e = rel_err(rows[k], z)
            worst = max(worst, e)
            assert e < 1e-12, f"case {case}, step {k}: FMU {rows[k]} vs numpy {z} (rel {e:.3g})"


def test_plant_acceleration_from_a_tiny_step_is_M_inverse_F_minus_h(plant):
    """(v(h) - v(0)) / h -> q'' = M^-1 (F - h) with error O(h): below
    2e-3 (1 + |q''|) at h = 1e-5 and about 10x smaller at h = 1e-6."""
    rng = np.random.default_rng(7)
    for _ in range(10):
        r, z0, f = random_case(rng)
        a = nm.qdd(r, z0, f)
        errs = []
        for h in (1e-5, 1e-6):
            vals = {**r.as_dict(), **initial(z0), "fx": f[0], "fy": f[1], "step_size": h}
            with plant.instantiate() as inst:
                (row,) = run(inst, vals, h, 1, record=["vx", "vy", "omega"])
            errs.append(np.max(np.abs((np.array(row) - z0[3:]) / h - a) / (1 + np.abs(a))))
        assert errs[0] < 2e-3, errs
        assert errs[1] < 0.2 * errs[0] + 1e-7, errs


# ------------------------------------------------------------------ the three laws (Fig. 3)

LAW_RUN_T, LAW_DT = 20.0, 0.01
N_LAW = int(round(LAW_RUN_T / LAW_DT))
SCTM_OUT = STATE + ["fx", "fy", "det_Mc", "saturated", "near_singular", "sample_count"] + \
    [f"sq_err_sum[{i}]" for i in range(1, 7)]


@pytest.fixture(scope="module")
def law_runs(sctm):
    """Per law: (FMU rows, numpy states) of 20 s from Case 1's start."""
    robot, servo = nm.Robot(), nm.Servo()
    vals = {**robot.as_dict(), **initial(CASE1_START), "step_size": LAW_DT, "sample_period": LAW_DT,
            **servo.fmu_values()}
    out = {}
    for law in (1, 2, 3):
        with sctm.instantiate() as inst:
            rows = run(inst, {**vals, "controller": law}, LAW_DT, N_LAW, record=SCTM_OUT)
        rhs = nm.closed_loop_rhs(robot, servo, law)
        z, zs = CASE1_START.copy(), []
        for k in range(N_LAW):
            z = nm.rk4(rhs, z, (k + 1) * LAW_DT - k * LAW_DT)
            zs.append(z)
        out[law] = (rows, np.array(zs))
    return out


@pytest.mark.parametrize("law", [1, 2, 3])
def test_each_law_alone_reaches_its_own_goal(law_runs, law):
    """Law k alone for 20 s from (0.5, 0.5, 1): its two coordinates end within
    1e-3 of the goal 0; the third is not controlled (ends > 0.1 away: law 1
    leaves theta near -3.07, law 2 lets x drift to about -810 m, law 3 y to -11 m)."""
    rows, _ = law_runs[law]
    final = dict(zip(SCTM_OUT, rows[-1]))
    controlled = [STATE[i] for i in nm.LAW_COORDS[law]]
    (free,) = [c for c in ("x", "y", "theta") if c not in controlled]
    for c in controlled:
        assert abs(final[c]) < 1e-3, (c, final[c])
    assert abs(final[free]) > 0.1, (free, final[free])


@pytest.mark.parametrize("law", [1, 2, 3])
def test_each_law_matches_numpy_eq6(law_runs, law):
    """The 2000-point trajectory equals numpy's eq. (6) + RK4 to 1e-9 relative;
    the outputs fx, fy equal numpy's law force at the reported state (1e-9
    relative to 1 + |F|) and det_Mc numpy's det(Mc) (1e-9 relative)."""
    rows, zs = law_runs[law]
    fmu = np.array([r[:6] for r in rows])
    assert rel_err(fmu, zs) < 1e-9
    r, s = nm.Robot(), nm.Servo()
    for row in rows[::50]:
        z = np.array(row[:6])
        F = nm.law_force(r, s, z, law)
        np.testing.assert_allclose(row[6:8], F, rtol=1e-9, atol=1e-9 * (1 + np.abs(F).max()))
        _, Mc = nm.law_matrices(r, z, law)
        d = np.linalg.det(Mc)
        assert abs(row[8] - d) <= 1e-9 * abs(d) + 1e-15, (row[8], d)


@pytest.mark.parametrize("law", [1, 2, 3])
def test_each_law_cost_sums_are_sums_over_samples(law_runs, law):
    """With sample_period = the communication step, sample_count counts the
    2000 instants and sq_err_sum[i] = sum_k (x_d,i - x_i(k))^2 over the numpy
    trajectory to 1e-9 relative."""
    rows, zs = law_runs[law]
    final = dict(zip(SCTM_OUT, rows[-1]))
    assert final["sample_count"] == N_LAW
    expect = np.sum(zs**2, axis=0)   # goal is 0
    got = np.array([final[f"sq_err_sum[{i}]"] for i in range(1, 7)])
    np.testing.assert_allclose(got, expect, rtol=1e-9)


def test_law2_approaches_its_singularity(law_runs):
    """Law 2 servoes theta to 0, where sin(theta) = 0 makes det(Mc) vanish
    (NOTES.md): |det_Mc| falls by > 1e3 over the run, the forces stay within
    f_max, and saturation is reported."""
    rows, _ = law_runs[2]
    det = np.array([r[SCTM_OUT.index("det_Mc")] for r in rows])
    assert abs(det[-1]) < 1e-3 * abs(det[0])
    f = np.array([r[6:8] for r in rows])
    assert np.all(np.abs(f) <= nm.Servo().f_max)
    assert any(r[SCTM_OUT.index("saturated")] for r in rows)


def held_law(sctm, robot: nm.Robot, servo: nm.Servo, law: int, start, n: int = 100) -> list:
    """The FMU's rows (SCTM_OUT) of ``law`` held for n steps from ``start``, after checking that
    its trajectory equals numpy's RK4 of the same law to 1e-9 relative."""
    vals = {**robot.as_dict(), **initial(start), "step_size": LAW_DT, "sample_period": LAW_DT,
            **servo.fmu_values(), "controller": law}
    with sctm.instantiate() as inst:
        rows = run(inst, vals, LAW_DT, n, record=SCTM_OUT)
    rhs = nm.closed_loop_rhs(robot, servo, law)
    z, zs = np.array(start, dtype=float), []
    for _ in range(n):
        z = nm.rk4(rhs, z, LAW_DT)
        zs.append(z)
    assert rel_err([r[:6] for r in rows], zs) < 1e-9
    return rows


@pytest.mark.parametrize("law", [1, 2, 3])
def test_singularity_guard_uses_damped_least_squares(sctm, law):
    """With det_min above every |det(Mc)| met, each law is solved by damped least
    squares at every evaluation: near_singular is reported at every step, fx, fy
    are numpy's damped force at the reported state, and the 1 s trajectory equals
    numpy's RK4 with that force to 1e-9 relative."""
    robot, servo = nm.Robot(), nm.Servo(det_min=5.0)
    rows = held_law(sctm, robot, servo, law, CASE1_START)
    assert all(r[SCTM_OUT.index("near_singular")] for r in rows)
    for row in rows[::10]:
        z = np.array(row[:6])
        _, Mc = nm.law_matrices(robot, z, law)
        assert abs(np.linalg.det(Mc)) < servo.det_min
        F = nm.law_force(robot, servo, z, law)
        np.testing.assert_allclose(row[6:8], F, rtol=1e-9, atol=1e-9 * (1 + np.abs(F).max()))
    # the damped force is not the plain eq. (6) force
    plain = nm.law_force(robot, nm.Servo(), np.array(rows[0][:6]), law)
    assert np.abs(np.array(rows[0][6:8]) - plain).max() > 1e-3


@pytest.mark.parametrize("law", [2, 3])
def test_damped_everywhere_law_follows_numpy_through_its_singularity(sctm, law):
    """dls_lambda > 0: each law is damped least squares at every state. Started at the
    law's singularity (law 2 at theta = 0, law 3 at theta = pi/2) and held for 1 s, the
    trajectory equals numpy's RK4 with that force to 1e-9 relative, fx, fy are numpy's
    damped force, near_singular still reports |det(Mc)| < det_min, and the force is not the
    exact law's where that one is defined."""
    robot, servo = nm.Robot(), nm.Servo(det_min=1e-9, dls_lambda=0.1)
    start = np.array([0.5, 0.5, 0.0 if law == 2 else np.pi / 2, 0.0, 0.0, 0.0])
    rows = held_law(sctm, robot, servo, law, start)
    assert rows[0][SCTM_OUT.index("near_singular")]   # the first step starts at the singularity
    for row in rows[10::10]:   # (the flag is of the whole step; the state at its end is past it)
        z = np.array(row[:6])
        _, Mc = nm.law_matrices(robot, z, law)
        assert abs(np.linalg.det(Mc)) > 1e-6 and not row[SCTM_OUT.index("near_singular")]
        F = nm.law_force(robot, servo, z, law)
        np.testing.assert_allclose(row[6:8], F, rtol=1e-9, atol=1e-9 * (1 + np.abs(F).max()))
        exact = nm.law_force(robot, nm.Servo(), z, law)
        assert np.abs(F - exact).max() > 0


def test_outputs_follow_a_controller_change_and_steps_read_or_not(sctm):
    """fx, fy, det_Mc are computed when read (not after every step or set): after steps
    nobody read, and after switching the law without a step, they are numpy's eq. (6)
    force and det(Mc) of the law now set, at the state now reached; reading them changes
    nothing of the trajectory."""
    robot, servo = nm.Robot(), nm.Servo()
    vals = {**robot.as_dict(), **initial(CASE1_START), "step_size": LAW_DT, "sample_period": LAW_DT,
            **{f"Kp[{i + 1}]": servo.Kp[i] for i in range(3)}, **{f"Kv[{i + 1}]": servo.Kv[i] for i in range(3)},
            "f_max": servo.f_max, "controller": 1}
    finals = []
    for read_every_step in (False, True):
        with sctm.instantiate() as inst:
            inst.ok_setup(vals)
            for k in range(150):
                inst.ok(inst.do_step(k * LAW_DT, LAW_DT), "step")
                if read_every_step:
                    inst.get(["fx", "fy", "det_Mc"])
            for law in (3, 2, 1, 3):
                inst.ok(inst.set({"controller": law}), "set controller")
                z = np.array(inst.get(STATE))
                fx, fy, det = inst.get(["fx", "fy", "det_Mc"])
                F = nm.law_force(robot, servo, z, law)
                np.testing.assert_allclose([fx, fy], F, rtol=1e-9, atol=1e-9 * (1 + np.abs(F).max()))
                _, Mc = nm.law_matrices(robot, z, law)
                assert abs(det - np.linalg.det(Mc)) <= 1e-9 * abs(np.linalg.det(Mc)) + 1e-15
            inst.ok(inst.do_step(150 * LAW_DT, LAW_DT), "step")
            finals.append(inst.get(STATE + ["fx", "fy"]))
    assert finals[0] == finals[1]
