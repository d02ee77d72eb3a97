"""The command line as a user runs it: ``python -m sctm_cosim.cli`` from this checkout, in a subprocess."""

from __future__ import annotations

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
