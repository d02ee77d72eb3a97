"""The FMI 3.0 variants of the three FMUs (issue #19): built from the same model code and
variable table as the FMI 2.0 ones, on the same core.  fmpy's validator accepts them, their model
descriptions declare what the FMI 2.0 ones declare (plus the independent variable time), they
compute bit for bit what the FMI 2.0 FMUs compute on the same inputs, an FMU state crosses
between the versions, and the FMI 3.0 layer refuses bad calls with a reason."""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from conftest import fmu_file
from sctm_cosim.fmus import FMU_NAMES

STATE = ["x", "y", "theta", "vx", "vy", "omega"]
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
OK, ERROR = 0, 3


def descriptions(name: str):
    return read_model_description(str(fmu_file(name))), read_model_description(str(fmu_file(name, 3)))


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmpy_s_validator_accepts_the_fmi3_fmu(name: str):
    assert validate_fmu(str(fmu_file(name, 3))) == []


@pytest.mark.parametrize("name", FMU_NAMES)
def test_the_fmi3_description_declares_what_the_fmi2_one_does(name: str):
    """Same names, value references, causality, variability, start, range, unit and description;
    the instantiation token is the GUID; the outputs' direct dependencies are the same variables;
    time is the independent variable, after the table's value references."""
    md2, md3 = descriptions(name)
    assert md3.fmiVersion == "3.0" and md3.instantiationToken == md2.guid
    v2 = {v.name: v for v in md2.modelVariables}
    v3 = {v.name: v for v in md3.modelVariables}
    time = v3.pop("time")
    assert (time.causality, time.type, time.valueReference) == ("independent", "Float64", len(v2))
    assert sorted(v2) == sorted(v3)
    for n, a in v2.items():
        b = v3[n]
        assert b.type == FMI3_TYPE[a.type], n
        for attr in ("valueReference", "causality", "variability", "initial", "start", "min", "max",
                     "unit", "description"):
            assert getattr(a, attr) == getattr(b, attr), (n, attr)
    deps2 = {o.variable.name: sorted(d.name for d in o.dependencies) for o in md2.outputs}
    deps3 = {o.variable.name: sorted(d.name for d in o.dependencies) for o in md3.outputs}
    assert deps2 == deps3 and deps2, name


# ------------------------------------------------------------------ the same numbers

class Slaves:
    """One FMU as an fmpy FMI 2.0 and an fmpy FMI 3.0 slave, driven by the same calls."""

    def __init__(self, name: str) -> None:
        self.dirs, self.slaves = [], []
        for version, cls in ((2, FMU2Slave), (3, FMU3Slave)):
            path = fmu_file(name, version)
            md = read_model_description(str(path))
            d = tempfile.mkdtemp(prefix=f"fmi{version}_")
            extract(str(path), unzipdir=d)
            token = md.guid if version == 2 else md.instantiationToken
            s = cls(guid=token, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=f"{name}{version}")
            s.instantiate()
            self.dirs.append(d)
            self.slaves.append(s)
        self.md = read_model_description(str(fmu_file(name)))
        self.vars = {v.name: v for v in self.md.modelVariables}

    def set(self, values: dict) -> None:
        s2, s3 = self.slaves
        for n, x in values.items():
            v = self.vars[n]
            if v.type == "Real":
                s2.setReal([v.valueReference], [x])
                s3.setFloat64([v.valueReference], [x])
            elif v.type == "Integer":
                s2.setInteger([v.valueReference], [x])
                s3.setInt32([v.valueReference], [x])
            else:
                s2.setBoolean([v.valueReference], [x])
                s3.setBoolean([v.valueReference], [x])

    def start(self, values: dict) -> None:
        s2, s3 = self.slaves
        s2.setupExperiment(startTime=0.0)
        self.set(values)
        s2.enterInitializationMode()
        s2.exitInitializationMode()
        s3.enterInitializationMode(startTime=0.0)
        s3.exitInitializationMode()

    def reals(self) -> tuple[list[float], list[float]]:
        refs = [v.valueReference for v in self.md.modelVariables if v.type == "Real" and v.causality == "output"]
        return self.slaves[0].getReal(refs), self.slaves[1].getFloat64(refs)

    def step(self, t: float, h: float) -> None:
        self.slaves[0].doStep(t, h)
        self.slaves[1].doStep(t, h)

    def close(self) -> None:
        for s, d in zip(self.slaves, self.dirs):
            s.terminate()
            s.freeInstance()
            shutil.rmtree(d, ignore_errors=True)


def test_pprsctm_fmi3_follows_a_law_schedule_bit_for_bit_like_fmi2():
    """A 6 s run at 10 ms communication steps with the law changed every 0.25 s (a seeded random
    schedule of 0..3): every output of the FMI 3.0 FMU equals the FMI 2.0 FMU's after every
    step (so well within 1e-12), and the robot moves."""
    rng = np.random.default_rng(7)
    laws = rng.integers(0, 4, 24)
    both = Slaves("PPRSCTM")
    try:
        both.start({"controller": int(laws[0])})
        start = both.reals()[0]
        for k in range(600):
            if k % 25 == 0:
                both.set({"controller": int(laws[k // 25])})
            both.step(k * 0.01, 0.01)
            a, b = both.reals()
            assert a == b, k
        assert max(abs(p - q) for p, q in zip(a[:3], start[:3])) > 1e-2
    finally:
        both.close()


def test_ppr_plant_fmi3_integrates_changing_forces_like_fmi2():
    both = Slaves("PPRPlant")
    try:
        both.start({"theta0": 0.3})
        for k in range(300):
            both.set({"fx": 2.0 * np.sin(0.05 * k), "fy": -1.0 + 0.01 * k})
            both.step(k * 0.01, 0.01)
            a, b = both.reals()
            assert a == b, k
        assert abs(a[0] - 0.5) > 1e-2
    finally:
        both.close()


def test_ppr_controller_fmi3_gives_fmi2_s_forces():
    both = Slaves("PPRController")
    rng = np.random.default_rng(3)
    try:
        both.start({})
        for k in range(50):
            z = [*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi), *rng.uniform(-2, 2, 3)]
            both.set({**dict(zip(STATE, z)), "controller": k % 4})
            a, b = both.reals()
            assert a == b and np.all(np.isfinite(a)), k
    finally:
        both.close()


def test_an_fmu_state_serialised_by_fmi2_continues_in_fmi3():
    """The FMI 2.0 instance runs 1 s; its serialised state is restored in the FMI 3.0 instance
    (which only initialised); both then run 1 s more and agree bit for bit."""
    both = Slaves("PPRSCTM")
    s2, s3 = both.slaves
    try:
        both.start({"controller": 2})
        for k in range(100):
            s2.doStep(k * 0.01, 0.01)
        blob = s2.serializeFMUState(s2.getFMUState())
        state3 = s3.deserializeFMUState(blob)
        s3.setFMUState(state3)
        s3.freeFMUState(state3)
        assert s3.getFloat64([len(both.vars)]) == [pytest.approx(1.0, abs=1e-12)]   # time
        for k in range(100, 200):
            both.set({"controller": 1 + k % 3})
            both.step(k * 0.01, 0.01)
        a, b = both.reals()
        assert a == b
    finally:
        both.close()


# ------------------------------------------------------------------ refusals, with reasons

LOG3 = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
VR = ctypes.c_uint32


class Raw3:
    """The FMI 3.0 binary of PPRSCTM loaded with ctypes: every call returns its status; the
    messages the FMU logs are kept."""

    def __init__(self, tmp_path: Path) -> None:
        extract(str(fmu_file("PPRSCTM", 3)), unzipdir=str(tmp_path))
        self.md = read_model_description(str(tmp_path / "modelDescription.xml"))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.lib = ctypes.CDLL(str(tmp_path / "binaries" / "x86_64-linux" / "PPRSCTM.so"))
        self.lib.fmi3InstantiateCoSimulation.restype = ctypes.c_void_p
        self.lib.fmi3InstantiateModelExchange.restype = ctypes.c_void_p
        self.messages: list[str] = []
        self._log = LOG3(lambda env, status, cat, msg: self.messages.append(msg.decode()))
        self.c: int | None = None

    def instantiate(self, token: str | None = None, event_mode: bool = False) -> int | None:
        lib = self.lib
        lib.fmi3InstantiateCoSimulation.argtypes = [
            ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_bool, ctypes.c_bool, ctypes.c_bool,
            ctypes.c_bool, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, LOG3, ctypes.c_void_p]
        self.c = lib.fmi3InstantiateCoSimulation(
            b"raw3", (token or self.md.instantiationToken).encode(), b"", False, False, event_mode, False,
            None, 0, None, self._log, None)
        return self.c

    def call(self, fname: str, *args: object) -> int:
        return int(getattr(self.lib, fname)(ctypes.c_void_p(self.c), *args))

    def refs(self, *names: str) -> ctypes.Array:
        return (VR * len(names))(*[self.vr[n] for n in names])

    def set_float(self, name: str, x: float, n_values: int = 1) -> int:
        return self.call("fmi3SetFloat64", self.refs(name), ctypes.c_size_t(1), (ctypes.c_double * 1)(x),
                         ctypes.c_size_t(n_values))

    def set_int(self, name: str, x: int) -> int:
        return self.call("fmi3SetInt32", self.refs(name), ctypes.c_size_t(1), (ctypes.c_int32 * 1)(x),
                         ctypes.c_size_t(1))

    def get_float(self, name: str) -> tuple[int, float]:
        out = (ctypes.c_double * 1)()
        st = self.call("fmi3GetFloat64", self.refs(name), ctypes.c_size_t(1), out, ctypes.c_size_t(1))
        return st, out[0]

    def init(self) -> None:
        d = ctypes.c_double
        assert self.call("fmi3EnterInitializationMode", False, d(0), d(0.0), False, d(0)) == OK, self.messages
        assert self.call("fmi3ExitInitializationMode") == OK, self.messages

    def step(self, t: float, h: float, outs: bool = True) -> int:
        flags = [ctypes.c_bool() for _ in range(3)]
        last = ctypes.c_double()
        ptrs = [ctypes.byref(f) for f in flags] + [ctypes.byref(last)] if outs else [None] * 4
        return self.call("fmi3DoStep", ctypes.c_double(t), ctypes.c_double(h), True, *ptrs)

    def free(self) -> None:
        if self.c:
            self.lib.fmi3FreeInstance.argtypes = [ctypes.c_void_p]
            self.lib.fmi3FreeInstance(self.c)
            self.c = None

    def said(self, *words: str) -> bool:
        text = " | ".join(self.messages)
        return all(w in text for w in words)


@pytest.fixture
def raw3(tmp_path: Path):
    r = Raw3(tmp_path)
    yield r
    r.free()


def test_a_wrong_token_event_mode_or_model_exchange_is_refused_with_a_reason(raw3: Raw3):
    assert raw3.instantiate(token="{not-this-one}") is None
    assert raw3.said("instantiationToken", "{not-this-one}", "different builds")
    assert raw3.instantiate(event_mode=True) is None
    assert raw3.said("no event mode", "eventModeUsed = false")
    raw3.lib.fmi3InstantiateModelExchange.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p,
                                                      ctypes.c_bool, ctypes.c_bool, ctypes.c_void_p, LOG3]
    assert raw3.lib.fmi3InstantiateModelExchange(b"me", raw3.md.instantiationToken.encode(), b"", False,
                                                 False, None, raw3._log) is None
    assert raw3.said("Co-Simulation only")


def test_calls_out_of_order_are_refused_and_reset_recovers(raw3: Raw3):
    assert raw3.instantiate()
    assert raw3.step(0.0, 0.01) == ERROR and raw3.said("fmi3DoStep is not allowed in state Instantiated")
    assert raw3.call("fmi3Reset") == OK
    assert raw3.get_float("x")[0] == ERROR and raw3.said("fmi3GetFloat64 is not allowed")
    assert raw3.call("fmi3Reset") == OK
    raw3.init()
    assert raw3.set_float("m_x", 2.0) == ERROR and raw3.said("'m_x' is a fixed parameter", "fmi3ExitInitializationMode")
    assert raw3.call("fmi3Reset") == OK
    raw3.init()
    assert raw3.step(0.0, 0.01) == OK
    assert raw3.get_float("time") == (OK, pytest.approx(0.01, abs=1e-15))
    assert raw3.call("fmi3Terminate") == OK
    assert raw3.step(0.01, 0.01) == ERROR and raw3.said("not allowed in state Terminated")
    assert raw3.call("fmi3Reset") == OK
    raw3.init()
    x0 = next(v for v in raw3.md.modelVariables if v.name == "x0")
    assert raw3.get_float("x") == (OK, float(x0.start))   # the start value again


def test_bad_values_are_refused_and_name_the_variable(raw3: Raw3):
    assert raw3.instantiate()
    raw3.init()
    assert raw3.set_int("controller", 4) == ERROR and raw3.said("'controller' = 4", "range")
    raw3.call("fmi3Reset")
    raw3.init()
    assert raw3.set_float("time", 1.0) == ERROR and raw3.said("'time' is the independent variable")
    raw3.call("fmi3Reset")
    raw3.init()
    assert raw3.set_float("Kp[1]", 1.0, n_values=2) == ERROR and raw3.said("nValues = 2", "scalar")
    raw3.call("fmi3Reset")
    raw3.init()
    assert raw3.set_float("controller", 1.0) == ERROR and raw3.said("'controller', a Int32 variable",
                                                                   "fmi3Get/SetInt32")
    raw3.call("fmi3Reset")
    raw3.init()
    out = (ctypes.c_float * 1)()
    args = (ctypes.c_size_t(1), out, ctypes.c_size_t(1))
    assert raw3.call("fmi3GetFloat32", raw3.refs("x"), *args) == ERROR and raw3.said("no variables of this type")
    raw3.call("fmi3Reset")
    raw3.init()
    assert raw3.call("fmi3GetFloat32", None, ctypes.c_size_t(0), None, ctypes.c_size_t(0)) == OK
    assert raw3.step(0.0, 0.01, outs=False) == ERROR and raw3.said("must not be NULL")


def test_features_it_does_not_have_are_refused_and_a_freed_instance_is_not_read(raw3: Raw3):
    assert raw3.instantiate()
    raw3.init()
    for fname, why in (("fmi3EnterEventMode", "no event mode"), ("fmi3EnterConfigurationMode", "structural"),
                       ("fmi3EnterContinuousTimeMode", "Co-Simulation only")):
        raw3.call("fmi3Reset")
        assert raw3.call(fname) == ERROR and raw3.said(fname, why), fname
    c = raw3.c
    raw3.free()
    raw3.c = c
    assert raw3.call("fmi3Reset") == ERROR   # a freed pointer: refused, not read
    raw3.c = None
