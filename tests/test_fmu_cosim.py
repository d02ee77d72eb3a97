"""The FMUs in co-simulation: an importer independent of fmpy (libcosim),
PPRPlant closed by a Python controller, several instances in one process,
fmi2Reset, and FMU state get/set/serialise."""

from __future__ import annotations

import ctypes
import shutil
import tempfile

import numpy as np
import pytest

import numpy_model as nm
from conftest import bits, fmu_file, run

STATE = ["x", "y", "theta", "vx", "vy", "omega"]
SWITCHES = {0: {"controller": 1}, 40: {"controller": 3}, 90: {"controller": 2}, 130: {"controller": 0},
            150: {"controller": 1}}


# ------------------------------------------------------------------ libcosim vs fmpy

def fmpy_run(path, schedule, n, dt, names):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(path), unzipdir=tempfile.mkdtemp(prefix="test_fmpy_"))
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="fmpy")
    f.instantiate()
    try:
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        rows = []
        for k in range(n):
            if k in schedule:
                f.setInteger([vr["controller"]], [schedule[k]])
            f.doStep(k * dt, dt)
            rows.append(f.getReal([vr[x] for x in names]))
        f.terminate()
    finally:
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    return np.array(rows)


def libcosim_run(path, schedule, n, dt_ns, names):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(step_size=dt_ns)
    slave = CosimLocalSlave(fmu_path=str(path), instance_name="sctm")
    assert bool(slave.ptr()), "libcosim could not load the FMU"
    idx = ex.add_local_slave(local_slave=slave)
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    man = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=man)
    ex.integer_initial_value(idx, refs["controller"], schedule[0])
    rows = []
    for k in range(n):
        if k in schedule and k > 0:
            man.slave_integer_values(idx, [refs["controller"]], [schedule[k]])
        assert ex.step(1)
        rows.append(obs.last_real_values(idx, [refs[x] for x in names]))
    assert ex.status().current_time == n * dt_ns
    return np.array(rows)


def test_libcosim_agrees_with_fmpy():
    """PPRSCTM from Case 1's start, law 1 for 2 s then law 3 for 2 s, 0.01 s
    communication steps: libcosim (its own FMI loader, times in ns) and fmpy
    agree at all 400 points in the state, forces and cost sums to 1e-12 (1 + |v|).
    (Not bit for bit: libcosim converts its ns time points to seconds itself.)"""
    names = STATE + ["fx", "fy", "det_Mc"] + [f"sq_err_sum[{i}]" for i in range(1, 7)]
    schedule = {0: 1, 200: 3}
    a = fmpy_run(fmu_file("PPRSCTM"), schedule, 400, 0.01, names)
    b = libcosim_run(fmu_file("PPRSCTM"), schedule, 400, 10_000_000, names)
    assert np.max(np.abs(a - b) / (1 + np.abs(a))) < 1e-12
    # and the law switch really happened: law 3 leaves y uncontrolled
    assert abs(a[199, 1]) < 0.05 and abs(a[-1, 1]) > 0.5


# ------------------------------------------------------------------ Python controller + PPRPlant

def law_schedule(t: float) -> int:
    return 1 if t < 2.0 - 1e-9 else 3


@pytest.fixture(scope="module")
def sctm_reference(sctm):
    """PPRSCTM with a continuously evaluated controller (RK4 step 0.0025), 4 s, at t = 0.01 k."""
    with sctm.instantiate() as inst:
        inst.ok_setup({"step_size": 0.0025})
        rows = []
        for k in range(400):
            inst.ok(inst.set({"controller": law_schedule(k * 0.01)}), "controller")
            inst.ok(inst.do_step(k * 0.01, 0.01), "doStep")
            rows.append(inst.get(STATE))
    return np.array(rows)


def plant_with_python_controller(plant, dt: float) -> np.ndarray:
    """PPRPlant (step_size = dt) with numpy's eq. (6) force held over each communication step."""
    robot, servo = nm.Robot(), nm.Servo()
    n, every = int(round(4.0 / dt)), int(round(0.01 / dt))
    vr_f = (ctypes.c_uint * 2)(plant.vr("fx"), plant.vr("fy"))
    vr_z = (ctypes.c_uint * 6)(*[plant.vr(x) for x in STATE])
    zbuf = (ctypes.c_double * 6)()
    out = []
    with plant.instantiate() as inst:
        inst.ok_setup({"step_size": dt})
        inst.ok(inst.lib.fmi2GetReal(inst.c, vr_z, 6, zbuf), "get")
        for k in range(n):
            F = nm.law_force(robot, servo, np.array(zbuf), law_schedule(k * dt))
            inst.ok(inst.lib.fmi2SetReal(inst.c, vr_f, 2, (ctypes.c_double * 2)(*F)), "set forces")
            inst.ok(inst.do_step(k * dt, (k + 1) * dt - k * dt), "doStep")
            inst.ok(inst.lib.fmi2GetReal(inst.c, vr_z, 6, zbuf), "get")
            if (k + 1) % every == 0:
                out.append(list(zbuf))
    return np.array(out)


def test_plant_with_zero_order_hold_controller_converges_to_sctm(plant, sctm_reference):
    """Law 1 for 2 s, then law 3 for 2 s.  Max error over t = 0.01 k against
    PPRSCTM (continuous controller): below 0.05 (m, rad) in position and
    0.15 (m/s, rad/s) in velocity at dt = 0.01, and it halves with dt
    (error ratio in [0.4, 0.6] for 0.01 -> 0.005 -> 0.0025; ZOH is first order),
    reaching < 0.012 in position at dt = 0.0025."""
    errs = []
    for dt in (0.01, 0.005, 0.0025):
        z = plant_with_python_controller(plant, dt)
        errs.append(np.max(np.abs(z - sctm_reference), axis=0))
    errs = np.array(errs)
    assert np.all(errs[0, :3] < 0.05) and np.all(errs[0, 3:] < 0.15), errs[0]
    assert np.all(errs[2, :3] < 0.012), errs[2]
    ratios = errs[1:] / errs[:-1]
    assert np.all((ratios > 0.4) & (ratios < 0.6)), ratios


# ------------------------------------------------------------------ instances, reset, FMU state

def test_two_instances_do_not_interfere(sctm, plant):
    """Two PPRSCTM instances (different masses and goals) and a PPRPlant, stepped
    interleaved in one process, each equal their solo runs bit for bit."""
    va = {"m": 0.6, "m_y": 1.0, "x_d": 0.1, "theta_d": 0.3}
    vb = {"m_x": 0.4, "y_d": -0.2, "step_size": 0.005}
    vp = {"fx": 0.3, "m": 0.7}
    solo = []
    for f, v in ((sctm, va), (sctm, vb), (plant, vp)):
        with f.instantiate() as inst:
            solo.append(run(inst, v, 0.01, 200, schedule=SWITCHES if f is sctm else None))
    insts = [sctm.instantiate("a"), sctm.instantiate("b"), plant.instantiate("p")]
    try:
        for inst, v in zip(insts, (va, vb, vp)):
            inst.ok_setup(v)
        rows = [[], [], []]
        for k in range(200):
            for j, inst in enumerate(insts):
                if j < 2 and k in SWITCHES:
                    inst.ok(inst.set(SWITCHES[k]), "switch")
                inst.ok(inst.do_step(k * 0.01, (k + 1) * 0.01 - k * 0.01), "doStep")
                rows[j].append(inst.get([v.name for v in inst.fmu.md.modelVariables if v.causality == "output"]))
    finally:
        for inst in insts:
            inst.free()
    for j in range(3):
        assert bits(rows[j]) == bits(solo[j]), f"instance {j} differs from its solo run"
    assert bits(solo[0]) != bits(solo[1])


def fresh_run(fmu, values, n=200, schedule=SWITCHES):
    with fmu.instantiate() as inst:
        return run(inst, values, 0.01, n, schedule=schedule)


def test_reset_after_a_switching_run_equals_a_fresh_instance(sctm):
    """All outputs, including the cost sums and sample counts, bit for bit."""
    values = {"m": 0.55, "n_obstacles": 1}
    ref = fresh_run(sctm, values)
    with sctm.instantiate() as inst:
        first = run(inst, {"m": 0.7, "x_d": 0.2}, 0.01, 170, schedule={0: {"controller": 3}, 90: {"controller": 2}})
        assert first[-1] != ref[-1]
        assert inst.reset() == 0
        again = run(inst, values, 0.01, 200, schedule=SWITCHES)
    assert bits(again) == bits(ref)


def test_reset_after_a_failed_run_equals_a_fresh_instance(sctm, plant):
    """A run that ended in fmi2Error (non-finite state for PPRPlant, a wrong
    communication point for PPRSCTM): fmi2Reset, rerun = fresh, bit for bit."""
    ref_p = fresh_run(plant, {"fx": 0.5}, schedule=None)
    with plant.instantiate() as inst:
        inst.ok_setup({"fx": 1e300})
        assert inst.do_step(0.0, 0.01) == 3
        assert inst.reset() == 0
        assert bits(run(inst, {"fx": 0.5}, 0.01, 200)) == bits(ref_p)
    ref_s = fresh_run(sctm, {})
    with sctm.instantiate() as inst:
        run(inst, {}, 0.01, 50, schedule=SWITCHES)
        assert inst.do_step(0.3, 0.01) == 3     # the FMU is at t = 0.5
        assert inst.reset() == 0
        assert bits(run(inst, {}, 0.01, 200, schedule=SWITCHES)) == bits(ref_s)


def continue_run(inst, k0, n, schedule):
    names = [v.name for v in inst.fmu.md.modelVariables if v.causality == "output"]
    rows = []
    for k in range(k0, k0 + n):
        if k in schedule:
            inst.ok(inst.set(schedule[k]), "set")
        inst.ok(inst.do_step(k * 0.01, (k + 1) * 0.01 - k * 0.01), "doStep")
        rows.append(inst.get(names))
    return rows


LATER = {110: {"controller": 3}, 160: {"controller": 1}}


def test_get_set_fmu_state_reruns_identically(sctm):
    """Get the state at t1 = 1.0 s (after two law switches), run 1 s on with
    two more switches, set it back, rerun: identical bits; the restored
    controller input and the cost sums come back too."""
    with sctm.instantiate() as inst:
        run(inst, {"sample_period": 0.03}, 0.01, 100, schedule=SWITCHES)
        s = inst.get_state()
        at_t1 = inst.get(["controller", "sample_count"])
        assert at_t1 == [2, 33]
        first = continue_run(inst, 100, 100, LATER)
        assert inst.get(["controller", "sample_count"]) == [1, 66]
        assert inst.set_state(s) == 0
        assert inst.get(["controller", "sample_count"]) == at_t1
        second = continue_run(inst, 100, 100, LATER)
        assert bits(first) == bits(second)
        # a state can be reused and overwritten in place
        assert inst.set_state(s) == 0
        assert inst.get_state(s) == s
        assert bits(continue_run(inst, 100, 100, LATER)) == bits(first)
        assert inst.free_state(s) == 0


ROBUSTNESS_ON = {"twin_eps": 1e-6, "det_guard": 0.7, "swing_guard": 5.0}   # law 1: |det| 0.54-0.60


@pytest.mark.parametrize("name", ["PPRPlant", "PPRSCTM", "PPRSCTM+robustness"])
def test_serialised_state_continues_identically(name, request):
    """Serialise at t1, run on; deserialise into the same instance and into a
    second (only instantiated) instance: both continuations equal the first (with the twin and
    the fragile-use watch on, their outputs too: their state is part of the FMU state)."""
    fmu = request.getfixturevalue("plant" if name == "PPRPlant" else "sctm")
    sched = SWITCHES if name != "PPRPlant" else {0: {"fx": 0.4}, 40: {"fy": -0.3}}
    later = LATER if name != "PPRPlant" else {120: {"fx": -1.0}, 160: {"fy": 0.8}}
    extra = ROBUSTNESS_ON if name.endswith("robustness") else {}
    with fmu.instantiate("one") as a, fmu.instantiate("two") as b:
        run(a, {"m": 0.45, **extra}, 0.01, 100, schedule=sched)
        if extra:
            assert a.get(["twin_deviation"])[0] > 0 and a.get(["fragile_samples"])[0] > 0
        s = a.get_state()
        blob = a.serialize(s)
        assert a.free_state(s) == 0
        first = continue_run(a, 100, 100, later)
        st, s2 = a.deserialize(blob)
        assert st == 0 and s2
        assert a.set_state(s2) == 0
        assert bits(continue_run(a, 100, 100, later)) == bits(first)
        st, s3 = b.deserialize(blob)
        assert st == 0 and s3
        assert b.set_state(s3) == 0
        assert bits(continue_run(b, 100, 100, later)) == bits(first)
        # a re-serialised state is the same bytes
        assert b.serialize(s3) == blob
        assert a.free_state(s2) == 0 and b.free_state(s3) == 0
