"""Shared fixtures for the FMU tests: where the two FMUs are, and a ctypes-level
FMU loader independent of fmpy's wrappers (so tests can pass NULLs, foreign
pointers, wrong GUIDs, and read every logged message).

The loader is also importable as a plain module (``import conftest``) by the
subprocess scripts of the misuse tests.
"""

from __future__ import annotations

import ctypes
import atexit
import shutil
import sys
import tempfile
import zipfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

from fmpy import read_model_description  # noqa: E402

from sctm_cosim.fmus import fmu_path  # noqa: E402

from ga_helpers import run_paper, small_scenario  # noqa: E402
from sctm_cosim.ga import GAResult  # noqa: E402
from sctm_cosim.scenario import Scenario, load_scenario  # noqa: E402

FMU_NAMES = ("PPRPlant", "PPRSCTM")
"""The FMUs that integrate the robot (a start state, an RK4 step); ``sctm_cosim.fmus.FMU_NAMES``
lists every shipped FMU, the controller too."""

fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal = 0, 1, 2, 3, 4
fmi2ModelExchange, fmi2CoSimulation = 0, 1

_LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                           ctypes.c_char_p)
_ALLOC = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t)
_FREE = ctypes.CFUNCTYPE(None, ctypes.c_void_p)
_STEP_FINISHED = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int)


class CallbackFunctions(ctypes.Structure):
    _fields_ = [("logger", _LOGGER), ("allocateMemory", _ALLOC), ("freeMemory", _FREE),
                ("stepFinished", _STEP_FINISHED), ("componentEnvironment", ctypes.c_void_p)]


_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]
_libc.free.restype = None

V = ctypes.c_void_p
P = ctypes.c_void_p   # any pointer argument: pass None, a ctypes array, or an int address
_SIGNATURES = {
    "fmi2Instantiate": (V, [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                            ctypes.POINTER(CallbackFunctions), ctypes.c_int, ctypes.c_int]),
    "fmi2FreeInstance": (None, [V]),
    "fmi2SetDebugLogging": (ctypes.c_int, [V, ctypes.c_int, ctypes.c_size_t, P]),
    "fmi2SetupExperiment": (ctypes.c_int, [V, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int,
                                           ctypes.c_double]),
    "fmi2EnterInitializationMode": (ctypes.c_int, [V]),
    "fmi2ExitInitializationMode": (ctypes.c_int, [V]),
    "fmi2Terminate": (ctypes.c_int, [V]),
    "fmi2Reset": (ctypes.c_int, [V]),
    "fmi2GetReal": (ctypes.c_int, [V, P, ctypes.c_size_t, P]),
    "fmi2GetInteger": (ctypes.c_int, [V, P, ctypes.c_size_t, P]),
    "fmi2GetBoolean": (ctypes.c_int, [V, P, ctypes.c_size_t, P]),
    "fmi2SetReal": (ctypes.c_int, [V, P, ctypes.c_size_t, P]),
    "fmi2SetInteger": (ctypes.c_int, [V, P, ctypes.c_size_t, P]),
    "fmi2SetBoolean": (ctypes.c_int, [V, P, ctypes.c_size_t, P]),
    "fmi2GetFMUstate": (ctypes.c_int, [V, P]),
    "fmi2SetFMUstate": (ctypes.c_int, [V, P]),
    "fmi2FreeFMUstate": (ctypes.c_int, [V, P]),
    "fmi2SerializedFMUstateSize": (ctypes.c_int, [V, P, P]),
    "fmi2SerializeFMUstate": (ctypes.c_int, [V, P, P, ctypes.c_size_t]),
    "fmi2DeSerializeFMUstate": (ctypes.c_int, [V, P, ctypes.c_size_t, P]),
    "fmi2DoStep": (ctypes.c_int, [V, ctypes.c_double, ctypes.c_double, ctypes.c_int]),
}


def compile_shared(out_dir: Path, name: str, sources: list[Path], *flags: str) -> ctypes.CDLL:
    """C ``sources`` compiled with the system compiler into ``out_dir/lib<name>.so`` (with
    ``fmu_src/model`` on the include path and libm linked), loaded."""
    import subprocess

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler on PATH (cc/gcc): this test compiles C code")
    lib = out_dir / f"lib{name}.so"
    subprocess.run([cc, "-O2", "-shared", "-fPIC", *flags, f"-I{ROOT / 'fmu_src' / 'model'}",
                    *map(str, sources), "-o", str(lib), "-lm"], check=True)
    return ctypes.CDLL(str(lib))


def fmu_file(name: str, fmi_version: int = 2) -> Path:
    """The FMU under test (FMI 2.0 or 3.0): the package's copy, or the one in the folder named
    by $SCTM_COSIM_FMU_DIR (e.g. a fresh or sanitized CMake build)."""
    return fmu_path(name, fmi_version)


_UNZIPPED: dict[str, Path] = {}


def unzipped(name: str) -> Path:
    """The FMU extracted once per process (a temporary folder)."""
    if name not in _UNZIPPED:
        d = Path(tempfile.mkdtemp(prefix=f"test_{name}_"))
        with zipfile.ZipFile(fmu_file(name)) as z:
            z.extractall(d)
        _UNZIPPED[name] = d
        atexit.register(shutil.rmtree, d, True)
    return _UNZIPPED[name]


class FMUError(AssertionError):
    pass


class RawFMU:
    """An FMU binary loaded with ctypes; makes ``Instance`` objects."""

    def __init__(self, name: str, directory: Path | None = None) -> None:
        self.name = name
        self.dir = Path(directory) if directory else unzipped(name)
        self.md = read_model_description(str(self.dir / "modelDescription.xml"))
        self.guid = self.md.guid
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.so_path = self.dir / "binaries" / "linux64" / f"{self.md.coSimulation.modelIdentifier}.so"
        self.resources = (self.dir / "resources").as_uri()   # fmuResourceLocation, as fmpy passes it
        self.lib = ctypes.CDLL(str(self.so_path))
        for fname, (res, args) in _SIGNATURES.items():
            f = getattr(self.lib, fname)
            f.restype = res
            f.argtypes = args

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def instantiate(self, instance_name: str = "test", guid: str | None = None,
                    fmu_type: int = fmi2CoSimulation, logging_on: bool = False,
                    resources: str | None | object = ...) -> "Instance":
        """resources: the fmuResourceLocation (a str, or None for NULL); by default the URI of the
        unzipped FMU's resources folder."""
        return Instance(self, instance_name, self.guid if guid is None else guid, fmu_type, logging_on, resources)


class Instance:
    """One FMU instance with a recording logger and name-based helpers.

    Every helper returns the fmi2Status; ``ok_*`` variants raise with the log.
    """

    def __init__(self, fmu: RawFMU, name: str, guid: str, fmu_type: int, logging_on: bool,
                 resources: str | None | object = ...) -> None:
        self.fmu = fmu
        self.lib = fmu.lib
        self.log: list[tuple[int, str, str]] = []

        def logger(env, inst, status, category, message):  # noqa: ANN001
            self.log.append((status, (category or b"").decode(errors="replace"),
                             (message or b"").decode(errors="replace")))

        self._refs = [_LOGGER(logger), _ALLOC(_libc.calloc), _FREE(_libc.free), _STEP_FINISHED()]
        self.cb = CallbackFunctions(self._refs[0], self._refs[1], self._refs[2], self._refs[3], None)
        self.c = self.lib.fmi2Instantiate(name.encode(), fmu_type, guid.encode() if guid is not None else None,
                                          None if resources is None else
                                          str(fmu.resources if resources is ... else resources).encode(),
                                          ctypes.byref(self.cb), 0, int(logging_on))

    # -- plumbing --------------------------------------------------------
    def messages(self) -> str:
        return " | ".join(m for _, _, m in self.log)

    def take_log(self) -> str:
        text = self.messages()
        self.log.clear()
        return text

    def ok(self, status: int, what: str) -> None:
        if status != fmi2OK:
            raise FMUError(f"{what} returned {status}: {self.take_log()}")

    def free(self) -> None:
        if self.c:
            self.lib.fmi2FreeInstance(self.c)
            self.c = None

    def __enter__(self) -> "Instance":
        return self

    def __exit__(self, *exc: object) -> None:
        self.free()

    def _split(self, values: dict) -> dict[str, list[tuple[int, object]]]:
        groups: dict[str, list[tuple[int, object]]] = {"Real": [], "Integer": [], "Boolean": []}
        for k, v in values.items():
            var = self.fmu.vars[k]
            groups[var.type].append((var.valueReference, v))
        return groups

    # -- values ----------------------------------------------------------
    def set(self, values: dict) -> int:
        """Set variables of any type by name; returns the first non-OK status."""
        for kind, items in self._split(values).items():
            if not items:
                continue
            vrs = (ctypes.c_uint * len(items))(*[r for r, _ in items])
            if kind == "Real":
                vals = (ctypes.c_double * len(items))(*[float(x) for _, x in items])
                st = self.lib.fmi2SetReal(self.c, vrs, len(items), vals)
            elif kind == "Integer":
                vals = (ctypes.c_int * len(items))(*[int(x) for _, x in items])
                st = self.lib.fmi2SetInteger(self.c, vrs, len(items), vals)
            else:
                vals = (ctypes.c_int * len(items))(*[1 if x else 0 for _, x in items])
                st = self.lib.fmi2SetBoolean(self.c, vrs, len(items), vals)
            if st != fmi2OK:
                return st
        return fmi2OK

    def get(self, names) -> list:
        """Values by name (Real as float, Integer/Boolean as int); raises on error."""
        out = []
        for n in names:
            var = self.fmu.vars[n]
            vr = (ctypes.c_uint * 1)(var.valueReference)
            if var.type == "Real":
                val = (ctypes.c_double * 1)()
                st = self.lib.fmi2GetReal(self.c, vr, 1, val)
            elif var.type == "Integer":
                val = (ctypes.c_int * 1)()
                st = self.lib.fmi2GetInteger(self.c, vr, 1, val)
            else:
                val = (ctypes.c_int * 1)()
                st = self.lib.fmi2GetBoolean(self.c, vr, 1, val)
            self.ok(st, f"get {n}")
            out.append(val[0])
        return out

    def outputs(self) -> dict:
        names = [v.name for v in self.fmu.md.modelVariables if v.causality == "output"]
        return dict(zip(names, self.get(names)))

    # -- life cycle ------------------------------------------------------
    def setup(self, values: dict | None = None, start_time: float = 0.0, stop_time: float | None = None) -> int:
        """SetupExperiment, set values, Enter/ExitInitializationMode: first non-OK status."""
        st = self.lib.fmi2SetupExperiment(self.c, 0, 0.0, start_time, int(stop_time is not None),
                                          float(stop_time or 0.0))
        if st != fmi2OK:
            return st
        if values:
            st = self.set(values)
            if st != fmi2OK:
                return st
        st = self.lib.fmi2EnterInitializationMode(self.c)
        if st != fmi2OK:
            return st
        return self.lib.fmi2ExitInitializationMode(self.c)

    def ok_setup(self, values: dict | None = None, **kw) -> None:
        self.ok(self.setup(values, **kw), "setup")

    def do_step(self, t: float, h: float) -> int:
        return self.lib.fmi2DoStep(self.c, t, h, 1)

    def reset(self) -> int:
        return self.lib.fmi2Reset(self.c)

    # -- FMU state -------------------------------------------------------
    def get_state(self, state: int | None = None) -> int:
        p = ctypes.c_void_p(state)
        self.ok(self.lib.fmi2GetFMUstate(self.c, ctypes.byref(p)), "fmi2GetFMUstate")
        return p.value

    def set_state(self, state) -> int:
        return self.lib.fmi2SetFMUstate(self.c, state)

    def free_state(self, state: int) -> int:
        p = ctypes.c_void_p(state)
        return self.lib.fmi2FreeFMUstate(self.c, ctypes.byref(p))

    def serialize(self, state: int) -> bytes:
        size = ctypes.c_size_t()
        self.ok(self.lib.fmi2SerializedFMUstateSize(self.c, state, ctypes.byref(size)), "size")
        buf = (ctypes.c_char * size.value)()
        self.ok(self.lib.fmi2SerializeFMUstate(self.c, state, buf, size.value), "serialize")
        return bytes(buf)

    def deserialize(self, data: bytes) -> tuple[int, int | None]:
        buf = (ctypes.c_char * max(1, len(data))).from_buffer_copy(data if data else b"\0")
        p = ctypes.c_void_p(None)
        st = self.lib.fmi2DeSerializeFMUstate(self.c, buf, len(data), ctypes.byref(p))
        return st, p.value


def run(inst: Instance, values: dict, dt: float, n: int, schedule=None, record=None,
        t0: float = 0.0) -> list[list]:
    """Set up ``inst`` and take n communication steps of dt at t_k = t0 + k dt.

    schedule: {k: {name: value}} inputs set before step k; record: output
    names read after every step (default: all outputs).  Returns the rows.
    """
    inst.ok_setup(values, start_time=t0)
    names = record or [v.name for v in inst.fmu.md.modelVariables if v.causality == "output"]
    rows = []
    for k in range(n):
        if schedule and k in schedule:
            inst.ok(inst.set(schedule[k]), f"set inputs at step {k}")
        t = t0 + k * dt
        inst.ok(inst.do_step(t, t0 + (k + 1) * dt - t), f"fmi2DoStep at t = {t}")
        rows.append(inst.get(names))
    return rows


def bits(rows) -> list:
    """Rows with floats turned into their exact bit patterns (for bit-for-bit comparison)."""
    return [[v.hex() if isinstance(v, float) else v for v in row] for row in rows]


# ---------------------------------------------------------------- fixtures

@pytest.fixture(scope="session")
def plant_path() -> Path:
    return fmu_file("PPRPlant")


@pytest.fixture(scope="session")
def sctm_path() -> Path:
    return fmu_file("PPRSCTM")


@pytest.fixture(scope="session")
def plant() -> RawFMU:
    return RawFMU("PPRPlant")


@pytest.fixture(scope="session")
def sctm() -> RawFMU:
    return RawFMU("PPRSCTM")


@pytest.fixture
def native():
    """sctm_cosim.native, whose library_path finds the native driver built with the FMUs under
    test: beside them in the CMake build folder $SCTM_COSIM_FMU_DIR names (skipped if that build
    made FMUs only, as the sanitizer's does), else the package's."""
    from sctm_cosim import native as module

    try:
        module.library_path()
    except FileNotFoundError as exc:
        pytest.skip(f"{exc}")
    return module


@pytest.fixture(scope="session", params=FMU_NAMES)
def any_fmu(request) -> RawFMU:
    return RawFMU(request.param)


# --------------------------------------------------------------------------- GA fixtures


@pytest.fixture(scope="module")
def small() -> Scenario:
    return small_scenario()


@pytest.fixture(scope="module")
def reference(small: Scenario) -> GAResult:
    """The paper GA's run on ``small`` with seed 7: what every equal run must reproduce."""
    return run_paper(small, seed=7)


@pytest.fixture(scope="session")
def case1() -> Scenario:
    """scenarios/case1.toml as shipped."""
    return load_scenario(ROOT / "scenarios" / "case1.toml")


@pytest.fixture(scope="session")
def case2() -> Scenario:
    """scenarios/case2.toml as shipped (starts at theta = 0, law 2's singularity)."""
    return load_scenario(ROOT / "scenarios" / "case2.toml")


@pytest.fixture(scope="session")
def case2_exact(case2: Scenario) -> Scenario:
    """case2 with the exact law and the clip (Scenario.with_exact_law): where schedules that live
    on the integrator step are found."""
    return case2.with_exact_law()


SNAPSHOT_CHECKSUM_AT = 56   # bytes of a serialised state before its checksum (magic, version, size, GUID)
SNAPSHOT_RUN_AT = 64        # ... and before its Run


def snapshot_checksum(blob: bytes) -> int:
    """fmi_core.c's FNV-1a of a serialised state, its checksum field taken as 0 (written here
    again, so that a test can forge a state whose checksum is right and whose values are not)."""
    b = bytearray(blob)
    b[SNAPSHOT_CHECKSUM_AT:SNAPSHOT_RUN_AT] = bytes(8)
    h = 1469598103934665603
    for byte in b:
        h = ((h ^ byte) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def resealed(blob: bytes) -> bytes:
    """A (changed) serialised state with its checksum made right again."""
    b = bytearray(blob)
    b[SNAPSHOT_CHECKSUM_AT:SNAPSHOT_RUN_AT] = snapshot_checksum(blob).to_bytes(8, "little")
    return bytes(b)


@contextmanager
def fmpy_slave(name: str, values: dict | None = None) -> Iterator[tuple]:
    """An initialised fmpy FMU2Slave of ``name`` and its value references by name."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu_file(name)))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    kind = {v.name: v.type for v in md.modelVariables}
    d = extract(str(fmu_file(name)), unzipdir=tempfile.mkdtemp(prefix="test_fmpy_"))
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    f.instantiate()
    try:
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        for k, v in (values or {}).items():
            {"Real": f.setReal, "Integer": f.setInteger, "Boolean": f.setBoolean}[kind[k]]([vr[k]], [v])
        f.exitInitializationMode()
        yield f, vr
        f.terminate()
    finally:
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
