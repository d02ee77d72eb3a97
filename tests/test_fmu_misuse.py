"""Misuse of the FMI API: every refused call returns fmi2Error (3) and logs a
message naming the problem, nothing crashes or hangs, and afterwards
fmi2Reset makes the instance usable again (a rerun equals a fresh one bit
for bit).

Calls that pass NULL, foreign or dead pointers (a freed instance, garbage),
or restore corrupted states, run in a subprocess (``python -c``), so that a
segfault or a hang shows up as a failing test instead of killing the session;
those subprocesses run in parallel from one module fixture.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import re
import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import FMU_NAMES as INTEGRATING, ROOT, TESTS, RawFMU, bits, fmi2ModelExchange, resealed, run
from sctm_cosim.fmus import FMU_NAMES   # every shipped FMU: the misuse cases cover the controller too

fmi2Error = 3
SWITCHES = {0: {"controller": 1}, 8: {"controller": 3}, 14: {"controller": 2}}
CONTROLLER_INPUTS = {0: {"controller": 1}, 8: {"controller": 3, "theta": 0.4}, 14: {"controller": 2, "vx": -0.3}}


def schedule_for(fmu: RawFMU):
    if fmu.name == "PPRController":
        return CONTROLLER_INPUTS
    return SWITCHES if fmu.name == "PPRSCTM" else {0: {"fx": 0.5}, 10: {"fy": -0.4}}


_REFERENCE: dict[str, list] = {}


def reference(fmu: RawFMU) -> list:
    if fmu.name not in _REFERENCE:
        with fmu.instantiate() as inst:
            _REFERENCE[fmu.name] = bits(run(inst, {}, 0.01, 20, schedule=schedule_for(fmu)))
    return _REFERENCE[fmu.name]


def recovers(inst, fmu: RawFMU) -> bool:
    """fmi2Reset, then a short run with input changes equals a fresh instance."""
    if inst.reset() != 0:
        return False
    return bits(run(inst, {}, 0.01, 20, schedule=schedule_for(fmu))) == reference(fmu)


def refused(inst, status: int, *words: str) -> str:
    """status is fmi2Error and the log names the problem (all words, case-insensitive); the log."""
    log = inst.take_log()
    assert status == fmi2Error, f"status {status}, log: {log!r}"
    assert log, "nothing was logged"
    for w in words:
        assert w.lower() in log.lower(), f"{w!r} not in the logged message {log!r}"
    return log


def check_refused_then_recovers(inst, fmu, status, *words):
    refused(inst, status, *words)
    assert recovers(inst, fmu)


@pytest.fixture(params=FMU_NAMES)
def fmu(request):
    return RawFMU(request.param)


def vrs(*refs):
    return (ctypes.c_uint * len(refs))(*refs)


def reals(*xs):
    return (ctypes.c_double * len(xs))(*xs)


def ints(*xs):
    return (ctypes.c_int * len(xs))(*xs)


# ------------------------------------------------------------------ calling sequence

def test_do_step_before_initialisation(fmu):
    with fmu.instantiate() as inst:
        check_refused_then_recovers(inst, fmu, inst.do_step(0.0, 0.01), "fmi2DoStep", "not allowed", "Instantiated")


def test_do_step_in_initialisation_mode(fmu):
    with fmu.instantiate() as inst:
        assert inst.lib.fmi2EnterInitializationMode(inst.c) == 0
        check_refused_then_recovers(inst, fmu, inst.do_step(0.0, 0.01), "fmi2DoStep", "InitializationMode")


def test_refused_calls_leave_an_error_state_that_refuses_stepping(fmu):
    with fmu.instantiate() as inst:
        inst.ok_setup()
        refused(inst, inst.do_step(0.0, -1.0), "communicationStepSize")
        refused(inst, inst.do_step(0.0, 0.01), "not allowed", "Error")
        assert recovers(inst, fmu)


# ------------------------------------------------------------------ bad values

@pytest.mark.parametrize("value", [7, -1, 4])
@pytest.mark.parametrize("when", ["initialisation", "stepping"])
def test_controller_out_of_range(sctm, value, when):
    with sctm.instantiate() as inst:
        if when == "initialisation":
            assert inst.lib.fmi2EnterInitializationMode(inst.c) == 0
        else:
            inst.ok_setup()
            inst.ok(inst.do_step(0.0, 0.01), "doStep")
        st = inst.lib.fmi2SetInteger(inst.c, vrs(sctm.vr("controller")), 1, ints(value))
        check_refused_then_recovers(inst, sctm, st, "controller", str(value))


@pytest.mark.parametrize("param", ["m_x", "m", "I"])
@pytest.mark.parametrize("value", [math.nan, -0.5, math.inf])
def test_invalid_mass_refused_when_set(fmu, param, value):
    """NaN, negative and infinite masses are refused by fmi2SetReal itself (the
    variable has min = 0 and must be finite)."""
    with fmu.instantiate() as inst:
        st = inst.lib.fmi2SetReal(inst.c, vrs(fmu.vr(param)), 1, reals(value))
        check_refused_then_recovers(inst, fmu, st, f"'{param}'")


@pytest.mark.parametrize("param", ["m_x", "m_y", "m", "l_g", "I"])
def test_zero_mass_refused_at_exit_initialisation(fmu, param):
    with fmu.instantiate() as inst:
        st = inst.setup({param: 0.0})
        refused(inst, st, "fmi2ExitInitializationMode", param, "> 0")
        assert recovers(inst, fmu)


@pytest.mark.parametrize("h", [0.0, -0.01, math.nan, math.inf])
def test_bad_communication_step(fmu, h):
    with fmu.instantiate() as inst:
        inst.ok_setup()
        check_refused_then_recovers(inst, fmu, inst.do_step(0.0, h), "communicationStepSize")


@pytest.mark.parametrize("t", [0.5, -0.01, 0.02, math.nan])
def test_wrong_current_communication_point(fmu, t):
    """The FMU is at t = 0.01 after one step."""
    with fmu.instantiate() as inst:
        inst.ok_setup()
        inst.ok(inst.do_step(0.0, 0.01), "doStep")
        check_refused_then_recovers(inst, fmu, inst.do_step(t, 0.01), "currentCommunicationPoint")


def test_step_past_stop_time(fmu):
    with fmu.instantiate() as inst:
        inst.ok_setup(stop_time=0.05)
        inst.ok(inst.do_step(0.0, 0.05), "doStep")
        check_refused_then_recovers(inst, fmu, inst.do_step(0.05, 0.01), "stopTime")


# ------------------------------------------------------------------ instantiation

def test_wrong_guid_returns_null_and_logs(fmu):
    inst = fmu.instantiate(guid="{00000000-0000-0000-0000-000000000000}")
    assert not inst.c
    log = inst.take_log()
    assert "GUID" in log and "{00000000-0000-0000-0000-000000000000}" in log, log


def test_model_exchange_type_returns_null_and_logs(fmu):
    inst = fmu.instantiate(fmu_type=fmi2ModelExchange)
    assert not inst.c
    assert "Co-Simulation" in inst.take_log()


def test_empty_instance_name_returns_null_and_logs(fmu):
    inst = fmu.instantiate(instance_name="")
    assert not inst.c
    assert "instanceName" in inst.take_log()


# ------------------------------------------------------------------ value references and types

@pytest.mark.parametrize("fname", ["fmi2GetReal", "fmi2SetReal"])
def test_value_reference_out_of_range(fmu, fname):
    n = len(fmu.md.modelVariables)
    with fmu.instantiate() as inst:
        inst.ok_setup()
        st = getattr(inst.lib, fname)(inst.c, vrs(0, n), 2, reals(0.5, 0.5))
        check_refused_then_recovers(inst, fmu, st, fname, str(n), "does not exist")


def test_wrong_type(sctm):
    cases = [("fmi2GetInteger", "x", ints(0), "Real"),
             ("fmi2GetReal", "controller", reals(0.0), "Integer"),
             ("fmi2GetBoolean", "sample_count", ints(0), "Integer"),
             ("fmi2SetBoolean", "m", ints(1), "Real"),
             ("fmi2SetReal", "check_link[1]", reals(1.0), "Boolean"),
             ("fmi2SetInteger", "fx", ints(1), "Real")]
    for fname, var, buf, kind in cases:
        with sctm.instantiate() as inst:
            inst.ok_setup()
            st = getattr(inst.lib, fname)(inst.c, vrs(sctm.vr(var)), 1, buf)
            check_refused_then_recovers(inst, sctm, st, fname, f"'{var}'", kind)


def test_wrong_type_plant(plant):
    with plant.instantiate() as inst:
        inst.ok_setup()
        st = inst.lib.fmi2GetInteger(inst.c, vrs(plant.vr("vx")), 1, ints(0))
        check_refused_then_recovers(inst, plant, st, "'vx'", "Real")


@pytest.mark.parametrize("var", ["x", "omega"])
def test_setting_an_output(fmu, var):
    if fmu.name == "PPRController":   # its state is an input: its outputs are the forces and det(Mc)
        var = {"x": "fx", "omega": "det_Mc"}[var]
    with fmu.instantiate() as inst:
        inst.ok_setup()
        st = inst.lib.fmi2SetReal(inst.c, vrs(fmu.vr(var)), 1, reals(0.1))
        check_refused_then_recovers(inst, fmu, st, f"'{var}'", "output")


def test_setting_sctm_integer_outputs(sctm):
    with sctm.instantiate() as inst:
        inst.ok_setup()
        st = inst.lib.fmi2SetInteger(inst.c, vrs(sctm.vr("sample_count")), 1, ints(3))
        check_refused_then_recovers(inst, sctm, st, "'sample_count'", "output")


def test_setting_a_fixed_parameter_after_initialisation(fmu):
    names = {v.name for v in fmu.md.modelVariables}
    fixed = [v for v in ("m_x", "step_size", "x0", "Kp[1]") if v in names]   # the plant has no gains,
    assert len(fixed) >= 2, fixed                                            # the controller no start
    for var in fixed:
        with fmu.instantiate() as inst:
            inst.ok_setup()
            inst.ok(inst.do_step(0.0, 0.01), "doStep")
            st = inst.lib.fmi2SetReal(inst.c, vrs(fmu.vr(var)), 1, reals(0.3))
            check_refused_then_recovers(inst, fmu, st, f"'{var}'", "fixed parameter")


def test_refused_set_changes_nothing(sctm):
    """An all-or-nothing fmi2SetReal: a list with one bad value sets none."""
    with sctm.instantiate() as inst:
        st = inst.lib.fmi2SetReal(inst.c, vrs(sctm.vr("m"), sctm.vr("m_x")), 2, reals(0.9, -1.0))
        refused(inst, st, "'m_x'")
        assert inst.reset() == 0
        assert inst.lib.fmi2EnterInitializationMode(inst.c) == 0
        assert inst.get(["m"]) == [0.5]


# ------------------------------------------------------------------ non-finite states

def test_overflowing_force_gives_error_not_nan(plant):
    """PPRPlant with fx = 1e300: the RK4 step overflows; fmi2DoStep returns
    fmi2Error with the reason, and the outputs stay at the last finite state."""
    with plant.instantiate() as inst:
        inst.ok_setup({"fx": 1e300})
        st = inst.do_step(0.0, 0.01)
        refused(inst, st, "non-finite", "t = 0")
        assert all(math.isfinite(v) for v in inst.get(["x", "y", "theta", "vx", "vy", "omega"]))
        assert recovers(inst, plant)


def test_state_growing_to_overflow_over_several_steps(plant):
    """A large but finite force: every fmi2OK step has finite outputs; the first
    step that overflows returns fmi2Error."""
    with plant.instantiate() as inst:
        inst.ok_setup({"fx": 1e150, "omega0": 1.0})
        for k in range(200):
            st = inst.do_step(k * 0.01, 0.01)
            if st != 0:
                refused(inst, st, "non-finite")
                break
            assert all(math.isfinite(v) for v in inst.get(["x", "y", "theta", "vx", "vy", "omega"])), k
        else:
            pytest.fail("the state never overflowed")


def test_sctm_overflowing_state_gives_error_not_nan(sctm):
    """PPRSCTM with gains and a force limit in their declared ranges but far too stiff for the
    0.01 s step (Kv h = 10): RK4 diverges until the state overflows inside a step; fmi2Error."""
    stiff = {f"{g}[{i}]": 1e3 for g in ("Kp", "Kv") for i in (1, 2, 3)} | {"f_max": 1e6}
    with sctm.instantiate() as inst:
        inst.ok_setup(stiff)
        refused(inst, inst.do_step(0.0, 1.0), "non-finite")
        assert all(math.isfinite(v) for v in inst.get(["x", "y", "theta", "vx", "vy", "omega"]))
        assert recovers(inst, sctm)


def _declared_ranges(fmu: RawFMU) -> list[tuple[str, float, float]]:
    """(name, min, max) of every Real parameter with a declared range (modelDescription.xml)."""
    return [(v.name, float(v.min) if v.min is not None else -math.inf,
             float(v.max) if v.max is not None else math.inf)
            for v in fmu.md.modelVariables
            if v.type == "Real" and v.causality == "parameter" and (v.min is not None or v.max is not None)]


def test_every_declared_range_is_enforced(fmu):
    """Issue #20 item 2: the FMU's declared ranges are its own checks (the scenario file is checked
    against them): just outside min or max, fmi2SetReal refuses naming the variable and its range;
    the bounds themselves are accepted."""
    ranges = _declared_ranges(fmu)
    assert len(ranges) >= {"PPRPlant": 15, "PPRController": 26}.get(fmu.name, 60), ranges
    bounded = [r for r in ranges if math.isfinite(r[2])]
    required = {"x0", "omega0", "step_size"} if fmu.name in INTEGRATING else {"Kp[1]", "f_max", "x_d"}
    assert {"m_x", "I"} | required <= {n for n, _, _ in bounded}
    with fmu.instantiate() as inst:
        for name, lo, hi in ranges:
            for bad in (math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf)):
                if math.isinf(bad):
                    continue
                st = inst.lib.fmi2SetReal(inst.c, vrs(fmu.vr(name)), 1, reals(bad))
                message = refused(inst, st, f"'{name}'", "outside its range")
                # only the bounds that exist: no "nan" for a range open at one end
                assert "nan" not in message, message
                if math.isinf(hi):
                    assert f"must be >= {lo:g}" in message, message
                assert inst.reset() == 0   # a refusal leaves the instance in Error
            for good in (lo, hi):
                if math.isfinite(good):
                    assert inst.lib.fmi2SetReal(inst.c, vrs(fmu.vr(name)), 1, reals(good)) == 0, (name, good)
                    inst.take_log()


def test_sctm_no_nan_outputs_with_ok_at_initialisation(sctm):
    """omega0 = 1e200 is finite and in range, but omega^2 overflows, so the
    force outputs fx, fy are NaN.  fmi2ExitInitializationMode must refuse
    (fmi2Error with a reason) or all outputs must be finite."""
    with sctm.instantiate() as inst:
        st = inst.setup({"omega0": 1e200})
        if st == 0:
            out = inst.outputs()
            bad = {k: v for k, v in out.items() if isinstance(v, float) and not math.isfinite(v)}
            assert bad == {}, f"fmi2OK but non-finite outputs {bad}"
        else:
            refused(inst, st)


# ------------------------------------------------------------------ pointer misuse (subprocess)

SUBPROCESS_CASES = {
    # name: (FMUs, words the log must contain)
    "getreal_null_vr": (FMU_NAMES, ["NULL"]),
    "getreal_null_value": (FMU_NAMES, ["NULL"]),
    "setreal_null_vr": (FMU_NAMES, ["NULL"]),
    "setreal_null_value": (FMU_NAMES, ["NULL"]),
    "getinteger_null_value": (("PPRSCTM",), ["NULL"]),
    "setinteger_null_vr": (("PPRSCTM",), ["NULL"]),
    "getboolean_null_value": (("PPRSCTM",), ["NULL"]),
    "setboolean_null_vr": (("PPRSCTM",), ["NULL"]),
    "setstate_null": (FMU_NAMES, ["fmi2SetFMUstate", "not a state"]),
    "setstate_zero_buffer": (FMU_NAMES, ["fmi2SetFMUstate", "not a state"]),
    "setstate_random_buffer": (FMU_NAMES, ["fmi2SetFMUstate", "not a state"]),
    "setstate_other_fmu": (FMU_NAMES, ["fmi2SetFMUstate", "not a state"]),
    "getstate_foreign_inout": (FMU_NAMES, ["fmi2GetFMUstate"]),
    "freestate_foreign": (FMU_NAMES, ["fmi2FreeFMUstate"]),
    "serialize_foreign": (FMU_NAMES, ["fmi2SerializeFMUstate"]),
    "deserialize_garbage": (FMU_NAMES, ["fmi2DeSerializeFMUstate"]),
    "deserialize_truncated": (FMU_NAMES, ["fmi2DeSerializeFMUstate", "bytes"]),
    "deserialize_empty": (FMU_NAMES, ["fmi2DeSerializeFMUstate"]),
    "deserialize_oversized": (FMU_NAMES, ["fmi2DeSerializeFMUstate"]),
    "deserialize_other_fmu": (FMU_NAMES, ["fmi2DeSerializeFMUstate"]),
    "deserialize_flipped_header": (FMU_NAMES, ["fmi2DeSerializeFMUstate"]),
    "deserialize_null_buffer": (FMU_NAMES, ["fmi2DeSerializeFMUstate", "NULL"]),
    "serialize_small_buffer": (FMU_NAMES, ["fmi2SerializeFMUstate", "too small"]),
    # bytes with a valid header but a corrupted payload (a tuple: any of these words)
    "deserialize_zero_step_size": (INTEGRATING, [("step_size", "corrupt", "invalid")]),
    "deserialize_negative_step_size": (INTEGRATING, [("step_size", "corrupt", "invalid")]),
    "deserialize_huge_n_obstacles": (("PPRSCTM",), [("n_obstacles", "corrupt", "invalid")]),
}


def _blob(fmu: RawFMU, values: dict) -> bytes:
    with fmu.instantiate() as inst:
        inst.ok_setup(values)
        s = inst.get_state()
        b = inst.serialize(s)
        inst.free_state(s)
    return b


def _patch(fmu: RawFMU, name: str, a_val, b_val, new_val, fmt: str) -> bytes:
    """A valid serialised state with the field holding parameter `name` set to
    new_val; the field is found by diffing two states that differ only in it."""
    a, b = _blob(fmu, {name: a_val}), _blob(fmu, {name: b_val})
    pa, pb = struct.pack(fmt, a_val), struct.pack(fmt, b_val)
    offs = [o for o in range(len(a) - len(pa) + 1) if a[o:o + len(pa)] == pa and b[o:o + len(pb)] == pb]
    assert len(offs) == 1, offs
    o = offs[0]
    return resealed(a[:o] + struct.pack(fmt, new_val) + a[o + len(pa):])


def run_case(case: str, fmu_name: str) -> None:
    """Runs one pointer-misuse case (in a subprocess) and prints a JSON result."""
    if case in DEAD_CASES:
        run_dead_case(case, fmu_name)
        return
    fmu = RawFMU(fmu_name)
    other = RawFMU([n for n in FMU_NAMES if n != fmu_name][0])
    inst = fmu.instantiate()
    inst.ok_setup()
    inst.ok(inst.do_step(0.0, 0.01), "doStep")
    L = inst.lib
    c = inst.c
    real_vr = fmu.vr("x")
    keep = []
    extra = {}

    def state_ptr_of(buf):
        keep.append(buf)
        return ctypes.cast(buf, ctypes.c_void_p).value

    def deser(data: bytes):
        st, p = inst.deserialize(data)
        if st == 0:   # accepted: it must then restore and step sanely
            extra["deserialize_accepted"] = True
            st = inst.set_state(p)
            if st == 0:
                extra["set_accepted"] = True
                st = inst.do_step(0.0, 0.01)   # the serialised states are at t = 0
        return st

    if case == "getreal_null_vr":
        st = L.fmi2GetReal(c, None, 1, reals(0.0))
    elif case == "getreal_null_value":
        st = L.fmi2GetReal(c, vrs(real_vr), 1, None)
    elif case == "setreal_null_vr":
        st = L.fmi2SetReal(c, None, 1, reals(0.0))
    elif case == "setreal_null_value":
        st = L.fmi2SetReal(c, vrs(fmu.vr("m_x")), 1, None)
    elif case == "getinteger_null_value":
        st = L.fmi2GetInteger(c, vrs(fmu.vr("controller")), 1, None)
    elif case == "setinteger_null_vr":
        st = L.fmi2SetInteger(c, None, 1, ints(1))
    elif case == "getboolean_null_value":
        st = L.fmi2GetBoolean(c, vrs(fmu.vr("saturated")), 1, None)
    elif case == "setboolean_null_vr":
        st = L.fmi2SetBoolean(c, None, 1, ints(1))
    elif case == "setstate_null":
        st = L.fmi2SetFMUstate(c, None)
    elif case == "setstate_zero_buffer":
        st = L.fmi2SetFMUstate(c, state_ptr_of(ctypes.create_string_buffer(4096)))
    elif case == "setstate_random_buffer":
        data = np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes()
        st = L.fmi2SetFMUstate(c, state_ptr_of(ctypes.create_string_buffer(data, 4096)))
    elif case == "setstate_other_fmu":
        o = other.instantiate()
        o.ok_setup()
        st = L.fmi2SetFMUstate(c, o.get_state())
    elif case == "getstate_foreign_inout":
        p = ctypes.c_void_p(state_ptr_of(ctypes.create_string_buffer(4096)))
        st = L.fmi2GetFMUstate(c, ctypes.byref(p))
    elif case == "freestate_foreign":
        p = ctypes.c_void_p(state_ptr_of(ctypes.create_string_buffer(4096)))
        st = L.fmi2FreeFMUstate(c, ctypes.byref(p))
    elif case == "serialize_foreign":
        buf = ctypes.create_string_buffer(100000)
        st = L.fmi2SerializeFMUstate(c, state_ptr_of(ctypes.create_string_buffer(4096)), buf, 100000)
    elif case == "serialize_small_buffer":
        s = inst.get_state()
        buf = ctypes.create_string_buffer(16)
        st = L.fmi2SerializeFMUstate(c, s, buf, 16)
    elif case == "deserialize_garbage":
        n = len(_blob(fmu, {}))
        st = deser(np.random.default_rng(1).integers(0, 256, n, dtype=np.uint8).tobytes())
    elif case == "deserialize_truncated":
        st = deser(_blob(fmu, {})[:-1])
    elif case == "deserialize_empty":
        st = deser(b"")
    elif case == "deserialize_oversized":
        st = deser(_blob(fmu, {}) + b"\0" * 8)
    elif case == "deserialize_other_fmu":
        st = deser(_blob(other, {}))
    elif case == "deserialize_flipped_header":
        b = bytearray(_blob(fmu, {}))
        b[0] ^= 0xFF
        st = deser(bytes(b))
    elif case == "deserialize_null_buffer":
        p = ctypes.c_void_p()
        st = L.fmi2DeSerializeFMUstate(c, None, len(_blob(fmu, {})), ctypes.byref(p))
    elif case == "deserialize_zero_step_size":
        st = deser(_patch(fmu, "step_size", 0.01, 0.02, 0.0, "<d"))
    elif case == "deserialize_negative_step_size":
        st = deser(_patch(fmu, "step_size", 0.01, 0.02, -0.01, "<d"))
    elif case == "deserialize_huge_n_obstacles":
        st = deser(_patch(fmu, "n_obstacles", 1, 2, 1 << 30, "<i"))
    else:
        raise ValueError(case)
    log = inst.take_log()
    ok = recovers(inst, fmu)
    print(json.dumps({"status": st, "log": log, "recovered": ok, **extra}), flush=True)


def run_cases(keys: list[tuple[str, str]], alarm: float) -> None:
    """Subprocess driver: runs cases in order, one JSON line before and after
    each.  A case that hangs longer than `alarm` seconds is killed by SIGALRM
    (default action: the C loop cannot be interrupted otherwise)."""
    import signal

    for case, fmu_name in keys:
        print(json.dumps({"start": [case, fmu_name]}), flush=True)
        signal.setitimer(signal.ITIMER_REAL, alarm)
        run_case(case, fmu_name)
        signal.setitimer(signal.ITIMER_REAL, 0)


CASE_IDS = [(case, f) for case, (fmus, _) in SUBPROCESS_CASES.items() for f in fmus]
HANG_TIMEOUT = 2.0   # s per case; a case takes a few ms once its process is up
SCRIPT = ("import sys; sys.path.insert(0, {tests!r}); import test_fmu_misuse as m; "
          "m.run_cases({keys!r}, {alarm!r})")


@pytest.fixture(scope="module")
def subprocess_results(tmp_path_factory):
    """Runs the pointer-misuse cases in child processes (one batch per FMU,
    in parallel).  A case that crashes or hangs ends its process: it is
    recorded with the return code, and the rest of its batch goes on in a
    new process."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), str(ROOT), env.get("PYTHONPATH", "")])
    env["TMPDIR"] = str(tmp_path_factory.mktemp("misuse"))   # killed children leave their unzipped FMUs here
    results: dict[tuple[str, str], tuple] = {}
    batches = [[k for k in CASE_IDS + DEAD_CASE_IDS if k[1] == f] for f in FMU_NAMES]

    def launch(keys):
        return keys, subprocess.Popen(
            [sys.executable, "-c", SCRIPT.format(tests=str(TESTS), keys=keys, alarm=HANG_TIMEOUT)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=str(ROOT))

    running = [launch(b) for b in batches]
    while running:
        keys, p = running.pop(0)
        out, err = p.communicate(timeout=HANG_TIMEOUT * len(keys) + 60)
        current = None
        finished = []
        for line in out.splitlines():
            msg = json.loads(line)
            if "start" in msg:
                current = tuple(msg["start"])
            else:
                results[current] = (0, msg, "")
                finished.append(msg)
                current = None
        if current is not None:   # the process died inside this case
            rc = "timeout" if p.returncode == -signal.SIGALRM else p.returncode
            results[current] = (rc, None, err)
        else:   # it ran every case: damage that shows only later (a heap check at exit) is in its exit status
            for msg in finished:
                msg["exit_code"], msg["stderr"] = p.returncode, err[-2000:]
        rest = [k for k in keys if k not in results]
        if rest:
            running.append(launch(rest))
    return results


@pytest.mark.parametrize("case, fmu_name", CASE_IDS, ids=[f"{c}-{f}" for c, f in CASE_IDS])
def test_pointer_misuse_in_subprocess(subprocess_results, case, fmu_name):
    rc, res, err = subprocess_results[(case, fmu_name)]
    assert rc != "timeout", f"{case} on {fmu_name} hung (killed after {HANG_TIMEOUT} s)"
    assert rc == 0, f"{case} on {fmu_name} crashed with return code {rc}: {err[-2000:]}"
    assert res["status"] == fmi2Error, res
    for w in SUBPROCESS_CASES[case][1]:
        alternatives = w if isinstance(w, tuple) else (w,)
        assert any(a.lower() in res["log"].lower() for a in alternatives), \
            f"none of {alternatives} in the logged message {res['log']!r}"
    assert res["recovered"], "fmi2Reset did not make the instance usable again"


# ------------------------------------------------------------------ dead instance pointers (subprocess)
#
# A pointer that is not a live instance of this FMU (freed, NULL, garbage, a byte copy of an
# instance, another FMU's instance, an FMU state) must get fmi2Error from every function that
# takes an fmi2Component, and fmi2FreeInstance must ignore it, without the FMU reading or
# writing through it.  Each call is checked against a control: the same call on a live twin
# in the same state, which must not be refused, so that the fmi2Error is the pointer's doing.

fmi2DoStepStatus, fmi2LastSuccessfulTime, fmi2Terminated = 0, 2, 3   # fmi2StatusKind
V = P = ctypes.c_void_p   # as in conftest: a pointer argument takes None, an array or an address

_EXTRA_SIGNATURES = {   # the FMI functions conftest does not declare
    "fmi2GetString": (ctypes.c_int, [V, P, ctypes.c_size_t, P]),
    "fmi2SetString": (ctypes.c_int, [V, P, ctypes.c_size_t, P]),
    "fmi2GetDirectionalDerivative": (ctypes.c_int, [V, P, ctypes.c_size_t, P, ctypes.c_size_t, P, P]),
    "fmi2SetRealInputDerivatives": (ctypes.c_int, [V, P, ctypes.c_size_t, P, P]),
    "fmi2GetRealOutputDerivatives": (ctypes.c_int, [V, P, ctypes.c_size_t, P, P]),
    "fmi2CancelStep": (ctypes.c_int, [V]),
    "fmi2GetStatus": (ctypes.c_int, [V, ctypes.c_int, P]),
    "fmi2GetRealStatus": (ctypes.c_int, [V, ctypes.c_int, P]),
    "fmi2GetIntegerStatus": (ctypes.c_int, [V, ctypes.c_int, P]),
    "fmi2GetBooleanStatus": (ctypes.c_int, [V, ctypes.c_int, P]),
    "fmi2GetStringStatus": (ctypes.c_int, [V, ctypes.c_int, P]),
}


def fmi_function(lib, name: str):
    """lib's function `name` with its C signature."""
    if name not in _EXTRA_SIGNATURES:
        return getattr(lib, name)   # declared by conftest
    f = lib[name]   # a new function object: conftest's shared ones stay as they are
    f.restype, f.argtypes = _EXTRA_SIGNATURES[name]
    return f


def _first_var(fmu: RawFMU, kind: str, settable: bool):
    """(vrs, values, n) of the FMU's first `kind` variable (an input or parameter if settable),
    at its start value; an empty request (n = 0) when the FMU has none (PPRPlant: no Integer or
    Boolean variables)."""
    for v in fmu.md.modelVariables:
        if v.type == kind and (v.causality != "output" or not settable):
            start = int(v.start in ("true", "1")) if kind == "Boolean" else int(v.start or 0)
            return vrs(v.valueReference), ints(start), 1
    return None, None, 0


def _int_call(kind: str, setting: bool):
    """A call of fmi2Get/Set{kind} with the FMU's first such variable (or none)."""
    def call(fmu, fn, p, ctx):
        vr, val, n = _first_var(fmu, kind, settable=setting)
        return fn(p, vr, n, val if setting or not n else ints(0))
    return call


# fname: (the state the call is allowed in, whether a live instance refuses it too, the call).
# ctx: a state, its serialised bytes and a communication point of a live instance in that state.
COMPONENT_CALLS = {
    "fmi2SetDebugLogging": ("stepping", False, lambda fmu, fn, p, ctx: fn(p, 1, 0, None)),
    "fmi2SetupExperiment": ("instantiated", False, lambda fmu, fn, p, ctx: fn(p, 0, 0.0, 0.0, 0, 0.0)),
    "fmi2EnterInitializationMode": ("instantiated", False, lambda fmu, fn, p, ctx: fn(p)),
    "fmi2ExitInitializationMode": ("initialisation", False, lambda fmu, fn, p, ctx: fn(p)),
    "fmi2GetReal": ("stepping", False, lambda fmu, fn, p, ctx: fn(p, vrs(fmu.vr("x")), 1, reals(0.0))),
    "fmi2GetInteger": ("stepping", False, _int_call("Integer", setting=False)),
    "fmi2GetBoolean": ("stepping", False, _int_call("Boolean", setting=False)),
    "fmi2GetString": ("stepping", False, lambda fmu, fn, p, ctx: fn(p, None, 0, None)),
    "fmi2SetReal": ("instantiated", False, lambda fmu, fn, p, ctx: fn(p, vrs(fmu.vr("m_x")), 1, reals(0.5))),
    "fmi2SetInteger": ("instantiated", False, _int_call("Integer", setting=True)),
    "fmi2SetBoolean": ("instantiated", False, _int_call("Boolean", setting=True)),
    "fmi2SetString": ("instantiated", False, lambda fmu, fn, p, ctx: fn(p, None, 0, None)),
    "fmi2GetFMUstate": ("stepping", False, lambda fmu, fn, p, ctx: fn(p, ctypes.byref(ctypes.c_void_p()))),
    "fmi2SetFMUstate": ("stepping", False, lambda fmu, fn, p, ctx: fn(p, ctx["state"])),
    "fmi2FreeFMUstate": ("stepping", False,
                         lambda fmu, fn, p, ctx: fn(p, ctypes.byref(ctypes.c_void_p(ctx["state"])))),
    "fmi2SerializedFMUstateSize": ("stepping", False,
                                   lambda fmu, fn, p, ctx: fn(p, ctx["state"], ctypes.byref(ctypes.c_size_t()))),
    "fmi2SerializeFMUstate": ("stepping", False, lambda fmu, fn, p, ctx: fn(
        p, ctx["state"], ctypes.create_string_buffer(len(ctx["blob"])), len(ctx["blob"]))),
    "fmi2DeSerializeFMUstate": ("stepping", False, lambda fmu, fn, p, ctx: fn(
        p, ctypes.create_string_buffer(ctx["blob"], len(ctx["blob"])), len(ctx["blob"]),
        ctypes.byref(ctypes.c_void_p()))),
    "fmi2GetDirectionalDerivative": ("stepping", True,
                                     lambda fmu, fn, p, ctx: fn(p, None, 0, None, 0, None, None)),
    "fmi2SetRealInputDerivatives": ("stepping", True, lambda fmu, fn, p, ctx: fn(p, None, 0, None, None)),
    "fmi2GetRealOutputDerivatives": ("stepping", True, lambda fmu, fn, p, ctx: fn(p, None, 0, None, None)),
    "fmi2DoStep": ("stepping", False, lambda fmu, fn, p, ctx: fn(p, ctx["t"], 0.01, 1)),
    "fmi2CancelStep": ("stepping", True, lambda fmu, fn, p, ctx: fn(p)),
    "fmi2GetStatus": ("stepping", False,
                      lambda fmu, fn, p, ctx: fn(p, fmi2DoStepStatus, ctypes.byref(ctypes.c_int()))),
    "fmi2GetRealStatus": ("stepping", False,
                          lambda fmu, fn, p, ctx: fn(p, fmi2LastSuccessfulTime, ctypes.byref(ctypes.c_double()))),
    "fmi2GetIntegerStatus": ("stepping", False,
                             lambda fmu, fn, p, ctx: fn(p, fmi2DoStepStatus, ctypes.byref(ctypes.c_int()))),
    "fmi2GetBooleanStatus": ("stepping", False,
                             lambda fmu, fn, p, ctx: fn(p, fmi2Terminated, ctypes.byref(ctypes.c_int()))),
    "fmi2GetStringStatus": ("stepping", False,
                            lambda fmu, fn, p, ctx: fn(p, fmi2DoStepStatus, ctypes.byref(ctypes.c_char_p()))),
    "fmi2Terminate": ("stepping", False, lambda fmu, fn, p, ctx: fn(p)),
    "fmi2Reset": ("stepping", False, lambda fmu, fn, p, ctx: fn(p)),
    "fmi2FreeInstance": ("stepping", False, lambda fmu, fn, p, ctx: fn(p)),   # last in a sweep: returns None
}
NO_COMPONENT = {"fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2Instantiate"}

# kind: whether each function is a case of its own (else one case calls them all, in the order
# above, fmi2FreeInstance last).  freed: fmi2FreeInstance has freed it;
# garbage: random bytes that were never an instance; copy: a byte-for-byte copy of a live
# instance (what a check of a magic field would accept); other_fmu: a live instance of the
# other FMU; fmu_state: a live FMU state; null: NULL.
DEAD_KINDS = {"freed": True, "garbage": True, "copy": False, "other_fmu": False, "fmu_state": False,
              "null": False}
DEAD_CASES = {f"{kind}:{fname}" for kind, each in DEAD_KINDS.items() if each for fname in COMPONENT_CALLS}
DEAD_CASES |= {f"{kind}:every_function" for kind, each in DEAD_KINDS.items() if not each}
DEAD_CASES |= {"free_twice", "free_twice_two_instances"}
DEAD_CASE_IDS = [(case, f) for case in sorted(DEAD_CASES) for f in FMU_NAMES]


def _libc_usable_size(p: int) -> int:
    f = ctypes.CDLL(None).malloc_usable_size
    f.restype, f.argtypes = ctypes.c_size_t, [ctypes.c_void_p]
    return f(p)


def prepared(fmu: RawFMU, state: str, name: str):
    """A live instance in `state` and its ctx (an FMU state and its bytes, the time)."""
    inst = fmu.instantiate(name)
    t = 0.0
    if state == "initialisation":
        inst.ok(inst.lib.fmi2SetupExperiment(inst.c, 0, 0.0, 0.0, 0, 0.0), "setup")
        inst.ok(inst.lib.fmi2EnterInitializationMode(inst.c), "enter")
    elif state == "stepping":
        inst.ok_setup()
        inst.ok(inst.do_step(0.0, 0.01), "doStep")
        t = 0.01
    s = inst.get_state()
    return inst, {"state": s, "blob": inst.serialize(s), "t": t}


def _free_twice(fmu: RawFMU, checks: dict) -> dict:
    """fmi2FreeInstance twice on an instance in each state; a new instance works after."""
    statuses = {}
    for state in ("instantiated", "initialisation", "stepping"):
        inst, _ = prepared(fmu, state, state)
        inst.lib.fmi2FreeInstance(inst.c)
        statuses[f"second fmi2FreeInstance ({state})"] = inst.lib.fmi2FreeInstance(inst.c)
        statuses[f"fmi2DoStep after it ({state})"] = inst.do_step(0.0, 0.01)
        checks[f"nothing logged ({state})"] = inst.take_log() == ""
    checks["a new instance runs as a fresh one"] = recovers(fmu.instantiate("after"), fmu)
    return statuses


def _free_twice_two_instances(fmu: RawFMU, checks: dict) -> dict:
    """a and b live; a freed twice: b goes on stepping as if nothing happened, then is freed
    twice too."""
    a, _ = prepared(fmu, "stepping", "a")
    b, ctx = prepared(fmu, "stepping", "b")
    a.lib.fmi2FreeInstance(a.c)
    statuses = {"second fmi2FreeInstance(a)": a.lib.fmi2FreeInstance(a.c), "fmi2DoStep(a)": a.do_step(0.01, 0.01)}
    checks["b steps on"] = b.do_step(ctx["t"], 0.01) == 0 and b.take_log() == ""
    checks["b runs as a fresh instance"] = recovers(b, fmu)
    b.lib.fmi2FreeInstance(b.c)
    statuses["second fmi2FreeInstance(b)"] = b.lib.fmi2FreeInstance(b.c)
    checks["nothing logged"] = a.take_log() == "" and b.take_log() == ""
    return statuses


def run_dead_case(case: str, fmu_name: str) -> None:
    """Runs one dead-pointer case (in a subprocess) and prints a JSON result: the statuses of the
    calls with the dead pointer, of the controls on a live twin, and checks that must be true."""
    fmu = RawFMU(fmu_name)
    checks: dict[str, bool] = {}
    controls: dict[str, int] = {}
    if case == "free_twice":
        print(json.dumps({"statuses": _free_twice(fmu, checks), "controls": {}, "checks": checks}), flush=True)
        return
    if case == "free_twice_two_instances":
        statuses = _free_twice_two_instances(fmu, checks)
        print(json.dumps({"statuses": statuses, "controls": {}, "checks": checks}), flush=True)
        return
    kind, fname = case.split(":")
    names = list(COMPONENT_CALLS) if fname == "every_function" else [fname]
    twin, twin_ctx = prepared(fmu, COMPONENT_CALLS[names[0]][0], "twin")   # live beside the dead pointer
    owner, ctx = prepared(fmu, COMPONENT_CALLS[names[0]][0], "owner")     # where the dead pointer comes from
    block = None   # a buffer the dead pointer points into: the FMU must not write it
    if kind == "freed":
        owner.take_log()
        owner.lib.fmi2FreeInstance(owner.c)   # nothing is instantiated until the calls: the address stays unused
        p = owner.c
    elif kind == "garbage":
        block = ctypes.create_string_buffer(np.random.default_rng(2).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    elif kind == "copy":
        block = ctypes.create_string_buffer(ctypes.string_at(owner.c, _libc_usable_size(owner.c)))
    elif kind == "other_fmu":
        owner, _ = prepared(RawFMU(next(n for n in FMU_NAMES if n != fmu_name)), "stepping", "other")
        p = owner.c
    elif kind == "fmu_state":
        p = ctx["state"]
    elif kind == "null":
        p = None
    else:
        raise ValueError(case)
    if block is not None:
        p, before = ctypes.cast(block, ctypes.c_void_p).value, block.raw
    statuses = {n: COMPONENT_CALLS[n][2](fmu, fmi_function(fmu.lib, n), p, ctx) for n in names}
    if block is not None:
        checks["the block is unchanged"] = block.raw == before
    checks["nothing logged through the dead pointer"] = owner.take_log() == ""
    if kind != "freed":
        checks["its owner still runs"] = recovers(owner, owner.fmu)
    if kind == "fmu_state":
        checks["the FMU state still restores"] = owner.set_state(ctx["state"]) == 0
    for n in names:   # the controls: a live instance in the same state does not refuse the call
        if n != names[0]:
            twin, twin_ctx = prepared(fmu, COMPONENT_CALLS[n][0], "twin")
        controls[n] = COMPONENT_CALLS[n][2](fmu, fmi_function(fmu.lib, n), twin.c, twin_ctx)
        if n == names[0] and n != "fmi2FreeInstance":
            checks["the twin still runs"] = recovers(twin, fmu)
    print(json.dumps({"statuses": statuses, "controls": controls, "checks": checks}), flush=True)


@pytest.mark.parametrize("case, fmu_name", DEAD_CASE_IDS, ids=[f"{c}-{f}" for c, f in DEAD_CASE_IDS])
def test_dead_instance_pointer_in_subprocess(subprocess_results, case, fmu_name):
    """fmi2Error from every call on a pointer that is not a live instance, nothing from
    fmi2FreeInstance; the child neither crashes nor hangs, exits 0, and the live instances go on."""
    rc, res, err = subprocess_results[(case, fmu_name)]
    assert rc != "timeout", f"{case} on {fmu_name} hung (killed after {HANG_TIMEOUT} s)"
    assert rc == 0, f"{case} on {fmu_name} crashed with return code {rc}: {err[-2000:]}"
    # (no exit_code: the process died in a later case, which reports it)
    assert res.get("exit_code", 0) == 0, f"the child exited with {res['exit_code']}: {res['stderr']}"
    wrong = {n: st for n, st in res["statuses"].items()
             if st != (None if n.startswith(("fmi2FreeInstance", "second fmi2FreeInstance")) else fmi2Error)}
    assert wrong == {}, f"not refused with fmi2Error (fmi2FreeInstance: not ignored): {wrong}"
    accepted_live = {n: st for n, st in res["controls"].items() if not COMPONENT_CALLS[n][1]}
    assert fmi2Error not in accepted_live.values(), f"the control on a live instance was refused: {accepted_live}"
    assert all(res["checks"].values()), res["checks"]


@pytest.mark.parametrize("name", FMU_NAMES)
def test_every_function_taking_an_instance_is_covered(name):
    """The dead-pointer cases call every FMI 2.0 function the FMU exports that takes an
    fmi2Component: the common and Co-Simulation ones (it exports no Model Exchange function)."""
    import fmpy

    header = (Path(fmpy.__file__).parent / "c-code" / "fmi2Functions.h").read_text()
    declare = r"FMI2_Export\s+fmi2\w+TYPE\s+(fmi2\w+)\s*;"
    me_start, cs_start = header.rindex("for Model Exchange"), header.rindex("for Co-Simulation")
    model_exchange = set(re.findall(declare, header[me_start:cs_start]))
    declared = set(re.findall(declare, header)) - model_exchange
    assert len(declared) == 34 and len(model_exchange) == 10
    assert set(COMPONENT_CALLS) == declared - NO_COMPONENT
    lib = RawFMU(name).lib
    assert [f for f in sorted(declared) if not hasattr(lib, f)] == []
    assert [f for f in sorted(model_exchange) if hasattr(lib, f)] == []


# ------------------------------------------------------------------ instances in several threads

def run_threads(fmu_name: str, n_threads: int, held: int, lives: int) -> None:
    """Subprocess driver: n_threads threads, each with `held` instances alive throughout and
    `lives` short-lived ones one after the other (instantiate, 3 steps, free, free again, a step
    on the freed pointer), so that the list of live instances keeps changing while the other
    threads look their pointers up; ctypes releases the GIL in each FMI call, so the calls
    overlap.  Every run is checked bit for bit against a single-threaded one.  Prints JSON."""
    import threading

    fmu = RawFMU(fmu_name)
    want = reference(fmu)
    failures: list[str] = []

    def worker(k: int) -> None:
        try:
            kept = [fmu.instantiate(f"t{k}h{i}") for i in range(held)]
            for i in range(lives):
                inst = fmu.instantiate(f"t{k}l{i}")
                if bits(run(inst, {}, 0.01, 3, schedule=schedule_for(fmu))) != want[:3]:
                    failures.append(f"thread {k}, instance {i}: results differ")
                c = inst.c
                inst.free()
                inst.lib.fmi2FreeInstance(c)
                if inst.lib.fmi2DoStep(c, 0.03, 0.01, 1) != fmi2Error:
                    failures.append(f"thread {k}, instance {i}: a freed instance stepped")
            for inst in kept:
                if bits(run(inst, {}, 0.01, 20, schedule=schedule_for(fmu))) != want:
                    failures.append(f"thread {k}: a held instance's results differ")
                inst.free()
        except Exception as exc:   # noqa: BLE001 - reported to the parent
            failures.append(f"thread {k}: {exc!r}")

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(n_threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print(json.dumps({"failures": failures[:20]}), flush=True)


@pytest.mark.parametrize("name", FMU_NAMES)
def test_threads_instantiate_step_and_free_their_own_instances(name, tmp_path):
    """Four threads at once, each holding 8 instances and running 200 short-lived ones: every
    run is bit-identical to a single-threaded one, every double free is ignored, the process
    exits 0.  A check of the lock around the list of live instances, but a weak one: Python
    threads overlap in the FMU only now and then (with the lock taken out, about 1 run in 10
    failed here)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), str(ROOT), env.get("PYTHONPATH", "")])
    env["TMPDIR"] = str(tmp_path)
    script = (f"import sys; sys.path.insert(0, {str(TESTS)!r}); import test_fmu_misuse as m; "
              f"m.run_threads({name!r}, 4, 8, 200)")
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=str(ROOT),
                       timeout=300, check=False)
    assert r.returncode == 0, f"exit {r.returncode}: {r.stderr[-3000:]}"
    assert json.loads(r.stdout.splitlines()[-1]) == {"failures": []}


@pytest.mark.parametrize("name", FMU_NAMES)
def test_every_single_byte_change_of_a_serialised_state_is_refused(name, request):
    """A serialised state carries a checksum: each of its bytes changed (two ways) is refused with
    a reason, the instance keeps working, and the intact bytes still restore."""
    fmu = RawFMU(name) if name == "PPRController" else request.getfixturevalue("plant" if name == "PPRPlant" else "sctm")
    with fmu.instantiate() as inst:
        inst.ok_setup({})
        s = inst.get_state()
        blob = inst.serialize(s)
        assert resealed(blob) == blob   # the test's checksum is the FMU's
        accepted = []
        for i in range(len(blob)):
            for mask in (0x01, 0x80):
                b = bytearray(blob)
                b[i] ^= mask
                st, p = inst.deserialize(bytes(b))
                if st == 0:
                    accepted.append((i, mask))
                    inst.free_state(p)
        log = inst.take_log()
        assert accepted == [], f"{len(accepted)} damaged states accepted, first {accepted[:5]}"
        assert "checksum mismatch" in log and "wrong magic, version or GUID" in log
        st, p = inst.deserialize(blob)
        assert st == 0 and inst.set_state(p) == 0
        inst.ok(inst.do_step(0.0, 0.01), "fmi2DoStep after the refusals")
        assert inst.free_state(p) == 0 and inst.free_state(s) == 0


@pytest.mark.parametrize("t0", [1e17, 2.0**60])
def test_a_step_below_the_times_resolution_is_refused(sctm, t0):
    """fmi2DoStep with t + h == t in floating point would do nothing and return fmi2OK: refused
    with a reason, the instance still answers."""
    with sctm.instantiate() as inst:
        inst.ok_setup({}, start_time=t0)
        assert inst.do_step(t0, 1.0) == 3   # fmi2Error
        assert "below the resolution of the time" in inst.take_log()
        assert inst.get(["x"]) == [0.5]


@pytest.mark.parametrize("name", FMU_NAMES)
def test_thousands_of_live_states_stay_distinct_and_freed_ones_are_refused(name, request):
    """The live-state set (a hash table since prefix reuse keeps thousands): states taken at
    different times each restore their own time, a freed one is refused (also after the table
    has grown and been rebuilt over its removed entries), and the states left live are freed by
    fmi2FreeInstance (the memory tests run this under ASan)."""
    fmu = RawFMU(name) if name == "PPRController" else request.getfixturevalue("plant" if name == "PPRPlant" else "sctm")
    rng = np.random.default_rng(8)
    with fmu.instantiate() as inst:
        inst.ok_setup({})
        live: dict[int, float] = {}
        freed: list[int] = []
        t = 0.0
        for _ in range(6):
            for _ in range(1500):
                live[inst.get_state()] = t
                inst.ok(inst.do_step(t, 0.001), "fmi2DoStep")
                t += 0.001
            for p in rng.choice(list(live), size=1000, replace=False).tolist():
                assert inst.free_state(p) == 0
                del live[p]
                freed.append(p)
        blobs = {p: inst.serialize(p) for p in list(live)[::50]}
        assert len(set(blobs.values())) == len(blobs)   # each its own time and state
        for p, blob in blobs.items():
            assert inst.set_state(p) == 0
            now = inst.get_state()
            assert inst.serialize(now) == blob
            assert inst.free_state(now) == 0
        gone = [p for p in freed[-200:] if p not in live]   # an address malloc gave out again is live
        assert gone and all(inst.set_state(p) != 0 for p in gone)
        assert len(live) == 6 * 500
