"""Where the bundled FMUs are, and a thin, fast handle on one FMU instance.

The FMUs are built by CMake during ``pip install`` and shipped inside the
package (``sctm_cosim/fmus``).  Value references are never written here: they
are read from each FMU's modelDescription.xml.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, cast

from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)

from .atomic import atomic_write_bytes

FMU_NAMES = ("PPRPlant", "PPRSCTM", "PPRController")
_FMU_DIR = Path(__file__).resolve().parent / "fmus"
FMU_DIR_ENV = "SCTM_COSIM_FMU_DIR"
"""Environment variable naming another folder of FMUs (e.g. a sanitizer build)."""


SetCall = tuple[Callable[..., int], ctypes.Array[ctypes.c_uint], int, ctypes.Array[Any], str]
"""One prepared fmi2Set* call: (function, value references, count, values, its name for errors)."""


class FMUError(RuntimeError):
    """An FMI call returned an error; the message carries the FMU's own log."""


def package_file(relative: str) -> Path | None:
    """A file the install put into the package (an FMU, a native library).

    Looks next to this module first, then in the installed distribution, so a
    source checkout on sys.path still finds the binaries that `pip install .`
    built. None if neither has it.
    """
    here = Path(__file__).resolve().parent / relative
    if here.is_file():
        return here
    try:
        from importlib.metadata import PackageNotFoundError, distribution

        # an installed (PathDistribution) distribution's locate_file gives a pathlib.Path
        located = cast("os.PathLike[str]", distribution("sctm-cosim").locate_file(f"sctm_cosim/{relative}"))
        installed = Path(located)
    except (PackageNotFoundError, OSError):
        return None
    return installed if installed.is_file() else None


FMI_VERSIONS = (2, 3)
"""The FMI versions every FMU is built for: FMI 2.0 (the default, which the package itself runs)
and FMI 3.0 (the same model code and variable table; in a subfolder ``fmi3``)."""


def _check_version(fmi_version: int) -> str:
    """The FMUs' subfolder for ``fmi_version`` ("" for 2.0)."""
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"FMI version {fmi_version!r} is not built: choose one of "
                         f"{', '.join(map(str, FMI_VERSIONS))}")
    return "" if fmi_version == 2 else "fmi3/"


def fmu_path(name: str, fmi_version: int = 2) -> Path:
    """Path of a bundled FMU (``PPRPlant``, ``PPRSCTM`` or ``PPRController``) for FMI 2.0 or 3.0."""
    if name not in FMU_NAMES:
        raise ValueError(f"unknown FMU {name!r}: choose one of {', '.join(FMU_NAMES)}")
    sub = _check_version(fmi_version)
    override = os.environ.get(FMU_DIR_ENV)
    if override:
        path = Path(override) / f"{sub}{name}.fmu"
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing ({FMU_DIR_ENV} = {override})")
        return path
    bundled = package_file(f"fmus/{sub}{name}.fmu")
    if bundled is None:
        raise FileNotFoundError(
            f"{_FMU_DIR / (sub + name + '.fmu')} is missing: the FMUs are built by CMake when the package is "
            "installed; run `pip install .` in the repository"
        )
    return bundled


def export_fmus(directory: str | Path, overwrite: bool = False, fmi_version: int = 2,
                sctm_start_values: Mapping[str, float | int | bool] | None = None, origin: str = "") -> list[Path]:
    """Copy the FMUs (FMU_NAMES) of one FMI version into ``directory`` for use in other FMI tools.

    With ``sctm_start_values`` (PPRSCTM's parameters by name, e.g. a policy's
    ``fmu_parameters()``), PPRSCTM.fmu carries them: ``resources/start_values.txt``, which its
    binary reads when instantiated, and the same values as modelDescription.xml's start attributes
    (``fmu_start``); so a tool that sets nothing runs with them. ``origin`` is noted in that file.
    The values are checked (parameters of PPRSCTM that it initialises with) before anything is
    written; StartValueError names the first bad one."""
    from .fmu_start import check_start_values, fmu_with_start_values, read_variables, start_texts

    _check_version(fmi_version)
    sources = {n: fmu_path(n, fmi_version) for n in FMU_NAMES}
    built: bytes | None = None
    if sctm_start_values is not None:
        source = sources["PPRSCTM"]
        texts = start_texts(read_variables(source), sctm_start_values, source.name)
        check_start_values(sctm_start_values)
        built = fmu_with_start_values(source, texts, origin)
    out = Path(directory)
    targets = [out / f"{n}.fmu" for n in FMU_NAMES]
    existing = [t for t in targets if t.exists()]
    if existing and not overwrite:
        raise FileExistsError(
            f"{', '.join(map(str, existing))} already exist; pass --force to overwrite"
        )
    out.mkdir(parents=True, exist_ok=True)
    for name, target in zip(FMU_NAMES, targets):
        if name == "PPRSCTM" and built is not None:
            atomic_write_bytes(target, built)
        else:
            shutil.copyfile(sources[name], target)
    return targets


@dataclass
class LogBuffer:
    """Keeps the FMU's recent log messages so an error can say why."""

    messages: list[str] = field(default_factory=list)
    limit: int = 50

    def add(self, status: int, category: str, message: str) -> None:
        self.messages.append(f"[{category}] {message}")
        del self.messages[: -self.limit]

    def take(self) -> str:
        text = "; ".join(self.messages)
        self.messages.clear()
        return text


class FMUInstance:
    """One co-simulation instance with prepared ctypes calls.

    The ``*_raw`` attributes are fmpy's ctypes functions (argument types set);
    calling them directly skips fmpy's per-call Python wrapper, which matters
    in the per-candidate evaluation loop.
    """

    def __init__(self, path: str | Path, instance_name: str = "sctm") -> None:
        self.path = Path(path)
        self._closed = True   # until it is instantiated: close() has nothing to free
        try:
            self.model_description = read_model_description(str(self.path))
        except Exception as exc:   # fmpy raises zipfile's, lxml's or its own errors for a bad file
            raise FMUError(f"{self.path} is not a usable FMU ({type(exc).__name__}: {exc}); "
                           f"reinstall the package, or check {FMU_DIR_ENV}") from None
        self._unzipdir = tempfile.mkdtemp(prefix="sctm_fmu_")
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self.log = LogBuffer()
        try:
            extract(str(self.path), unzipdir=self._unzipdir)
            self._fmu = FMU2Slave(
                guid=self.model_description.guid,
                unzipDirectory=self._unzipdir,
                modelIdentifier=self.model_description.coSimulation.modelIdentifier,
                instanceName=instance_name,
            )
            self._callbacks = self._make_callbacks()
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=False)
        except Exception as exc:  # a missing binary, a full disk, a refused instantiate (a bare Exception)
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            raise FMUError(f"cannot instantiate {self.path.name}: {self.log.take() or exc}") from exc
        self.component = self._fmu.component
        dll = self._fmu.dll
        self.do_step_raw = dll.fmi2DoStep
        self.set_real_raw = dll.fmi2SetReal
        self.set_integer_raw = dll.fmi2SetInteger
        self.set_boolean_raw = dll.fmi2SetBoolean
        self.get_real_raw = dll.fmi2GetReal
        self.get_integer_raw = dll.fmi2GetInteger
        self.get_boolean_raw = dll.fmi2GetBoolean
        # fmi2SetFMUstate(component, state) with a state pointer as a Python int (prefix reuse)
        self.set_fmu_state_raw = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)(
            ctypes.cast(dll.fmi2SetFMUstate, ctypes.c_void_p).value or 0)
        self._closed = False

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        log = self.log

        def logger(env: int | None, instance: bytes | None, status: int, category: bytes | None,
                   message: bytes | None) -> None:  # the ctypes callback (fmi2CallbackLogger)
            log.add(status, (category or b"").decode(errors="replace"), (message or b"").decode(errors="replace"))

        cb = fmi2CallbackFunctions()
        self._logger_ref = fmi2CallbackLoggerTYPE(logger)
        cb.logger = self._logger_ref
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
        libc.free.argtypes = [ctypes.c_void_p]
        self._alloc_ref = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        self._free_ref = fmi2CallbackFreeMemoryTYPE(libc.free)
        cb.allocateMemory = self._alloc_ref
        cb.freeMemory = self._free_ref
        cb.stepFinished = fmi2StepFinishedTYPE()
        cb.componentEnvironment = None
        return cb

    def vr(self, name: str) -> int:
        """Value reference of a variable, by name."""
        try:
            return int(self.variables[name].valueReference)
        except KeyError:
            raise KeyError(f"{self.path.name} has no variable {name!r}") from None

    def vrs(self, names: Iterable[str]) -> ctypes.Array[ctypes.c_uint]:
        """A prepared ctypes array of value references."""
        refs = [self.vr(n) for n in names]
        return (ctypes.c_uint * len(refs))(*refs)

    def check(self, status: int, what: str) -> None:
        """Raise FMUError with the FMU's log if status is worse than fmi2Warning."""
        if status > 1:
            raise FMUError(f"{what} returned status {status}: {self.log.take() or 'no message logged'}")

    # Setting values by name (parameters, start values).
    def prepare_values(self, values: dict[str, float | int | bool]) -> list[SetCall]:
        """The fmi2Set* calls for ``values``, with their ctypes arrays built once."""
        groups: dict[str, list[tuple[int, float | int | bool]]] = {"Real": [], "Integer": [], "Boolean": []}
        for name, value in values.items():
            v = self.variables.get(name)
            if v is None:
                raise KeyError(f"{self.path.name} has no variable {name!r}")
            groups[v.type].append((v.valueReference, value))
        calls: list[SetCall] = []
        for kind, items in groups.items():
            if not items:
                continue
            refs = (ctypes.c_uint * len(items))(*[r for r, _ in items])
            vals: ctypes.Array[ctypes.c_double] | ctypes.Array[ctypes.c_int]
            if kind == "Real":
                vals = (ctypes.c_double * len(items))(*[float(x) for _, x in items])
                calls.append((self.set_real_raw, refs, len(items), vals, "fmi2SetReal"))
            elif kind == "Integer":
                vals = (ctypes.c_int * len(items))(*[int(x) for _, x in items])
                calls.append((self.set_integer_raw, refs, len(items), vals, "fmi2SetInteger"))
            else:
                vals = (ctypes.c_int * len(items))(*[1 if x else 0 for _, x in items])
                calls.append((self.set_boolean_raw, refs, len(items), vals, "fmi2SetBoolean"))
        return calls

    def set_values(self, values: dict[str, float | int | bool] | list[SetCall]) -> None:
        """Set variables of any type by name (or apply prepare_values' calls)."""
        calls = values if isinstance(values, list) else self.prepare_values(values)
        for fn, refs, n, vals, what in calls:
            self.check(fn(self.component, refs, n, vals), what)

    def function_pointer(self, name: str) -> ctypes.c_void_p:
        """The address of one of the FMU's exported functions, for a C caller (the C master)."""
        return ctypes.cast(getattr(self._fmu.dll, name), ctypes.c_void_p)

    def start(self, values: dict[str, float | int | bool] | list[SetCall], stop_time: float | None = None) -> None:
        """Reset, set parameters and start values, and initialise at t = 0."""
        f = self._fmu
        self.check(f.dll.fmi2Reset(self.component), "fmi2Reset")
        self.check(
            f.dll.fmi2SetupExperiment(self.component, 0, 0.0, 0.0, 1 if stop_time is not None else 0,
                                      float(stop_time or 0.0)),
            "fmi2SetupExperiment",
        )
        self.set_values(values)
        self.check(f.dll.fmi2EnterInitializationMode(self.component), "fmi2EnterInitializationMode")
        self.check(f.dll.fmi2ExitInitializationMode(self.component), "fmi2ExitInitializationMode")

    def close(self) -> None:
        """Free the instance and remove the unpacked FMU."""
        if self._closed:
            return
        self._closed = True
        try:
            self._fmu.freeInstance()
        finally:
            shutil.rmtree(self._unzipdir, ignore_errors=True)

    def __enter__(self) -> "FMUInstance":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
