"""`export-fmu --policy/--scenario` (issue #16): a PPRSCTM.fmu that carries a trained policy and a
scenario as its start values, in resources/start_values.txt (read by the binary when it is
instantiated, restored by every reset) and in modelDescription.xml's start attributes. A tool
that sets nothing runs the policy: fmpy, fmusim and the Compliance Checker give the trajectory
of the bundled FMU given the same values explicitly; a bad line of the file refuses the instance
with the file, the line and the fix; export refuses bad values before it writes anything."""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from fmpy import extract, read_model_description, simulate_fmu

from conftest import RawFMU, fmi2OK, fmu_file
from sctm_cosim.fmu_start import START_FILE, StartValueError, export_start_values, read_variables, start_texts
from sctm_cosim.fmus import export_fmus
from sctm_cosim.policy.spec import INPUTS, Policy, Rule
from sctm_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TOOLS = Path(os.environ.get("SCTM_COSIM_FMI_TOOLS") or ROOT.parent / "shared" / "tools" / "fmi")
FMU_CHECK, FMUSIM = TOOLS / "fmuCheck.linux64", TOOLS / "fmusim"
STATE = ["x", "y", "theta", "vx", "vy", "omega"]
OUTPUTS = [*STATE, "active_law", "switch_count", "sample_count", "penalty_sum"]
STOP = 4.0


def small_policy() -> Policy:
    """Three rules that switch often on Case 1 (so a run without them looks nothing alike)."""
    return Policy((Rule(1, (0.1, 0.0, 0.0, 0.0, 0.0, 0.0), (0.5, 0.5, 1.0, 1.0, 1.0, 1.0)),
                   Rule(3, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0), (0.5, 0.5, 0.5, 1.0, 1.0, 1.0)),
                   Rule(2, (0.0, 0.2, -0.5, 0.0, 0.0, 0.0), (0.4, 0.4, 0.8, 1.0, 1.0, 1.0))),
                  INPUTS, "vote", hysteresis=0.1, dwell=0.05)


@pytest.fixture(scope="module")
def values() -> dict:
    """Case 1's values, then the policy's: what `export-fmu --scenario case1 --policy` builds in."""
    return export_start_values(load_scenario(ROOT / "scenarios" / "case1.toml"), small_policy())


@pytest.fixture(scope="module")
def exported(tmp_path_factory, values) -> dict[int, Path]:
    """PPRSCTM.fmu with the values built in, for FMI 2.0 and 3.0."""
    out = {}
    for version in (2, 3):
        folder = tmp_path_factory.mktemp(f"export{version}")
        export_fmus(folder, fmi_version=version, sctm_start_values=values, origin="test")
        out[version] = folder / "PPRSCTM.fmu"
    return out


def start_file(fmu: Path) -> dict[str, str]:
    """resources/start_values.txt of an FMU as name: value text."""
    with zipfile.ZipFile(fmu) as z:
        text = z.read(START_FILE).decode()
    lines = [ln.split("#", 1)[0].strip() for ln in text.splitlines()]
    return dict(tuple(part.strip() for part in ln.split("=", 1)) for ln in lines if ln)


def with_file(source: Path, target: Path, text: str | bytes | None, folder_entry: bool = False) -> Path:
    """A copy of the FMU ``source`` whose resources/start_values.txt is ``text`` (None: none; with
    ``folder_entry``, a folder of that name instead of a file)."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if not info.filename.startswith("resources/"):
                zout.writestr(info, zin.read(info))
        if folder_entry:
            zout.writestr(START_FILE + "/", b"")
        elif text is not None:
            zout.writestr(START_FILE, text.encode() if isinstance(text, str) else text)
    return target


# ---------------------------------------------------------------- the exported FMU runs the policy


@pytest.mark.parametrize("version", [2, 3])
def test_with_no_start_values_it_runs_the_policy_bit_for_bit(exported, values, version):
    bundled = fmu_file("PPRSCTM", version)
    mine = simulate_fmu(str(exported[version]), stop_time=STOP, output_interval=0.01, output=OUTPUTS)
    given = simulate_fmu(str(bundled), stop_time=STOP, output_interval=0.01, output=OUTPUTS, start_values=values)
    plain = simulate_fmu(str(bundled), stop_time=STOP, output_interval=0.01, output=OUTPUTS)
    for name in ("time", *OUTPUTS):
        assert np.array_equal(mine[name], given[name]), name
    assert mine["switch_count"][-1] >= 3 and len(set(mine["active_law"])) == 3   # the policy switches
    assert plain["switch_count"][-1] == 0 and not np.array_equal(mine["x"], plain["x"])


def test_a_scenario_alone_is_the_fmu_s_start(tmp_path):
    case2 = load_scenario(ROOT / "scenarios" / "case2.toml")
    given = export_start_values(case2)
    assert "policy_rules" not in given
    export_fmus(tmp_path, sctm_start_values=given)
    mine = simulate_fmu(str(tmp_path / "PPRSCTM.fmu"), stop_time=2.0, output=OUTPUTS)
    ref = simulate_fmu(str(fmu_file("PPRSCTM")), stop_time=2.0, output=OUTPUTS, start_values=given)
    plain = simulate_fmu(str(fmu_file("PPRSCTM")), stop_time=2.0, output=OUTPUTS)
    assert all(np.array_equal(mine[n], ref[n]) for n in OUTPUTS)
    assert not np.array_equal(mine["theta"], plain["theta"])


@pytest.mark.parametrize("version", [2, 3])
def test_the_xml_s_starts_are_the_file_s_and_the_rest_is_the_bundled_fmu(exported, values, version):
    fmu, bundled = exported[version], fmu_file("PPRSCTM", version)
    texts = start_file(fmu)
    assert set(texts) == set(values)
    new = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    old = {v.name: v for v in read_model_description(str(bundled)).modelVariables}
    for name, text in texts.items():
        assert new[name].start == text, name
        parsed = {"true": True, "false": False}.get(text, None)
        assert (parsed if parsed is not None else float(text)) == values[name], name
    changed = [n for n in old if old[n].start != new[n].start]
    assert changed and set(changed) <= set(texts)
    with zipfile.ZipFile(fmu) as a, zipfile.ZipFile(bundled) as b:
        names_a = [i.filename for i in a.infolist()]
        names_b = [i.filename for i in b.infolist()]
        assert [n for n in names_a if not n.startswith("resources/")] == names_b
        for n in names_b:
            if n != "modelDescription.xml":
                assert a.read(n) == b.read(n), n
        strip = re.compile(r'start="[^"]*"')   # the XML differs in start values only
        xa, xb = a.read("modelDescription.xml").decode(), b.read("modelDescription.xml").decode()
        assert strip.sub("", xa) == strip.sub("", xb) and xa != xb


def test_a_reset_restores_the_file_s_values(exported, values, tmp_path):
    """FMI 2.0 (the ctypes loader) and FMI 3.0 (fmpy): a parameter set, then the reset, gives the
    file's value back, not the compiled default."""
    names = ["policy_hysteresis", "Kp[1]", "policy_rules", "policy_use[4]"]
    changes = {"policy_hysteresis": 0.75, "Kp[1]": 3.0, "policy_rules": 1, "policy_use[4]": False}
    want = [values[n] for n in names]
    d2 = tmp_path / "fmi2"
    extract(str(exported[2]), unzipdir=str(d2))
    fmu = RawFMU("PPRSCTM", d2)
    with fmu.instantiate() as inst:
        for _ in range(2):
            assert inst.lib.fmi2SetupExperiment(inst.c, 0, 0.0, 0.0, 0, 0.0) == fmi2OK
            assert inst.lib.fmi2EnterInitializationMode(inst.c) == fmi2OK
            assert inst.get(names) == want, inst.take_log()
            assert inst.set(changes) == fmi2OK
            assert inst.get(names) == [0.75, 3.0, 1, 0]
            assert inst.reset() == fmi2OK
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(exported[3]))
    d3 = extract(str(exported[3]), unzipdir=str(tmp_path / "fmi3"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=d3, modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    try:
        for _ in range(2):
            s.enterInitializationMode()
            got = [*s.getFloat64([vr[names[0]], vr[names[1]]]), *s.getInt32([vr[names[2]]]),
                   *s.getBoolean([vr[names[3]]])]
            assert got == want
            s.setFloat64([vr[names[0]]], [0.75])
            assert s.getFloat64([vr[names[0]]]) == [0.75]
            s.reset()
    finally:
        s.freeInstance()


# ---------------------------------------------------------------- importers we did not write

needs_tools = pytest.mark.skipif(not (FMU_CHECK.is_file() and FMUSIM.is_file()),
                                 reason=f"the FMI importers are not at {TOOLS} (set SCTM_COSIM_FMI_TOOLS)")


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    rows = [ln.split(",") for ln in path.read_text().splitlines() if ln.strip()]
    header = [h.strip('"') for h in rows[0]]
    data = np.array([[float(v) for v in row] for row in rows[1:]])
    return {name: data[:, i] for i, name in enumerate(header)}


def _agrees_with_fmpy(tool: dict[str, np.ndarray], values: dict) -> None:
    ref = simulate_fmu(str(fmu_file("PPRSCTM")), stop_time=2.0, step_size=0.01, output_interval=0.01,
                       output=OUTPUTS, start_values=values)
    assert len(tool["time"]) == len(ref["time"])
    assert tool["switch_count"][-1] == ref["switch_count"][-1] >= 2
    assert np.array_equal(tool["active_law"], ref["active_law"])
    for n in STATE:
        np.testing.assert_allclose(tool[n], ref[n], rtol=0, atol=1e-12, err_msg=n)


@needs_tools
@pytest.mark.parametrize("version", [2, 3])
def test_fmusim_runs_the_policy_with_no_start_values(exported, values, version, tmp_path):
    out = tmp_path / "out.csv"
    done = subprocess.run([str(FMUSIM), "--interface-type", "cs", "--stop-time", "2", "--output-interval", "0.01",
                           "--output-file", str(out), str(exported[version])], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert not re.search(r"warning|error", done.stdout + done.stderr, re.IGNORECASE), done.stdout + done.stderr
    _agrees_with_fmpy(_read_csv(out), values)


@needs_tools
def test_the_compliance_checker_accepts_and_runs_it(exported, values, tmp_path):
    out, log = tmp_path / "out.csv", tmp_path / "log.txt"
    done = subprocess.run([str(FMU_CHECK), "-h", "0.01", "-s", "2", "-o", str(out), "-e", str(log),
                           str(exported[2])], capture_output=True, text=True, timeout=120)
    text = log.read_text()
    assert done.returncode == 0, text[-2000:]
    summary = text[text.index("FMU check summary:"):]
    assert re.search(r"FMU reported:\s+0 warning\(s\) and error\(s\)", summary), summary
    assert re.search(r"Checker reported:\s+0 Warning\(s\)\s+0 Error\(s\)", summary), summary
    _agrees_with_fmpy(_read_csv(out), values)


# ---------------------------------------------------------------- a bad file refuses the instance

BAD_LINES = [
    ("Kp[9] = 1\n", 1, ["'Kp[9]' is not a variable of PPRSCTM", "modelDescription.xml spells it"]),
    ("# a comment\n\n  x = 0.5   # the state\n", 3, ["'x' is an output, not a parameter", "remove the line"]),
    ("controller = 2\n", 1, ["'controller' is an input, not a parameter"]),
    ("Kp[1] 25\n", 1, ["is not `name = value`"]),
    ("= 3\n", 1, ["nothing before '='"]),
    ("Kp[1] = abc\n", 1, ["'Kp[1]' = 'abc' is not a number", "e.g. 0.25"]),
    ("Kp[1] = 1,5\n", 1, ["'Kp[1]' = '1,5' is not a number", "with '.'"]),
    ("Kp[1] =\n", 1, ["'Kp[1]' = '' is not a number"]),
    ("Kp[1] = nan\n", 1, ["is not a finite number"]),
    ("Kp[1] = 1e999\n", 1, ["is not a finite number"]),
    ("m_x = -1\n", 1, ["'m_x' = -1 is out of range", "give a value in the range"]),
    ("policy_rules = 13\n", 1, ["'policy_rules' = 13 is out of range [0, 12]"]),
    ("policy_rules = 2.5\n", 1, ["'policy_rules' = '2.5' is not an integer", "whole number"]),
    ("policy_rules = 99999999999\n", 1, ["beyond a 32-bit integer"]),
    ("policy_use[1] = yes\n", 1, ["'policy_use[1]' = 'yes' is not a Boolean", "true or false"]),
    ("Kp[1] = 2\r\nKp[1] = 3\r\n", 2, ["'Kp[1]' is set on line 1 already", "give each parameter once"]),
    ("# " + "a" * 1100 + "\n", 1, ["longer than 1024 characters"]),
    (b"Kp[1] = 2\nKp[2]\x00 = 3\n", 2, ["a NUL byte"]),
]


@pytest.mark.parametrize("text, line, words", BAD_LINES, ids=[f"bad{i}" for i in range(len(BAD_LINES))])
def test_a_bad_line_refuses_the_instance_with_the_file_the_line_and_the_fix(tmp_path, text, line, words):
    broken = with_file(fmu_file("PPRSCTM"), tmp_path / "broken.fmu", text)
    folder = Path(extract(str(broken), unzipdir=str(tmp_path / "u")))
    with RawFMU("PPRSCTM", folder).instantiate() as inst:
        assert not inst.c
        log = inst.messages()
    assert f"fmi2Instantiate: {folder / 'resources' / 'start_values.txt'}, line {line}: " in log, log
    for w in words:
        assert w in log, log


@pytest.mark.parametrize("text, words", [("policy_law[1] = 4\n", ["'policy_law[1]' = 4 is out of range [1, 3]"]),
                                         ("fx = 1\n", ["'fx' is an output"])])
def test_fmi3_refuses_a_bad_line_too_and_tools_see_why(tmp_path, text, words):
    from fmpy.fmi3 import FMU3Slave

    broken = with_file(fmu_file("PPRSCTM", 3), tmp_path / "broken3.fmu", text)
    md = read_model_description(str(broken))
    d = extract(str(broken), unzipdir=str(tmp_path / "u3"))
    seen: list[str] = []
    s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier)
    with pytest.raises(Exception):
        s.instantiate(logMessage=lambda env, status, category, message: seen.append(message.decode()))
    assert any("fmi3InstantiateCoSimulation: " in m and "start_values.txt, line 1: " in m
               and all(w in m for w in words) for m in seen), seen
    # fmpy's simulate_fmu on the zipped FMU 2.0: the logger it is given has the reason
    broken2 = with_file(fmu_file("PPRSCTM"), tmp_path / "broken2.fmu", text)
    got: list[str] = []
    with pytest.raises(Exception, match="instantiate"):
        simulate_fmu(str(broken2), stop_time=0.1, logger=lambda *a: got.append(a[-1].decode()))
    assert any("start_values.txt, line 1: " in m and all(w in m for w in words) for m in got), got


def test_a_start_values_txt_that_cannot_be_read_refuses_the_instance(tmp_path):
    broken = with_file(fmu_file("PPRSCTM"), tmp_path / "dir.fmu", None, folder_entry=True)
    folder = Path(extract(str(broken), unzipdir=str(tmp_path / "u")))
    assert (folder / START_FILE).is_dir()
    with RawFMU("PPRSCTM", folder).instantiate() as inst:
        assert not inst.c
        log = inst.messages()
    assert "start_values.txt cannot be read" in log and "remove it to start from the compiled defaults" in log, log


def test_resource_locations_as_tools_pass_them(tmp_path):
    """file:///p, file:/p, file://localhost/p, %-escapes (a space, '%', UTF-8), a trailing slash:
    the file's value; NULL, "", no resources folder, another scheme: the compiled default; another
    host, a bad escape: refused with the reason."""
    folder = tmp_path / "a b%c é"
    extract(str(with_file(fmu_file("PPRSCTM"), tmp_path / "k.fmu", "Kp[1] = 7.25\n")), unzipdir=str(folder))
    fmu = RawFMU("PPRSCTM", folder)
    res = folder / "resources"
    uri = res.as_uri()
    assert "%20" in uri and "%25" in uri and "%C3%A9" in uri
    default = next(float(v.start) for v in fmu.md.modelVariables if v.name == "Kp[1]")
    cases = {uri: 7.25, uri + "/": 7.25, "file:" + uri[len("file://"):]: 7.25,
             "file://localhost" + uri[len("file://"):]: 7.25, "FILE" + uri[4:]: 7.25, str(res): 7.25,
             None: default, "": default, (tmp_path / "nowhere").as_uri(): default, "http://example.org/r": default}
    for where, want in cases.items():
        with fmu.instantiate(resources=where) as inst:
            assert inst.c, (where, inst.messages())
            inst.ok_setup()
            assert inst.get(["Kp[1]"]) == [want], where
    for where, words in {"file://elsewhere/r": "names another host", uri.replace("%20", "%G0"): "not followed by two hex digits",
                         uri.replace("%20", "%00"): "%00", "file:relative/r": "not an absolute file: URI"}.items():
        with fmu.instantiate(resources=where) as inst:
            assert not inst.c, where
            assert words in inst.messages() and "pass the FMU's resources folder as a file: URI" in inst.messages()


def test_fmi3_reads_the_resource_path_as_a_plain_path(tmp_path):
    """FMI 3.0's resourcePath is a path, not a URI: '%20' in a folder's name is three characters."""
    from fmpy.fmi3 import FMU3Slave

    fmu3 = with_file(fmu_file("PPRSCTM", 3), tmp_path / "k3.fmu", "Kp[1] = 7.25\n")
    md = read_model_description(str(fmu3))
    d = extract(str(fmu3), unzipdir=str(tmp_path / "x%20y z"))
    s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    try:
        s.enterInitializationMode()
        assert s.getFloat64([next(v.valueReference for v in md.modelVariables if v.name == "Kp[1]")]) == [7.25]
    finally:
        s.freeInstance()


# ---------------------------------------------------------------- export refuses before it writes


@pytest.mark.parametrize("change, words", [
    ({"Kp[9]": 1.0}, ["PPRSCTM.fmu has no variable 'Kp[9]'", "did you mean", "Kp[1]"]),
    ({"x": 0.5}, ["'x' is an output of PPRSCTM.fmu, not a parameter"]),
    ({"controller": 2}, ["'controller' is an input of PPRSCTM.fmu, not a parameter"]),
    ({"policy_rules": 2.5}, ["policy_rules is an Integer parameter: give a whole number"]),
    ({"policy_use[1]": 3}, ["policy_use[1] is a Boolean parameter"]),
    ({"Kp[1]": math.inf}, ["Kp[1] is a Real parameter: give a finite number"]),
    ({"policy_rules": 13}, ["PPRSCTM.fmu refuses these start values", "'policy_rules' = 13 is outside its range"]),
    ({"policy_rules": 1, "sample_period": 0.0}, ["PPRSCTM.fmu refuses", "needs sample_period > 0"]),
])
def test_export_refuses_a_bad_value_before_it_writes_anything(tmp_path, change, words):
    out = tmp_path / "out"
    with pytest.raises(StartValueError) as err:
        export_fmus(out, sctm_start_values=change)
    for w in words:
        assert w in str(err.value), str(err.value)
    assert not out.exists()


def test_export_refuses_existing_files_without_force(tmp_path, values):
    export_fmus(tmp_path)
    before = (tmp_path / "PPRSCTM.fmu").read_bytes()
    with pytest.raises(FileExistsError, match="pass --force"):
        export_fmus(tmp_path, sctm_start_values=values)
    assert (tmp_path / "PPRSCTM.fmu").read_bytes() == before
    export_fmus(tmp_path, overwrite=True, sctm_start_values=values)
    assert start_file(tmp_path / "PPRSCTM.fmu")["policy_rules"] == "3"


def _scenario_with(tmp_path: Path, table: str, key: str, value: float) -> Path:
    data = tomllib.loads((ROOT / "scenarios" / "case1.toml").read_text())
    data.setdefault(table, {})[key] = value
    path = tmp_path / f"{table}-{key}.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def test_a_policy_is_exported_without_the_scenario_s_twin(tmp_path):
    """The twin ranks the GA's schedules and replays the input's law: the FMU refuses it beside a
    policy, so export leaves it out (twin_eps 0) and keeps every other value of the scenario."""
    from sctm_cosim.cli import main

    policy = tmp_path / "policy.toml"
    policy.write_text(small_policy().to_toml())
    scenario = _scenario_with(tmp_path, "penalty", "twin_eps", 1e-6)
    out = tmp_path / "out"
    assert main(["export-fmu", str(out), "--policy", str(policy), "--scenario", str(scenario), "-q"]) == 0
    plain = tmp_path / "plain"
    assert main(["export-fmu", str(plain), "--policy", str(policy), "--scenario",
                 str(_scenario_with(tmp_path, "penalty", "twin_eps", 0.0)), "-q"]) == 0
    texts = start_file(out / "PPRSCTM.fmu")
    assert float(texts["twin_eps"]) == 0.0 and texts == start_file(plain / "PPRSCTM.fmu")


def test_the_command_line_writes_the_policy_and_the_scenario(tmp_path, values):
    from sctm_cosim.cli import main

    policy = tmp_path / "policy.toml"
    policy.write_text(small_policy().to_toml())
    out = tmp_path / "out"
    assert main(["export-fmu", str(out), "--policy", str(policy), "--scenario",
                 str(ROOT / "scenarios" / "case1.toml"), "-q"]) == 0
    assert start_file(out / "PPRSCTM.fmu") == start_texts(read_variables(fmu_file("PPRSCTM")), values, "PPRSCTM")
    assert all((out / n).is_file() for n in ("PPRPlant.fmu", "PPRController.fmu", "PPRSystem.ssp"))
    assert (out / "PPRPlant.fmu").read_bytes() == fmu_file("PPRPlant").read_bytes()
    with zipfile.ZipFile(out / "PPRSCTM.fmu") as z:
        assert f"--policy {policy}" in z.read(START_FILE).decode()


def test_a_policy_needs_sample_instants():
    """A scenario file cannot have sample_period = 0 (its parser refuses it), but a Scenario built in
    Python can: export_start_values refuses it for a policy, naming the field."""
    import dataclasses

    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    s = dataclasses.replace(s, timing=dataclasses.replace(s.timing, sample_period=0.0))   # not validated
    assert export_start_values(s)["sample_period"] == 0.0   # no policy: the cost sums only are off
    with pytest.raises(StartValueError, match=r"--policy needs sample_period > 0 .*time\.sample_period is > 0"):
        export_start_values(s, small_policy())


@pytest.mark.parametrize("kind", ["bad policy", "policy and no scenario"])
def test_the_command_line_refuses_a_policy_it_cannot_run(tmp_path, capsys, kind):
    from sctm_cosim.cli import main

    policy = tmp_path / "policy.toml"
    policy.write_text(small_policy().to_toml())
    scenario: Path | None = ROOT / "scenarios" / "case1.toml"
    if kind == "bad policy":
        policy.write_text(small_policy().to_toml().replace('inference = "vote"', 'inference = "majority"'))
        words = [str(policy), "inference"]
    else:
        scenario, words = None, []
    out = tmp_path / "out"
    args = ["export-fmu", str(out), "--policy", str(policy), *(["--scenario", str(scenario)] if scenario else [])]
    status = main(args)
    err = capsys.readouterr().err
    if kind == "policy and no scenario":   # the FMU's defaults: sample_period 0.01, no twin
        assert status == 0, err
        assert start_file(out / "PPRSCTM.fmu")["policy_rules"] == "3"
        return
    assert status == 2 and all(w in err for w in words), err
    assert not out.exists()


# ---------------------------------------------------------------- memory


@pytest.mark.skipif(sys.platform != "linux", reason="the drivers load linux64 binaries")
@pytest.mark.parametrize("version", [2, 3])
def test_valgrind_finds_nothing_in_reading_the_file(exported, tmp_path, version):
    """The cycles driver of test_fmu_memory.py on the exported FMU: instances that read the file,
    and one refused for a bad line."""
    from test_fmu_memory import _compile_driver, _driver_args

    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail("valgrind is not installed (apt-get install valgrind); .ci/run installs it")
    exe = _compile_driver(tmp_path, version)
    args = _driver_args(exported[version], version, tmp_path, cycles=3)
    bad = tmp_path / "bad" / "resources"
    bad.mkdir(parents=True)
    (bad / "start_values.txt").write_text("Kp[1] = 2\npolicy_rules = 99\n")
    res = tmp_path / "PPRSCTM" / "resources"
    where = [res.as_uri(), bad.as_uri()] if version == 2 else [f"{res}/", f"{bad}/"]
    r = subprocess.run([valgrind, "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                        "--error-exitcode=9", "-q", str(exe), *args, *where], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, f"valgrind reported problems (exit {r.returncode}):\n{r.stderr[-4000:]}"
