"""The README stays true: its Python example runs, its FMU tables name real
variables, and its quick-start commands are the ones CI runs."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from fmpy import read_model_description

from sctm_cosim.fmus import fmu_path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_python_example_runs(tmp_path: Path) -> None:
    block = re.search(r"## Python API\s+```python\n(.*?)```", README, re.S).group(1)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    code = block + "\nprint('BEST', result.best.total, e.total, traj.states.shape)\n"
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "BEST" in r.stdout


def _names_in_table(section: str) -> set[str]:
    """Variable names in the first column of a README table, with i = 1..n (and r = 1..m, ...)
    expanded: `x[i]`, `x[r,i]`."""
    import itertools

    names: set[str] = set()
    for line in section.splitlines():
        if not line.startswith("| `"):
            continue
        first = line.split("|")[1]
        ranges = {v: int(n) for v, n in re.findall(r"\b([a-z]) = 1\.\.(\d+)", first)}
        for tok in re.findall(r"`([^`]+)`", first):
            index = re.search(r"\[([a-z](?:,[a-z])*)\]", tok)
            if index and all(v in ranges for v in index.group(1).split(",")):
                letters = index.group(1).split(",")
                for combo in itertools.product(*(range(1, ranges[v] + 1) for v in letters)):
                    names.add(tok.replace(index.group(0), "[" + ",".join(map(str, combo)) + "]"))
            elif ".." not in tok:
                names.add(tok)
        for base, lo, hi in re.findall(r"`(\w+)\[(\d+)\]`\.\.`\w+\[(\d+)\]`", first):
            names.update(f"{base}[{i}]" for i in range(int(lo), int(hi) + 1))
    return names


def test_fmu_tables_name_real_variables() -> None:
    for name in ("PPRPlant", "PPRSCTM"):
        section = README.split(f"### {name}.fmu", 1)[1].split("\n### ", 1)[0].split("\n## ", 1)[0]
        listed = _names_in_table(section)
        actual = {v.name for v in read_model_description(str(fmu_path(name))).modelVariables}
        assert listed, f"no table for {name}"
        assert listed <= actual, f"README lists variables {sorted(listed - actual)} that {name} does not have"
    # every PPRSCTM variable is documented (its table adds to the plant's, minus the force inputs)
    plant = _names_in_table(README.split("### PPRPlant.fmu", 1)[1].split("### PPRSCTM.fmu", 1)[0])
    sctm = _names_in_table(README.split("### PPRSCTM.fmu", 1)[1].split("\n## ", 1)[0])
    actual = {v.name for v in read_model_description(str(fmu_path("PPRSCTM"))).modelVariables}
    missing = actual - (plant - {"fx", "fy"}) - sctm
    assert not missing, f"README does not document {sorted(missing)}"


def test_quick_start_matches_ci() -> None:
    quick = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"```sh\n(.*?)\n```", quick, re.S)
    assert commands == ['pip install . && sctm-cosim run scenarios/case1.toml', 'pip install ".[test]" && pytest']
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install ".[test]"' in ci and re.search(r"^pytest", ci, re.M)
