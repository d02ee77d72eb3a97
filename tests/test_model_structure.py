"""modelDescription.xml's <ModelStructure> declares the real direct dependencies of the outputs
on the inputs (issue #19), and the FMUs behave as declared: an output declared independent of
every input does not move when an input is set between steps; a declared one does."""

from __future__ import annotations

import pytest

from conftest import fmpy_slave, fmu_file
from sctm_cosim.fmus import FMU_NAMES

# Inputs set between steps, two values each, the second different from the first.
INPUT_CHANGES = {"PPRPlant": {"fx": (1.5, -4.0), "fy": (-2.0, 3.0)}, "PPRSCTM": {"controller": (1, 2)},
                 "PPRController": {"controller": (1, 2), "theta": (0.3, 1.2)}}
DECLARED = {"PPRPlant": set(), "PPRSCTM": {"fx", "fy", "det_Mc"}, "PPRController": {"fx", "fy", "det_Mc"}}


def _structure(name: str):
    from fmpy import read_model_description

    md = read_model_description(str(fmu_file(name)))
    return md, {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}


@pytest.mark.parametrize("name", FMU_NAMES)
def test_declared_output_dependencies(name: str):
    md, deps = _structure(name)
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    assert set(deps) == {v.name for v in md.modelVariables if v.causality == "output"}
    assert {o for o, d in deps.items() if d} == DECLARED[name]
    assert all(d <= inputs for d in deps.values())
    for output in DECLARED[name]:
        assert deps[output] == inputs


@pytest.mark.parametrize("name", FMU_NAMES)
def test_outputs_move_between_steps_only_where_declared(name: str):
    """After a few steps, each input change is made with no step: the outputs read before and
    after differ exactly for those the model structure says depend on that input."""
    md, deps = _structure(name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    reals = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    ints = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Integer"]
    bools = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Boolean"]
    with fmpy_slave(name) as (f, _):
        def outputs() -> dict[str, float]:
            values = dict(zip(reals, f.getReal([vr[n] for n in reals])))
            values |= dict(zip(ints, f.getInteger([vr[n] for n in ints]) if ints else []))
            return values | dict(zip(bools, f.getBoolean([vr[n] for n in bools]) if bools else []))

        moved: dict[str, set[str]] = {}
        t = 0.0
        for input_name, (first, second) in INPUT_CHANGES[name].items():
            setter = f.setInteger if md.modelVariables[vr[input_name]].type == "Integer" else f.setReal
            setter([vr[input_name]], [first])
            for _ in range(30):
                f.doStep(t, 0.01)
                t += 0.01
            before = outputs()
            setter([vr[input_name]], [second])
            after = outputs()
            moved[input_name] = {n for n in before if before[n] != after[n]}
    for input_name, names in moved.items():
        declared = {o for o, dep in deps.items() if input_name in dep}
        assert names == declared, (input_name, names, declared)
