"""The command line as a user runs it: ``python -m sctm_cosim.cli`` from this checkout, in a subprocess."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """`python -m sctm_cosim.cli ARGS` in ``cwd``, with this checkout first on the path."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return subprocess.run([sys.executable, "-m", "sctm_cosim.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def write_small_scenario(folder: Path) -> Path:
    """case1 cut to 3.2 s, 100 genes, population 12 (a run takes a second), as ``folder/small.toml``."""
    from sctm_cosim.scenario import load_scenario

    s = load_scenario(ROOT / "scenarios" / "case1.toml")
    s = s.with_overrides(
        name="small",
        timing=dataclasses.replace(s.timing, t_end=3.2),
        gene_count=100,
        weights=dataclasses.replace(s.weights, switch_sample=160),
        ga=dataclasses.replace(s.ga, population=12, elite=4, generations=3, checkpoint_every=1),
    )
    path = folder / "small.toml"
    path.write_text(s.to_toml())
    return path
