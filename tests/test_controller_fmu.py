"""PPRController.fmu, the switched controller alone (a static map with direct feedthrough):
its forces equal PPRSCTM's and the independent numpy law at the same state; PPRPlant closed by
it in a plain fmpy master converges to the monolithic PPRSCTM run as the communication step
shrinks, within the bound of the one-step force hold; libcosim runs the same system; the FMI
Compliance Checker and fmpy's validator accept it; bad inputs are refused with a reason."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import numpy_model as nm
from conftest import RawFMU, fmi2Error, fmpy_slave, fmu_file
from test_importers import fmu_check, needs_tools   # the importers, found in one place

STATE = ["x", "y", "theta", "vx", "vy", "omega"]
START = ["x0", "y0", "theta0", "vx0", "vy0", "omega0"]
OUT = ["fx", "fy", "det_Mc"]
CASE1 = {"dls_lambda[1]": 0.0, "dls_lambda[2]": 0.25, "dls_lambda[3]": 0.25, "dls_sigma": 0.2,
         "smooth_limit": True}
"""scenarios/case1.toml's controller settings beside the defaults (Kp, Kv, f_max, goal 0)."""
SETTINGS = {"default": ({}, nm.Servo()),
            "case1": (CASE1, nm.Servo(dls_lambda=(0.0, 0.25, 0.25), dls_sigma=0.2, smooth_limit=True))}


def random_states(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.uniform(-np.pi, np.pi, n),
                            rng.uniform(-2, 2, (n, 3))])


# ------------------------------------------------------------------ the law, state by state

@pytest.mark.parametrize("settings", sorted(SETTINGS))
def test_forces_equal_pprsctm_and_the_numpy_law(settings: str):
    """At 30 random states and each law 0..3: PPRController's fx, fy, det_Mc equal bit for bit
    PPRSCTM's after initialisation at that start state (the same sctm_forces), and the
    independent numpy eq. (6)-(7) (tests/numpy_model.py) to 1e-9 relative."""
    values, servo = SETTINGS[settings]
    robot = nm.Robot()
    ctrl, sctm = RawFMU("PPRController"), RawFMU("PPRSCTM")
    with ctrl.instantiate() as c, sctm.instantiate() as s:
        c.ok_setup(values)
        for z in random_states(30, seed=11):
            for law in range(4):
                c.ok(c.set({**dict(zip(STATE, z)), "controller": law}), "set inputs")
                got = c.get(OUT)
                s.ok(s.reset(), "fmi2Reset")
                s.ok_setup({**values, **dict(zip(START, z)), "controller": law})
                assert got == s.get(OUT), (z, law)
                expected = nm.law_force(robot, servo, z, law)
                np.testing.assert_allclose(got[:2], expected, rtol=1e-9, atol=1e-9 * servo.f_max)
                det = 0.0 if law == 0 else np.linalg.det(nm.law_matrices(robot, z, law)[1])
                assert got[2] == pytest.approx(det, rel=1e-9, abs=1e-15)


def test_parameters_are_pprsctm_s():
    """Every parameter of PPRController is PPRSCTM's namesake: type, start, range, unit and
    description (the rows are copies of PPRSCTM's table: this keeps them so)."""
    from fmpy import read_model_description

    def params(name: str) -> dict[str, tuple]:
        md = read_model_description(str(fmu_file(name)))
        return {v.name: (v.type, v.start, v.min, v.max, v.unit, v.description, v.variability)
                for v in md.modelVariables if v.causality == "parameter"}

    ctrl, sctm = params("PPRController"), params("PPRSCTM")
    assert {"Kp[1]", "Kv[3]", "x_d", "omega_d", "f_max", "det_min", "dls_lambda[2]", "dls_sigma",
            "smooth_limit", "m_x", "d_theta"} <= set(ctrl)
    for name, row in ctrl.items():
        assert row == sctm[name], name


# ------------------------------------------------------------------ co-simulation with PPRPlant

HORIZON = 6.0
TICK = 1e-4
"""Times are counted in ticks of 0.1 ms, so that the law schedule lands on every step's grid."""


def law_at(tick: int) -> int:
    """The schedule: law 1 on [0, 2) s, law 3 on [2, 4) s, law 1 after."""
    return 1 if tick < 20000 else 3 if tick < 40000 else 1


def monolithic(step_ticks: int, step_size: float = 1e-4) -> np.ndarray:
    """PPRSCTM (the controller at every RK4 stage) under the schedule: rows (t, state, fx, fy)
    at t_k = k h, the forces at t_k under the law of step k."""
    h = step_ticks * TICK
    rows = []
    with fmpy_slave("PPRSCTM", {"step_size": step_size}) as (f, vr):
        for k in range(round(HORIZON / h)):
            f.setInteger([vr["controller"]], [law_at(k * step_ticks)])
            rows.append([k * h, *f.getReal([vr[n] for n in STATE + ["fx", "fy"]])])
            f.doStep(k * h, h)
        rows.append([HORIZON, *f.getReal([vr[n] for n in STATE + ["fx", "fy"]])])
    return np.array(rows)


def coupled(step_ticks: int, jacobi: bool = False) -> np.ndarray:
    """PPRPlant closed by PPRController in a Python master, communication step h: the states at
    the multiples of 10 ms up to HORIZON (from t = 10 ms).  Gauss-Seidel with the controller's
    direct feedthrough (default): at t_k the plant's state goes into the controller and its
    forces at that state into the plant, held over [t_k, t_k + h].  jacobi: both take the other's
    outputs of the previous step (the force reaches the plant one step later), as libcosim's
    fixed-step algorithm does."""
    h = step_ticks * TICK
    every = 100 // step_ticks
    with fmpy_slave("PPRPlant") as (p, pv), fmpy_slave("PPRController") as (c, cv):
        plant_state, ctrl_state = [pv[n] for n in STATE], [cv[n] for n in STATE]
        forces, plant_forces = [cv["fx"], cv["fy"]], [pv["fx"], pv["fy"]]
        z, F = p.getReal(plant_state), c.getReal(forces)
        rows = []
        for k in range(round(HORIZON / h)):
            c.setInteger([cv["controller"]], [law_at(k * step_ticks)])
            c.setReal(ctrl_state, z)
            if not jacobi:
                F = c.getReal(forces)
            p.setReal(plant_forces, F)
            p.doStep(k * h, h)
            c.doStep(k * h, h)
            z = p.getReal(plant_state)
            if jacobi:
                F = c.getReal(forces)
            if (k + 1) % every == 0:
                rows.append(z)
    return np.array(rows)


@pytest.fixture(scope="module")
def runs() -> dict:
    """The monolithic reference (10 ms and 1 ms grids) and the coupled runs at h = 10, 1, 0.1 ms."""
    return {"ref": monolithic(100), "ref_1ms": monolithic(10),
            **{ticks: coupled(ticks) for ticks in (100, 10, 1)}}


def hold_bound(ref: np.ndarray, h: float) -> np.ndarray:
    """The bound on |x|, |y|, |theta| of (coupled - monolithic) over the horizon T at step h.

    The coupled plant gets F(t_k) held over [t_k, t_k + h] instead of F(t): a force error
    |dF(t)| <= (t - t_k) |F'(t)| <= h |F'(t)| (F' away from the law switches, which both runs
    make at the same t_k).  Through q'' = M(q)^-1 (F - h(q, q')), coordinate i's acceleration
    error is at most r_i(t) h |F'(t)|, r_i the norm of row i of M^-1's (x, y) columns.  Twice
    integrated, first order and with no credit for the servo's correction (open loop):
        |dq_i(T)| <= h * integral_0^T (T - s) r_i(s) |F'(s)| ds,
    evaluated on the monolithic run's 1 ms grid (F' by differences)."""
    t, z, F = ref[:, 0], ref[:, 1:7], ref[:, 7:9]
    dt = t[1] - t[0]
    Fdot = np.linalg.norm(np.diff(F, axis=0), axis=1) / dt
    switches = [int(round(s / dt)) for s in (2.0, 4.0)]
    Fdot[[s - 1 for s in switches]] = 0.0   # the interval that ends at a switch holds its jump
    robot = nm.Robot()
    r = np.array([np.linalg.norm(np.linalg.inv(nm.mass_matrix(robot, th))[:, :2], axis=1) for th in z[:-1, 2]])
    s = t[:-1] + dt / 2
    return h * np.sum(((HORIZON - s) * Fdot)[:, None] * r, axis=0) * dt


def test_plant_closed_by_the_controller_converges_to_pprsctm(runs: dict):
    """The coupled run's error against PPRSCTM's shrinks in proportion to the communication step
    (first order: the force is held over a step), ratio 8 to 12 from 10 to 1 and from 1 to 0.1
    ms (measured on x, y, theta: 9.8 to 10.3), and at 1 ms it is within hold_bound (measured:
    3.4e-4 m, 4.0e-3 m, 1.4e-2 rad against a bound of 0.083 m, 0.12 m, 0.45 rad)."""
    ref = runs["ref"][1:, 1:7]   # t = 10 ms .. HORIZON
    err = {ticks: np.abs(runs[ticks] - ref).max(axis=0)[:3] for ticks in (100, 10, 1)}
    assert err[100].min() > 1e-4, "the hold must show, or the ratio says nothing"
    for a, b in ((100, 10), (10, 1)):
        assert np.all((8.0 < err[a] / err[b]) & (err[a] / err[b] < 12.0)), (a, b, err[a], err[b])
    bound = hold_bound(runs["ref_1ms"], 10 * TICK)
    assert np.all(err[10] < bound), (err[10], bound)
    # the schedule matters: law 3 leaves y to drift where law 1 servoes it
    assert abs(ref[199, 1]) < 0.05 and abs(ref[399, 1]) > 0.1


def test_libcosim_runs_the_coupled_system_as_a_jacobi_master(runs: dict):
    """libcosim (its own FMI loader, its fixed-step algorithm) with PPRPlant and PPRController
    connected variable to variable: it transfers outputs after each step, so the force reaches
    the plant one step later than in the Gauss-Seidel master (it does not use the controller's
    direct feedthrough).  It equals fmpy's Jacobi master to 1e-12 (1 + |v|) (measured 2.5e-14
    at 10 ms, 4.6e-14 at 1 ms), and its distance to the Gauss-Seidel run shrinks with the step
    (measured ratio 10.3, 11.8, 9.2 on x, y, theta from 10 ms to 1 ms)."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    def libcosim(step_ticks: int) -> np.ndarray:
        log_output_level(CosimLogLevel.WARNING)
        ex = CosimExecution.from_step_size(step_size=step_ticks * 100_000)   # ns
        plant = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(fmu_file("PPRPlant")),
                                                               instance_name="plant"))
        ctrl = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(fmu_file("PPRController")),
                                                              instance_name="controller"))
        pr = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
        cr = {v.name.decode(): v.reference for v in ex.slave_variables(ctrl)}
        for n in STATE:
            assert ex.connect_real_variables(plant, pr[n], ctrl, cr[n]) == 0, n
        for n in ("fx", "fy"):
            assert ex.connect_real_variables(ctrl, cr[n], plant, pr[n]) == 0, n
        obs = CosimObserver.create_last_value()
        ex.add_observer(observer=obs)
        man = CosimManipulator.create_override()
        ex.add_manipulator(manipulator=man)
        ex.integer_initial_value(ctrl, cr["controller"], law_at(0))
        rows, law = [], law_at(0)
        for k in range(round(HORIZON / (step_ticks * TICK))):
            if law_at(k * step_ticks) != law:
                law = law_at(k * step_ticks)
                man.slave_integer_values(ctrl, [cr["controller"]], [law])
            assert ex.step(1)
            if (k + 1) % (100 // step_ticks) == 0:
                rows.append(obs.last_real_values(plant, [pr[n] for n in STATE]))
        return np.array(rows)

    gap = {}
    for ticks in (100, 10):
        lc = libcosim(ticks)
        assert lc.shape == runs[ticks].shape
        jac = coupled(ticks, jacobi=True)
        assert np.max(np.abs(lc - jac) / (1 + np.abs(jac))) < 1e-12, ticks
        gap[ticks] = np.abs(lc - runs[ticks]).max(axis=0)[:3]
    assert gap[100].min() > 1e-3
    assert np.all((5.0 < gap[100] / gap[10]) & (gap[100] / gap[10] < 20.0)), (gap[100], gap[10])


# ------------------------------------------------------------------ importers and validation

@needs_tools
def test_the_compliance_checker_passes(tmp_path: Path):
    """fmuCheck -h 0.01 -s 2 at the default inputs (PPRSCTM's start state, law 1): 0 warnings,
    0 errors, and every output row is the controller's value there."""
    out = fmu_check("PPRController", tmp_path)
    assert list(out) == ["time", *OUT]
    assert len(out["time"]) == 201
    expected = nm.law_force(nm.Robot(), nm.Servo(), np.array([0.5, 0.5, 1.0, 0.0, 0.0, 0.0]), 1)
    np.testing.assert_allclose(np.column_stack([out["fx"], out["fy"]]), np.tile(expected, (201, 1)), rtol=1e-12)


def test_fmpy_s_validator_accepts_it_and_the_structure_is_declared():
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_file("PPRController"))) == []
    md = read_model_description(str(fmu_file("PPRController")))
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    assert inputs == {*STATE, "controller"}
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert deps == {n: inputs for n in OUT}


# ------------------------------------------------------------------ bad inputs

@pytest.mark.parametrize("value", [4, -1, 7])
def test_a_controller_index_out_of_range_is_refused(value: int):
    ctrl = RawFMU("PPRController")
    with ctrl.instantiate() as inst:
        inst.ok_setup()
        st = inst.set({"controller": value})
        log = inst.take_log()
        assert st == fmi2Error, log
        assert "'controller'" in log and str(value) in log and "[0, 3]" in log, log


@pytest.mark.parametrize("name", ["x", "theta", "omega"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, 1e300])
def test_a_non_finite_or_huge_state_is_refused(name: str, value: float):
    """fmi2SetReal refuses a non-finite state ("not a finite number", as for every Real of
    these FMUs) and one beyond the declared +-1e3 (where the law's arithmetic is not checked)."""
    ctrl = RawFMU("PPRController")
    with ctrl.instantiate() as inst:
        inst.ok_setup()
        before = inst.get(OUT)
        st = inst.set({name: value})
        log = inst.take_log()
        assert st == fmi2Error, log
        assert f"'{name}'" in log and ("not a finite number" if not np.isfinite(value) else "outside its range") in log
        assert inst.reset() == 0
        inst.ok_setup()
        assert inst.get(OUT) == before


def test_a_bad_parameter_is_refused_with_its_name():
    ctrl = RawFMU("PPRController")
    with ctrl.instantiate() as inst:
        assert inst.setup({"Kv[2]": 0.0}) == fmi2Error
        log = inst.take_log()
        assert "Kv[2] = 0" in log and "> 0" in log, log
        assert inst.reset() == 0
        assert inst.setup({"f_max": 0.0}) == fmi2Error
        assert "f_max = 0" in inst.take_log()
