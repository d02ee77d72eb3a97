"""Memory checks of the FMU binaries, FMI 2.0 and FMI 3.0: valgrind over instantiate / run /
reset / free cycles, and an AddressSanitizer + UndefinedBehaviorSanitizer build that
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

from sctm_cosim.fmus import FMU_DIR_ENV, FMU_NAMES, fmu_path

ROOT = Path(__file__).resolve().parents[1]
DRIVERS = {2: ROOT / "tests" / "c" / "fmu_cycles.c", 3: ROOT / "tests" / "c" / "fmu3_cycles.c"}
INPUTS = {"PPRPlant": ("PLANT", "fx"), "PPRSCTM": ("SCTM", "controller")}
CASES = [(name, version) for name in sorted(INPUTS) for version in sorted(DRIVERS)]
PLATFORM = {2: "linux64", 3: "x86_64-linux"}


def _fmi_headers() -> str:
    import fmpy

    return str(Path(fmpy.__file__).parent / "c-code")


def _compile_driver(out: Path, version: int, extra: list[str] = ()) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler on PATH (cc/gcc): the memory checks need one")
    exe = out / f"fmu{version}_cycles"
    subprocess.run([cc, "-Wall", "-Wextra", "-Werror", *extra, f"-I{_fmi_headers()}", str(DRIVERS[version]),
                    "-o", str(exe), "-ldl"], check=True)
    return exe


def _driver_args(fmu: Path, version: int, unpack: Path, cycles: int) -> list[str]:
    name = fmu.stem
    md = read_model_description(str(fmu))
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unpack / name)
    binary = unpack / name / "binaries" / PLATFORM[version] / f"{md.coSimulation.modelIdentifier}.so"
    kind, input_name = INPUTS[name]
    vr = next(v.valueReference for v in md.modelVariables if v.name == input_name)
    token = md.guid if version == 2 else md.instantiationToken
    return [str(binary), token, kind, str(vr), str(cycles)]


@pytest.mark.skipif(sys.platform != "linux", reason="the drivers load linux64 binaries")
@pytest.mark.parametrize("name, version", CASES)
def test_valgrind_finds_no_leaks_or_errors(tmp_path: Path, name: str, version: int) -> None:
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail("valgrind is not installed (apt-get install valgrind); .ci/run installs it")
    exe = _compile_driver(tmp_path, version)
    args = _driver_args(fmu_path(name, version), version, tmp_path, cycles=20)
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
    targets = [f"{n}{suffix}_fmu" for n in FMU_NAMES for suffix in ("", "_fmi3")]
    subprocess.run([cmake, "--build", str(build), "--target", *targets], check=True, capture_output=True)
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
@pytest.mark.parametrize("name, version", CASES)
def test_sanitized_cycles_are_clean(asan_build: Path, tmp_path: Path, name: str, version: int) -> None:
    exe = _compile_driver(tmp_path, version, ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g"])
    sub = "fmi3/" if version == 3 else ""
    args = _driver_args(asan_build / f"{sub}{name}.fmu", version, tmp_path, cycles=10)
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
