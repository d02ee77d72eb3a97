"""Issue #23: the package's type hints hold: `mypy --strict` (configured in pyproject.toml) finds
nothing, so a user's type checker can trust them (the package ships py.typed)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_strict_passes(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mypy", "--strict", "--cache-dir", str(tmp_path / "cache"),
                        "sctm_cosim"], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-5000:] + r.stderr
    assert "Success: no issues found" in r.stdout
