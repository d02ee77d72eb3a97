"""examples/own_deap_script.py: a user's own DEAP algorithm on sctm_cosim's Evaluator."""

from __future__ import annotations

import dataclasses
import math
import os
import re
import subprocess
import sys
from pathlib import Path

from sctm_cosim.scenario import Timing, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "examples" / "own_deap_script.py"


def test_own_deap_script_runs_and_prints_a_finite_best(tmp_path: Path):
    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    small = s.with_overrides(timing=Timing(3.2, 0.01, 0.01), gene_count=100,
                             weights=dataclasses.replace(s.weights, switch_sample=160))
    scenario = tmp_path / "small.toml"
    scenario.write_text(small.to_toml())
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run([sys.executable, str(SCRIPT), str(scenario), "--generations", "2",
                           "--population", "8"], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    match = re.search(r"^best fitness: (\S+)", proc.stdout, re.MULTILINE)
    assert match, proc.stdout
    assert math.isfinite(float(match.group(1)))
    # DEAP's verbose logbook: generations 0, 1, 2
    assert re.search(r"^2\s+\d+\s", proc.stdout, re.MULTILINE), proc.stdout


def test_own_deap_script_help():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run([sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True,
                          timeout=60, env=env)
    assert proc.returncode == 0
    assert "--generations" in proc.stdout and "--population" in proc.stdout
