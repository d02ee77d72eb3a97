"""Issue #23: the user guide and API reference build without a warning, and every Python example
in the guide runs."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_site_builds_strictly_with_the_api_reference(tmp_path):
    """`mkdocs build --strict`: a broken link, a missing page or a docstring mkdocstrings cannot
    render fails the build."""
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True, timeout=600,
                       env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert r.returncode == 0, r.stdout + r.stderr
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("load_scenario", "Evaluator", "run_ga", "check_convergence", "check_with_fmu", "make_mapper"):
        assert name in api, name
    assert (tmp_path / "site" / "guide" / "index.html").is_file()


def test_the_guide_s_examples_run():
    """The guide's ```python blocks, in order, as one script in the repository's root."""
    guide = (ROOT / "docs" / "guide.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", guide, re.S)
    assert len(blocks) >= 5
    code = "\n".join(blocks) + "\nprint('GUIDE OK')\n"
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith("GUIDE OK")


def test_the_readme_s_fmpy_example_runs_on_exported_fmus(tmp_path):
    """README, "Using the FMUs in another tool": fmpy's simulate_fmu on `fmus/PPRSCTM.fmu` as
    `sctm-cosim export-fmu fmus` writes it (the README's other example: tests/test_readme.py)."""
    from sctm_cosim.fmus import export_fmus

    readme = (ROOT / "README.md").read_text()
    block = re.search(r"Example with fmpy:\s+```python\n(.*?)```", readme, re.S).group(1)
    export_fmus(tmp_path / "fmus")
    code = block + "\nprint('LAST', r['x'][-1], len(r))\n"
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "LAST" in r.stdout
