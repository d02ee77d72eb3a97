"""The two FMUs as archives: fmpy's validator, the archive layout, the
modelDescription (capabilities, units, descriptions), and a rebuild from the
shipped sources with fmpy's own build that gives bit-identical results."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from conftest import FMU_NAMES, RawFMU, bits, fmu_file, run

# Real variables whose unit depends on the active law, so none can be declared:
# det(Mc) is in 1/kg^2 under law 1 and 1/(kg^2 m) under laws 2 and 3.
LAW_DEPENDENT_UNIT = {"det_Mc", "det_min", "det_guard", "dls_lambda[1]", "dls_lambda[2]",
                      "dls_lambda[3]", "dls_sigma"}   # lambda, sigma: in Mc's singular values' unit
MIXED_UNIT = {"twin_eps", "twin_deviation"}   # over x, y, theta, vx, vy, omega at once


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmpy_validate_reports_nothing(name):
    assert validate_fmu(str(fmu_file(name))) == []


@pytest.mark.parametrize("name", FMU_NAMES)
def test_archive_has_binary_and_all_sources(name):
    md = read_model_description(str(fmu_file(name)))
    with zipfile.ZipFile(fmu_file(name)) as z:
        names = set(z.namelist())
        assert "modelDescription.xml" in names
        assert f"binaries/linux64/{md.coSimulation.modelIdentifier}.so" in names
        root = ET.fromstring(z.read("modelDescription.xml"))
        listed = [f.get("name") for f in root.iterfind("CoSimulation/SourceFiles/File")]
        assert listed, "<SourceFiles> is empty"
        for f in listed:
            assert f"sources/{f}" in names, f"{f} is listed in <SourceFiles> but missing from sources/"
        # and every header the sources include is shipped too (sources/ is self-contained)
        shipped = {n[len("sources/"):] for n in names if n.startswith("sources/") and not n.endswith("/")}
        for f in shipped:
            text = z.read(f"sources/{f}").decode()
            for inc in re.findall(r'#include\s+"([^"]+)"', text):
                if inc.startswith("fmi2"):   # the standard's headers come with the importer
                    continue
                assert inc in shipped, f"sources/{f} includes {inc}, which is not in sources/"


@pytest.mark.parametrize("name", FMU_NAMES)
def test_model_description_capabilities(name):
    md = read_model_description(str(fmu_file(name)))
    assert md.fmiVersion == "2.0"
    assert md.modelExchange is None and md.coSimulation is not None
    cs = md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize is True
    assert cs.canGetAndSetFMUstate is True and cs.canSerializeFMUstate is True
    assert cs.canBeInstantiatedOnlyOncePerProcess is False
    # the raw attribute, exactly as the issue asks
    with zipfile.ZipFile(fmu_file(name)) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert root.find("CoSimulation").get("canHandleVariableCommunicationStepSize") == "true"


@pytest.mark.parametrize("name", FMU_NAMES)
def test_every_variable_has_a_description(name):
    md = read_model_description(str(fmu_file(name)))
    missing = [v.name for v in md.modelVariables if not (v.description or "").strip()]
    assert missing == []


@pytest.mark.parametrize("name", FMU_NAMES)
def test_every_real_variable_has_a_unit(name):
    """Units on every variable: FMI 2.0 gives only Real variables a unit; a
    dimensionless Real quantity should say unit="1".  The two det(Mc)
    variables are exempt (their unit changes with the law)."""
    md = read_model_description(str(fmu_file(name)))
    missing = [v.name for v in md.modelVariables
               if v.type == "Real" and not v.unit and not v.declaredType and v.name not in LAW_DEPENDENT_UNIT | MIXED_UNIT]
    assert missing == [], f"Real variables without a unit: {missing}"


@pytest.mark.parametrize("name", FMU_NAMES)
def test_units_are_defined(name):
    md = read_model_description(str(fmu_file(name)))
    defined = {u.name for u in md.unitDefinitions}
    used = {v.unit for v in md.modelVariables if v.unit}
    assert used <= defined


# ------------------------------------------------------------ rebuild from sources

SWITCHING_SCHEDULE = {0: {"controller": 1}, 60: {"controller": 3}, 120: {"controller": 2},
                      170: {"controller": 0}, 200: {"controller": 1}, 260: {"controller": 3}}
PLANT_SCHEDULE = {0: {"fx": 1.0, "fy": -0.5}, 50: {"fx": -2.0, "fy": 0.3}, 120: {"fx": 0.0, "fy": 0.0},
                  200: {"fx": 0.7, "fy": 1.2}}


def rebuild(name: str, work: Path) -> tuple[RawFMU, RawFMU]:
    """(original, rebuilt) RawFMU: binaries stripped, rebuilt by fmpy's build, re-zipped."""
    from fmpy.build import build_platform_binary
    from fmpy.util import create_zip_archive

    src = work / "unzipped"
    with zipfile.ZipFile(fmu_file(name)) as z:
        z.extractall(src)
    shutil.rmtree(src / "binaries" / "linux64")   # a stale binary must not survive
    (work / "build").mkdir()
    try:
        build_platform_binary(str(src.resolve()), build_dir=str(work / "build"),
                              cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    except subprocess.CalledProcessError as exc:
        pytest.fail(f"{name}.fmu cannot be rebuilt from its sources/ with fmpy's build: {exc}")
    fmu = work / f"{name}.fmu"
    create_zip_archive(str(fmu), str(src))
    assert validate_fmu(str(fmu)) == []
    again = work / "from_zip"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(again)
    return RawFMU(name), RawFMU(name, again)


@pytest.mark.parametrize("name", FMU_NAMES)
def test_rebuilt_binary_gives_bit_identical_results(name, tmp_path):
    """Both builds are Release (-O3) with the same compiler here, so the
    results must agree bit for bit over 300 steps with six law switches
    (PPRSCTM) or four force changes (PPRPlant), all outputs and cost sums."""
    original, again = rebuild(name, tmp_path)
    fn = lambda f: ctypes.cast(f.lib.fmi2DoStep, ctypes.c_void_p).value  # noqa: E731
    assert fn(original) != fn(again), "the rebuilt binary was not loaded separately"
    schedule = SWITCHING_SCHEDULE if original.name == "PPRSCTM" else PLANT_SCHEDULE
    values = {"step_size": 0.005}
    rows = []
    for f in (original, again):
        with f.instantiate() as inst:
            rows.append(run(inst, values, 0.01, 300, schedule=schedule))
    assert bits(rows[0]) == bits(rows[1])
