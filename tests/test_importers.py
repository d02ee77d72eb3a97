"""Our FMUs in two FMI importers that we did not write (issue #19): the FMI Compliance Checker
(FMI Library) and Reference-FMUs' fmusim, from ../shared/tools/fmi/ beside the project.  Each
must load and run both FMUs with no warning and no error, and give fmpy's trajectory; fmusim runs
the FMI 3.0 variants too."""

from __future__ import annotations

import csv
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import fmu_file

TOOLS = Path(os.environ.get("SCTM_COSIM_FMI_TOOLS")
             or Path(__file__).resolve().parents[2] / "shared" / "tools" / "fmi")
"""The importers' folder: $SCTM_COSIM_FMI_TOOLS, or ../shared/tools/fmi beside the project."""
FMU_CHECK, FMUSIM = TOOLS / "fmuCheck.linux64", TOOLS / "fmusim"
needs_tools = pytest.mark.skipif(
    not (FMU_CHECK.is_file() and FMUSIM.is_file()),
    reason=f"the independent FMI importers are not at {TOOLS} (a clone outside the project's machines; "
           "set SCTM_COSIM_FMI_TOOLS to their folder)")
pytestmark = needs_tools

STOP, STEP = 2.0, 0.01
STATE = ["x", "y", "theta", "vx", "vy", "omega"]
NAMES = ["PPRPlant", "PPRSCTM"]
FORCES = (1.5, -2.0)
"""The plant's inputs fx, fy [N], constant, from an input file (its start is at rest)."""


def _input_file(name: str, tmp_path: Path) -> list[str]:
    """The tools' input option for ``name``: the forces for the plant; PPRSCTM runs on its own."""
    if name != "PPRSCTM":
        path = tmp_path / "forces.csv"
        path.write_text(f'"time","fx","fy"\n0,{FORCES[0]},{FORCES[1]}\n{STOP},{FORCES[0]},{FORCES[1]}\n')
        return [str(path)]
    return []


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip('"') for h in rows[0]]
    data = np.array([[float(v) for v in row] for row in rows[1:] if row], dtype=float)
    return {name: data[:, i] for i, name in enumerate(header)}


def _fmpy(name: str) -> dict[str, np.ndarray]:
    from fmpy import simulate_fmu

    forces = None
    if name != "PPRSCTM":
        forces = np.array([(0.0, *FORCES), (STOP, *FORCES)], dtype=[("time", float), ("fx", float), ("fy", float)])
    result = simulate_fmu(str(fmu_file(name)), stop_time=STOP, step_size=STEP, output_interval=STEP,
                          output=STATE, fmi_type="CoSimulation", input=forces)
    return {n: np.asarray(result[n], dtype=float) for n in ("time", *STATE)}


def _agrees(tool: dict[str, np.ndarray], name: str) -> None:
    ref = _fmpy(name)
    assert len(tool["time"]) == len(ref["time"]) == round(STOP / STEP) + 1
    np.testing.assert_allclose(tool["time"], ref["time"], rtol=0, atol=1e-12)
    moved = max(float(np.ptp(ref[n])) for n in STATE)
    assert moved > 1e-3, "the run should move the robot, or agreement says nothing"
    for n in STATE:
        np.testing.assert_allclose(tool[n], ref[n], rtol=0, atol=1e-12, err_msg=f"{name}: {n}")


def fmu_check(name: str, tmp_path: Path, *options: str) -> dict[str, np.ndarray]:
    """Runs the Compliance Checker on ``name`` for STOP s at steps of STEP, asserts it exits 0 with
    no warning and no error, and returns its output columns."""
    out, log = tmp_path / "out.csv", tmp_path / "log.txt"
    done = subprocess.run([str(FMU_CHECK), "-h", str(STEP), "-s", str(STOP), *options, "-o", str(out),
                           "-e", str(log), str(fmu_file(name))], capture_output=True, text=True, timeout=120)
    text = log.read_text()
    assert done.returncode == 0, text[-2000:]
    summary = text[text.index("FMU check summary:"):]
    assert re.search(r"FMU reported:\s+0 warning\(s\) and error\(s\)", summary), summary
    assert re.search(r"Checker reported:\s+0 Warning\(s\)\s+0 Error\(s\)", summary), summary
    return _read_csv(out)


@pytest.mark.parametrize("name", NAMES)
def test_the_compliance_checker_passes_and_agrees_with_fmpy(name: str, tmp_path: Path):
    inputs = [a for f in _input_file(name, tmp_path) for a in ("-i", f)]
    _agrees(fmu_check(name, tmp_path, *inputs), name)


@pytest.mark.parametrize("fmi_version", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_fmusim_runs_without_a_message_and_agrees_with_fmpy(name: str, fmi_version: int, tmp_path: Path):
    """fmusim runs the FMI 2.0 and the FMI 3.0 FMU; both give fmpy's FMI 2.0 trajectory."""
    out = tmp_path / "out.csv"
    starts = ["--start-value", "controller", "1"] if name == "PPRSCTM" else []
    starts += [a for f in _input_file(name, tmp_path) for a in ("--input-file", f)]
    done = subprocess.run([str(FMUSIM), "--interface-type", "cs", "--stop-time", str(STOP),
                           "--output-interval", str(STEP), *starts, "--output-file", str(out),
                           str(fmu_file(name, fmi_version))], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert not re.search(r"warning|error", done.stdout + done.stderr, re.IGNORECASE), done.stdout + done.stderr
    _agrees(_read_csv(out), name)


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_fmusim_runs_the_controller_and_gives_fmpy_s_forces(fmi_version: int, tmp_path: Path):
    """PPRController (no state) in fmusim, its inputs given as start values: every output row is
    the force fmpy's FMI 2.0 instance gives at that state and law (to 1e-12), and not zero."""
    from conftest import fmpy_slave

    inputs = {"x": 0.3, "theta": 0.7, "vy": -0.4, "controller": 2}
    out = tmp_path / "out.csv"
    starts = [a for k, v in inputs.items() for a in ("--start-value", k, str(v))]
    done = subprocess.run([str(FMUSIM), "--interface-type", "cs", "--stop-time", "0.05", "--output-interval",
                           "0.01", *starts, "--output-file", str(out), str(fmu_file("PPRController", fmi_version))],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert not re.search(r"warning|error", done.stdout + done.stderr, re.IGNORECASE), done.stdout + done.stderr
    got = _read_csv(out)
    with fmpy_slave("PPRController", inputs) as (slave, vrs):
        want = slave.getReal([vrs[n] for n in ("fx", "fy", "det_Mc")])
    assert min(abs(w) for w in want) > 1e-3
    for name, w in zip(("fx", "fy", "det_Mc"), want):
        np.testing.assert_allclose(got[name], w, rtol=0, atol=1e-12 * max(1.0, abs(w)), err_msg=name)
