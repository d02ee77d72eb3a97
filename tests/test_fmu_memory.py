"""Memory checks of the FMU binaries: valgrind over instantiate / run / reset /
free cycles, and an AddressSanitizer + UndefinedBehaviorSanitizer build that
runs the same cycles and the FMU test files."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from sctm_cosim.fmus import FMU_DIR_ENV, fmu_path

ROOT = Path(__file__).resolve().parents[1]
DRIVER = ROOT / "tests" / "c" / "fmu_cycles.c"
INPUTS = {"PPRPlant": ("PLANT", "fx"), "PPRSCTM": ("SCTM", "controller")}


def _fmi_headers() -> str:
    import fmpy

    return str(Path(fmpy.__file__).parent / "c-code")


def _compile_driver(out: Path, extra: list[str] = ()) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler on PATH (cc/gcc): the memory checks need one")
    exe = out / "fmu_cycles"
    subprocess.run([cc, "-Wall", "-Wextra", "-Werror", *extra, f"-I{_fmi_headers()}", str(DRIVER), "-o",
                    str(exe), "-ldl"], check=True)
    return exe


def _driver_args(fmu: Path, unpack: Path, cycles: int) -> list[str]:
    name = fmu.stem
    md = read_model_description(str(fmu))
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unpack / name)
    binary = unpack / name / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    kind, input_name = INPUTS[name]
    vr = next(v.valueReference for v in md.modelVariables if v.name == input_name)
    return [str(binary), md.guid, kind, str(vr), str(cycles)]


@pytest.mark.skipif(sys.platform != "linux", reason="the drivers load linux64 binaries")
@pytest.mark.parametrize("name", sorted(INPUTS))
def test_valgrind_finds_no_leaks_or_errors(tmp_path: Path, name: str) -> None:
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail("valgrind is not installed (apt-get install valgrind); .ci/run installs it")
    exe = _compile_driver(tmp_path)
    args = _driver_args(fmu_path(name), tmp_path, cycles=20)
    r = subprocess.run([valgrind, "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                        "--error-exitcode=9", "-q", str(exe), *args], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, f"valgrind reported problems (exit {r.returncode}):\n{r.stderr[-4000:]}"
    assert "definitely lost" not in r.stderr


@pytest.fixture(scope="module")
def asan_build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cmake = shutil.which("cmake")
    if cmake is None:
        pytest.fail("cmake is not on PATH: the sanitizer build needs it")
    build = tmp_path_factory.mktemp("asan")
    subprocess.run([cmake, "-S", str(ROOT / "fmu_src"), "-B", str(build), "-DSCTM_SANITIZE=ON",
                    "-DCMAKE_BUILD_TYPE=Debug", f"-DFMI2_HEADERS_DIR={_fmi_headers()}"],
                   check=True, capture_output=True)
    subprocess.run([cmake, "--build", str(build), "--target", "PPRPlant_fmu", "PPRSCTM_fmu",
                    "PPRController_fmu"],
                   check=True, capture_output=True)
    return build


def _sanitizer_env(fmu_dir: Path) -> dict[str, str]:
    cc = shutil.which("gcc") or shutil.which("cc")
    libs = []
    for lib in ("libasan.so", "libubsan.so"):
        p = subprocess.run([cc, f"-print-file-name={lib}"], capture_output=True, text=True).stdout.strip()
        if not os.path.isabs(p):
            pytest.fail(f"{lib} not found by {cc}: install the compiler's sanitizer runtime")
        libs.append(p)
    env = dict(os.environ)
    env.update({
        "LD_PRELOAD": ":".join(libs),
        # Python itself is not built with ASan: leaks in the interpreter are not ours.
        "ASAN_OPTIONS": "detect_leaks=0:halt_on_error=1:abort_on_error=0",
        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
        FMU_DIR_ENV: str(fmu_dir),
    })
    return env


@pytest.mark.skipif(sys.platform != "linux", reason="the sanitizer build is set up for gcc on Linux")
@pytest.mark.parametrize("name", sorted(INPUTS))
def test_sanitized_cycles_are_clean(asan_build: Path, tmp_path: Path, name: str) -> None:
    exe = _compile_driver(tmp_path, ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g"])
    args = _driver_args(asan_build / f"{name}.fmu", tmp_path, cycles=10)
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:halt_on_error=1", UBSAN_OPTIONS="halt_on_error=1")
    r = subprocess.run([str(exe), *args], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, f"sanitizer report (exit {r.returncode}):\n{r.stderr[-4000:]}"


@pytest.mark.skipif(sys.platform != "linux", reason="the sanitizer build is set up for gcc on Linux")
def test_fmu_tests_pass_on_the_sanitized_build(asan_build: Path) -> None:
    tests = sorted(str(p) for p in (ROOT / "tests").glob("test_fmu_*.py") if p.name != Path(__file__).name)
    assert tests, "no FMU test files found"
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-x", *tests],
                       capture_output=True, text=True, env=_sanitizer_env(asan_build), timeout=1200,
                       cwd=str(ROOT / "tests"))
    tail = (r.stdout + r.stderr)[-6000:]
    assert r.returncode == 0, f"FMU tests failed on the ASan/UBSan build:\n{tail}"
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr, tail
