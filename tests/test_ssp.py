"""PPRSystem.ssp (sctm_cosim.ssp): PPRPlant closed by PPRController as an SSP 1.0 archive.

Its files pass the SSP 1.0 schemas (those fmpy ships) and join each FMU's outputs to the other's
inputs as the FMUs' modelDescription.xml declare them; libcosim loads it as it is
(`CosimExecution.from_ssp_file`), applies its parameter sets, and over 20 s of a switching
schedule at communication steps of 10, 1 and 0.1 ms follows the monolithic PPRSCTM.fmu within
the bound derived from the force's delay, to first order in the step; `export-fmu` writes it.

The runs reuse test_controller_fmu's co-simulation helpers (the schedule `law_at`, the
monolithic reference, fmpy's Jacobi master and `hold_bound`), over 20 s instead of their 6 s.
The whole file takes about 15 s, 6 of them libcosim's 200 000 steps at 0.1 ms.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

import numpy_model as nm
import test_controller_fmu as tcf
from cli_helpers import run_cli as cli
from conftest import fmu_file
from sctm_cosim.ssp import NAMESPACES, SSP_NAME, write_system_ssp

HORIZON = 20.0
STEPS = (100, 10, 1)
"""The communication steps in ticks of 0.1 ms (tcf.TICK): 10, 1 and 0.1 ms."""
SWITCH_TICKS = tuple(k for k in range(1, round(HORIZON / tcf.TICK)) if tcf.law_at(k) != tcf.law_at(k - 1))
VALUES = {**tcf.CASE1, "x0": 0.2, "y0": -0.3, "theta0": 0.4, "omega0": 0.5, "Kp[2]": 6.0, "m": 0.45,
          "controller": 3}
"""Start values that differ from the FMUs' own: a start state, Case 1's smooth laws, a gain, the
arm's mass (a parameter of both FMUs) and the law at the start (the controller's one unconnected input)."""
PLANT_VALUES = {"x0", "y0", "theta0", "omega0", "m"}


def model_variables(fmu: Path) -> dict[str, tuple[str, str, str | None]]:
    """name -> (causality, type, unit) from the FMU's modelDescription.xml."""
    from fmpy import read_model_description

    return {v.name: (v.causality, v.type, v.unit) for v in read_model_description(str(fmu)).modelVariables}


def schema_errors(xml: bytes, xsd: str) -> list[str]:
    """What the SSP 1.0 schema ``xsd`` (as fmpy ships it, fmpy/ssp/schema) finds wrong in ``xml``."""
    import fmpy.ssp
    from lxml import etree

    schema = etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / xsd))
    schema.validate(etree.fromstring(xml))
    return [f"line {e.line}: {e.message}" for e in schema.error_log]


def ns(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NAMESPACES[prefix]}}}{name}"


@pytest.fixture(scope="module")
def archive(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, bytes]]:
    """PPRSystem.ssp written with VALUES, and its members by name."""
    path = write_system_ssp(tmp_path_factory.mktemp("ssp"), fmu_file("PPRPlant"), fmu_file("PPRController"), VALUES)
    with zipfile.ZipFile(path) as z:
        return path, {n: z.read(n) for n in z.namelist()}


# ------------------------------------------------------------------ the archive

def test_the_archive_holds_the_system_the_fmus_and_a_parameter_set_each(archive):
    path, files = archive
    assert path.name == SSP_NAME
    assert sorted(files) == ["SystemStructure.ssd", "resources/PPRController.fmu", "resources/PPRPlant.fmu",
                             "resources/controller.ssv", "resources/plant.ssv"]
    for name in ("PPRPlant", "PPRController"):
        assert files[f"resources/{name}.fmu"] == fmu_file(name).read_bytes()
    assert schema_errors(files["SystemStructure.ssd"], "SystemStructureDescription.xsd") == []
    for name in ("plant", "controller"):
        assert schema_errors(files[f"resources/{name}.ssv"], "SystemStructureParameterValues.xsd") == []
    # the validator is live: a file without its version, or with a connector of no kind known, fails
    broken = files["SystemStructure.ssd"].replace(b' version="1.0"', b"", 1)
    assert any("version" in e for e in schema_errors(broken, "SystemStructureDescription.xsd"))
    broken = files["SystemStructure.ssd"].replace(b'kind="input"', b'kind="sideways"', 1)
    assert schema_errors(broken, "SystemStructureDescription.xsd")
    from fmpy.ssp.ssd import read_ssd   # fmpy's own reader (it validates the .ssd and the .ssv)

    ssd = read_ssd(str(path))
    assert (ssd.version, ssd.name) == ("1.0", "PPRSystem")
    assert len(ssd.system.connections) == 8


def test_every_connection_joins_an_output_to_an_input_of_its_type(archive, tmp_path):
    """The components name the FMUs in resources/, their connectors are the FMUs' inputs and
    outputs (kind, type, unit, as modelDescription.xml says), the eight connections go from an
    output to an input of the same type, and every input is driven once but the law's."""
    _, files = archive
    root = ET.fromstring(files["SystemStructure.ssd"])
    components = root.findall(f"{ns('ssd:System')}/{ns('ssd:Elements')}/{ns('ssd:Component')}")
    assert [(c.get("name"), c.get("source")) for c in components] == [
        ("plant", "resources/PPRPlant.fmu"), ("controller", "resources/PPRController.fmu")]
    units = {u.get("name") for u in root.iter(ns("ssc:Unit"))}
    declared = {}
    for comp in components:
        fmu = tmp_path / Path(comp.get("source")).name
        fmu.write_bytes(files[comp.get("source")])
        md = model_variables(fmu)
        connectors = {}
        for c in comp.iter(ns("ssd:Connector")):
            (kind,) = list(c)
            connectors[c.get("name")] = (c.get("kind"), kind.tag.split("}")[1], kind.get("unit"))
        assert connectors == {n: v for n, v in md.items() if v[0] in ("input", "output")}, comp.get("name")
        assert {u for _, _, u in connectors.values() if u} <= units
        declared[comp.get("name")] = connectors
    joined = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
              for c in root.iter(ns("ssd:Connection"))]
    assert len(joined) == 8
    for start, out, end, inp in joined:
        assert declared[start][out][0] == "output" and declared[end][inp][0] == "input", (start, out, end, inp)
        assert declared[start][out][1:] == declared[end][inp][1:], (out, inp)
    driven = [(end, inp) for _, _, end, inp in joined]
    inputs = {(e, n) for e, cs in declared.items() for n, c in cs.items() if c[0] == "input"}
    assert len(set(driven)) == len(driven)
    assert inputs - set(driven) == {("controller", "controller")}   # the law: bound, changed by the tool


def test_the_default_experiment_and_the_parameter_sets(archive):
    """20 s at libcosim's fixed step of 1 ms; VALUES bound to each component that has them (the
    arm's mass to both), with the variable's type."""
    _, files = archive
    root = ET.fromstring(files["SystemStructure.ssd"])
    experiment = root.find(ns("ssd:DefaultExperiment"))
    assert (float(experiment.get("startTime")), float(experiment.get("stopTime"))) == (0.0, 20.0)
    (algorithm,) = experiment.iter(ns("osp:FixedStepAlgorithm"))
    assert float(algorithm.get("baseStepSize")) == 1e-3
    bindings = {c.get("name"): [b.get("source") for b in c.iter(ns("ssd:ParameterBinding"))]
                for c in root.iter(ns("ssd:Component"))}
    assert bindings == {"plant": ["resources/plant.ssv"], "controller": ["resources/controller.ssv"]}
    parse = {"Real": float, "Integer": int, "Boolean": lambda s: {"true": True, "false": False}[s]}
    for name, expected in (("plant", PLANT_VALUES), ("controller", set(VALUES) - PLANT_VALUES | {"m"})):
        md = model_variables(fmu_file("PPRPlant" if name == "plant" else "PPRController"))
        got = {}
        for p in ET.fromstring(files[f"resources/{name}.ssv"]).iter(ns("ssv:Parameter")):
            (value,) = list(p)
            kind = value.tag.split("}")[1]
            assert kind == md[p.get("name")][1], p.get("name")
            got[p.get("name")] = parse[kind](value.get("value"))
        assert got == {k: VALUES[k] for k in expected}, name


def test_bad_requests_are_refused_and_leave_nothing(tmp_path):
    plant, ctrl = fmu_file("PPRPlant"), fmu_file("PPRController")
    target = write_system_ssp(tmp_path, plant, ctrl)
    before = target.read_bytes()
    with pytest.raises(FileExistsError, match="--force") as exc:
        write_system_ssp(tmp_path, plant, ctrl, {"x0": 0.1})
    assert str(target) in str(exc.value) and target.read_bytes() == before
    assert write_system_ssp(tmp_path, plant, ctrl, overwrite=True) == target and target.read_bytes() == before
    out = tmp_path / "new"
    with pytest.raises(FileNotFoundError, match=re.escape(str(tmp_path / "nowhere.fmu"))):
        write_system_ssp(out, tmp_path / "nowhere.fmu", ctrl)
    with pytest.raises(ValueError, match="not a PPRPlant.fmu"):
        write_system_ssp(out, ctrl, plant)
    (tmp_path / "text.fmu").write_text("not a zip file\n")
    with pytest.raises(ValueError, match="not a readable FMU"):
        write_system_ssp(out, plant, tmp_path / "text.fmu")
    for values, error, words in [({"x_0": 1.0}, ValueError, "unknown parameter 'x_0'"),
                                 ({"fx": 1.0}, ValueError, "unknown parameter 'fx'"),   # a connected input
                                 ({"det_Mc": 1.0}, ValueError, "unknown parameter 'det_Mc'"),
                                 ({"controller": 1.5}, TypeError, "'controller' of PPRController.fmu is Integer"),
                                 ({"smooth_limit": 1}, TypeError, "is Boolean"),
                                 ({"x0": True}, TypeError, "is Real"),
                                 ({"x0": float("nan")}, ValueError, "not a finite number")]:
        with pytest.raises(error, match=words):
            write_system_ssp(out, plant, ctrl, values)
    with pytest.raises(ValueError, match="step_size"):
        write_system_ssp(out, plant, ctrl, step_size=0.0)
    assert not out.exists()


# ------------------------------------------------------------------ libcosim runs it

def jacobi_bound(ref: np.ndarray, h: float) -> np.ndarray:
    """The bound on |x|, |y|, |theta| of (libcosim - monolithic) at T = HORIZON, step h.

    libcosim's fixed-step master is a Jacobi one: over [t_k, t_k + h] the plant gets the
    controller's output of the step before, F(z(t_(k-1))) under the law of step k - 1. Away from
    a switch that force is at most 2h old, twice tcf.hold_bound's hold; over the step that starts
    at a switch t_s it is still the old law's, off by the jump J_s = |F_new - F_old| at t_s.
    With r_i as in hold_bound, to first order in h:
        |dq_i(T)| <= 2 hold_bound_i(h) + h * sum_s (T - t_s) r_i(t_s) J_s,
    J_s from the monolithic run's forces either side of t_s on its 1 ms grid. Call it with
    tcf.HORIZON = HORIZON (hold_bound reads it)."""
    t, z, F = ref[:, 0], ref[:, 1:7], ref[:, 7:9]
    k_s = [round(k * tcf.TICK / (t[1] - t[0])) for k in SWITCH_TICKS]
    r = np.array([np.linalg.norm(np.linalg.inv(nm.mass_matrix(nm.Robot(), z[k, 2]))[:, :2], axis=1) for k in k_s])
    jumps = np.array([(HORIZON - t[k]) * np.linalg.norm(F[k] - F[k - 1]) for k in k_s])
    return 2.0 * tcf.hold_bound(ref, h) + h * (jumps[:, None] * r).sum(axis=0)


def execution(ssp: Path):
    """libcosim's execution of the archive as it is (its step, its parameter sets), logging
    warnings only (its default is a line per FMI call)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    return CosimExecution.from_ssp_file(str(ssp))


def libcosim(ssp: Path, ticks: int) -> np.ndarray:
    """``ssp`` in libcosim at the step its default experiment gives (``ticks`` of 0.1 ms), the
    law changed at tcf.law_at's times through libcosim's override manipulator: the plant's state
    at every 10 ms up to HORIZON."""
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    ex = execution(ssp)
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    plant, ctrl = index["plant"], index["controller"]
    pr = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
    law_vr = next(v.reference for v in ex.slave_variables(ctrl) if v.name == b"controller")
    obs, man = CosimObserver.create_last_value(), CosimManipulator.create_override()
    ex.add_observer(observer=obs)
    ex.add_manipulator(manipulator=man)
    rows, law = [], tcf.law_at(0)
    for j in range(round(HORIZON / 0.01)):
        if tcf.law_at(100 * j) != law:
            law = tcf.law_at(100 * j)
            man.slave_integer_values(ctrl, [law_vr], [law])
        assert ex.step(100 // ticks)
        rows.append(obs.last_real_values(plant, [pr[n] for n in tcf.STATE]))
    assert ex.status().current_time == round(HORIZON * 1e9)   # so the step was the archive's
    return np.array(rows)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The monolithic reference on the 10 ms and 1 ms grids, fmpy's Jacobi master at 10 and 1 ms
    (tcf.monolithic, tcf.coupled and tcf.hold_bound read tcf.HORIZON when called: it is HORIZON
    while they run here), and libcosim running PPRSystem.ssp at each of STEPS, written
    with no parameters (the FMUs' own start: Case 1's state, law 1) as export-fmu writes it,
    but with the step in its default experiment."""
    folder = tmp_path_factory.mktemp("systems")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tcf, "HORIZON", HORIZON)
        ref_1ms = tcf.monolithic(10)
        out = {"ref": tcf.monolithic(100)[1:, 1:7],   # t = 10 ms .. HORIZON
               "bound": {ticks: jacobi_bound(ref_1ms, ticks * tcf.TICK) for ticks in STEPS},
               "jacobi": {ticks: tcf.coupled(ticks, jacobi=True) for ticks in (100, 10)}}
    for ticks in STEPS:
        ssp = write_system_ssp(folder / str(ticks), fmu_file("PPRPlant"), fmu_file("PPRController"),
                               step_size=ticks / 10_000)
        out[ticks] = libcosim(ssp, ticks)
    return out


def test_libcosim_follows_pprsctm_within_the_bound_to_first_order(runs):
    """Over 20 s at 10, 1 and 0.1 ms, max |libcosim - PPRSCTM| in x, y, theta is below
    jacobi_bound at each step (at 1 ms measured 1.0e-3 m, 1.4e-2 m, 6.7e-2 rad against 1.2 m,
    1.8 m, 6.5 rad: the bound gives the servo no credit) and falls with the step to first order:
    the ratio from one step to the next is within 5..20 (first order 10, second 100; measured
    10.2, 11.3, 16.2 from 10 to 1 ms, where theta is 1.1 rad off, and 10.0, 10.1, 10.6 from 1 to
    0.1 ms, where it is within 8..12)."""
    err = {ticks: np.abs(runs[ticks] - runs["ref"]).max(axis=0)[:3] for ticks in STEPS}
    assert err[100].min() > 1e-3, "the delay must show, or the ratio says nothing"
    for ticks in STEPS:
        assert np.all(err[ticks] < runs["bound"][ticks]), (ticks, err[ticks], runs["bound"][ticks])
    ratios = {(a, b): err[a] / err[b] for a, b in ((100, 10), (10, 1))}
    for pair, ratio in ratios.items():
        assert np.all((5.0 < ratio) & (ratio < 20.0)), (pair, ratio, err)
    assert np.all((8.0 < ratios[10, 1]) & (ratios[10, 1] < 12.0)), (ratios, err)


def test_libcosim_on_the_archive_is_fmpy_s_jacobi_master(runs):
    """The archive is the system test_controller_fmu couples in code: libcosim running it equals
    fmpy's Jacobi master (tcf.coupled) to 1e-12 (1 + |v|) over the 20 s, at 10 and 1 ms."""
    for ticks, jac in runs["jacobi"].items():
        assert runs[ticks].shape == jac.shape
        assert np.max(np.abs(runs[ticks] - jac) / (1 + np.abs(jac))) < 1e-12, ticks


def test_libcosim_applies_the_parameter_sets(archive):
    """libcosim honours the archive's .ssv bindings: read back from the FMUs in libcosim, every
    value in VALUES is the bound one (the arm's mass in both components), and the run starts from
    the bound position (1 ms later it is within 1e-3 of it; FMUs' own start: 0.5 m, 0.5 m, 1 rad)."""
    from libcosimpy.CosimObserver import CosimObserver

    ex = execution(archive[0])
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    assert ex.step(1)
    read = {"Real": obs.last_real_values, "Integer": obs.last_integer_values, "Boolean": obs.last_boolean_values}
    for s in ex.slave_infos():
        md = model_variables(fmu_file("PPRPlant" if s.name == b"plant" else "PPRController"))
        refs = {v.name.decode(): v.reference for v in ex.slave_variables(s.index)}
        names = [n for n in VALUES if n in md and md[n][0] in ("parameter", "input")]
        got = {n: read[md[n][1]](s.index, [refs[n]])[0] for n in names}
        assert got == {n: VALUES[n] for n in names}, s.name
        if s.name == b"plant":
            position = obs.last_real_values(s.index, [refs[n] for n in ("x", "y", "theta")])
            np.testing.assert_allclose(position, [VALUES["x0"], VALUES["y0"], VALUES["theta0"]], atol=1e-3)


# ------------------------------------------------------------------ export-fmu

def test_export_fmu_writes_the_system_and_refuses_to_overwrite_it(tmp_path):
    out = tmp_path / "fmus"
    r = cli("export-fmu", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert str(out / SSP_NAME) in r.stdout.splitlines()
    system = (out / SSP_NAME).read_bytes()
    with zipfile.ZipFile(out / SSP_NAME) as z:
        for name in ("PPRPlant.fmu", "PPRController.fmu"):
            assert z.read(f"resources/{name}") == (out / name).read_bytes()
        assert not [n for n in z.namelist() if n.endswith(".ssv")]   # the FMUs' own start values
    for fmu in out.glob("*.fmu"):   # only the system left: refused before any FMU is written
        fmu.unlink()
    r = cli("export-fmu", str(out), cwd=tmp_path)
    assert r.returncode == 2 and str(out / SSP_NAME) in r.stderr and "--force" in r.stderr, r.stderr
    assert [p.name for p in out.iterdir()] == [SSP_NAME]
    r = cli("export-fmu", str(out), "--force", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (out / SSP_NAME).read_bytes() == system   # the same archive, byte for byte


def test_export_fmu_for_fmi3_writes_fmi3_fmus_and_their_system(tmp_path):
    """`--fmi-version 3`: the three FMUs are the FMI 3.0 variants (fmpy's validator accepts them),
    and PPRSystem.ssp names those, still valid against the SSP 1.0 schema, with the same eight
    connections (libcosimpy 0.0.6 cannot load FMI 3.0 FMUs, so it is not run here)."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    out = tmp_path / "fmus3"
    r = cli("export-fmu", str(out), "--fmi-version", "3", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for fmu in sorted(out.glob("*.fmu")):
        assert read_model_description(str(fmu)).fmiVersion == "3.0", fmu
        assert validate_fmu(str(fmu)) == [], fmu
    with zipfile.ZipFile(out / SSP_NAME) as z:
        for name in ("PPRPlant.fmu", "PPRController.fmu"):
            assert z.read(f"resources/{name}") == (out / name).read_bytes() == fmu_file(name[:-4], 3).read_bytes()
        ssd = z.read("SystemStructure.ssd")
    assert schema_errors(ssd, "SystemStructureDescription.xsd") == []
    assert len(list(ET.fromstring(ssd).iter(ns("ssd:Connection")))) == 8
    r = cli("export-fmu", str(out), "--fmi-version", "4", cwd=tmp_path)
    assert r.returncode == 2 and "--fmi-version" in r.stderr
