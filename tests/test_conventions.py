"""Issue #23, in part: the habits a Python and command-line user brings (`--version`,
`python -m sctm_cosim`, documented exit statuses, `py.typed`, one version string everywhere)."""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys
from pathlib import Path

from fmpy import read_model_description

import sctm_cosim
from sctm_cosim.fmus import FMU_NAMES, fmu_path

from cli_helpers import ROOT, run_cli


def run_module(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """`python -m sctm_cosim ARGS` with this checkout first on the path."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "sctm_cosim", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_version_names_the_package_its_libraries_and_the_fmus(tmp_path):
    r = run_module("--version", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == f"sctm-cosim {importlib.metadata.version('sctm-cosim')}"
    assert f"fmpy {importlib.metadata.version('fmpy')}" in lines[1]
    assert f"DEAP {importlib.metadata.version('deap')}" in lines[1]
    for name in FMU_NAMES:
        guid = read_model_description(str(fmu_path(name))).guid
        assert f"{name}.fmu: FMI 2.0 co-simulation, GUID {guid}" in lines


def test_python_dash_m_behaves_like_the_command(tmp_path):
    a, b = run_module("profiles", cwd=tmp_path), run_cli("profiles", cwd=tmp_path)
    assert a.returncode == b.returncode == 0 and a.stdout == b.stdout and a.stdout
    bad = run_module("run", str(tmp_path / "missing.toml"), cwd=tmp_path)
    assert bad.returncode == 2 and "file not found" in bad.stderr
    none = run_module(cwd=tmp_path)
    assert none.returncode == 2 and "python -m sctm_cosim" in none.stderr   # argparse's usage, under this name


def test_help_lists_the_exit_statuses(tmp_path):
    text = " ".join(run_module("--help", cwd=tmp_path).stdout.split())
    for status in ("0 done", "1 failed", "2 bad input or environment", "3 check: not converged", "130 interrupted"):
        assert status in text


def test_one_version_string_everywhere():
    """pyproject.toml's version is the package's, every FMU's generationTool's and every
    summary.json's (results.versions)."""
    import tomllib

    from sctm_cosim.results import package_versions

    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert sctm_cosim.__version__ == importlib.metadata.version("sctm-cosim") == declared
    for name in FMU_NAMES:
        assert read_model_description(str(fmu_path(name))).generationTool == \
            f"sctm-cosim {declared} gen_model_description"
    assert package_versions()["sctm_cosim"] == declared


def test_the_distribution_is_marked_typed():
    files = {str(f) for f in importlib.metadata.files("sctm-cosim") or []}
    assert "sctm_cosim/py.typed" in files


def test_json_gives_the_summary_on_stdout_and_the_lines_on_stderr(tmp_path):
    """`run --json` and `simulate --json`: stdout is one JSON object, summary.json's content plus
    the folder; the human lines go to stderr."""
    import json

    from cli_helpers import write_small_scenario

    small = write_small_scenario(tmp_path)
    for args, out in ((["run", str(small), "--workers", "1", "--generations", "1", "--no-plots"], tmp_path / "r"),
                      (["simulate", str(small), "--law", "2"], tmp_path / "s")):
        r = run_module(*args, "--out", str(out), "--json", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        doc = json.loads(r.stdout)
        assert doc.pop("run_dir") == str(out)
        assert doc == json.loads((out / "summary.json").read_text())
        assert f"results in {out}" in r.stderr
    r = run_module("simulate", str(small), "--law", "all", "--out", str(tmp_path / "a"), "--json", cwd=tmp_path)
    doc = json.loads(r.stdout)
    assert sorted(doc["laws"]) == ["1", "2", "3"] and set(doc["laws"]["1"]) == {
        "x_end", "y_end", "theta_end", "vx_end", "vy_end", "omega_end"}


def test_quiet_and_verbose_set_what_goes_to_stderr(tmp_path):
    """Progress lines are log records (INFO): shown by default when stderr is not a terminal,
    gone with --quiet; --verbose names the logger. The result on stdout is the same."""
    from cli_helpers import write_small_scenario

    small = write_small_scenario(tmp_path)
    args = ["run", str(small), "--workers", "1", "--generations", "1", "--no-plots"]
    default = run_module(*args, "--out", str(tmp_path / "a"), cwd=tmp_path)
    quiet = run_module(*args, "--out", str(tmp_path / "b"), "--quiet", cwd=tmp_path)
    verbose = run_module(*args, "--out", str(tmp_path / "c"), "--verbose", cwd=tmp_path)
    assert default.returncode == quiet.returncode == verbose.returncode == 0
    assert "sctm-cosim: small: generation 1/1, best fitness" in default.stderr
    assert quiet.stderr == ""
    assert "sctm-cosim [sctm_cosim] small: generation 1/1" in verbose.stderr
    assert "[sctm_cosim.ga.loop] checkpoint of generation 1 written to" in verbose.stderr
    lines = [o.stdout.replace(str(tmp_path / d), "RUN").splitlines()[:3] for o, d in
             ((default, "a"), (quiet, "b"), (verbose, "c"))]
    assert lines[0] == lines[1] == lines[2]
    both = run_module(*args, "--out", str(tmp_path / "d"), "--quiet", "--verbose", cwd=tmp_path)
    assert both.returncode == 2 and "not allowed with argument" in both.stderr


def test_shell_completion_through_argcomplete(tmp_path):
    """What bash asks through `eval "$(register-python-argcomplete sctm-cosim)"`."""
    def complete(line: str) -> set[str]:
        out = tmp_path / "completions"
        env = {**os.environ, "PYTHONPATH": str(ROOT), "_ARGCOMPLETE": "1", "COMP_LINE": line,
               "COMP_POINT": str(len(line)), "_ARGCOMPLETE_STDOUT_FILENAME": str(out)}
        r = subprocess.run([sys.executable, "-m", "sctm_cosim.cli"], cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        return {w.strip() for w in out.read_text().split("\x0b") if w.strip()}

    assert complete("sctm-cosim ") >= {"run", "simulate", "check", "plot", "export-fmu", "profiles"}
    assert complete("sctm-cosim si") == {"simulate"}
    assert "--profile" in complete("sctm-cosim run x.toml --pro")
    assert complete("sctm-cosim run x.toml --profile ") >= {"sctm", "paper", "quick"}
