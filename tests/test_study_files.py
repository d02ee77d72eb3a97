"""Study files: axes, grids and random draws, and every bad file refused before a run starts with
a message naming the file, the part and the fix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cli_helpers import ROOT, run_cli
from sctm_cosim.study import StudyError, load_study

CASE1 = ROOT / "scenarios" / "case1.toml"


def _study(tmp_path: Path, body: str, head: str = 'seeds = [1]\n') -> Path:
    path = tmp_path / "s.toml"
    path.write_text(f'scenario = "{CASE1}"\n{head}{body}')
    return path


def test_product_of_a_log_grid_and_an_integer_grid(tmp_path: Path):
    study = load_study(_study(tmp_path, """
[[axis]]
field = "penalty.zeta"
grid = { low = 1e2, high = 1e6, n = 5, log = true }
[[axis]]
field = "weights.switch_sample"
grid = { low = 800, high = 2400, n = 3 }
""", head="seeds = [1, 2]\n"))
    zeta = [p.scenario.penalty.zeta for p in study.points]
    assert len(study.points) == 15 and len(study.runs) == 30
    assert sorted(set(zeta)) == pytest.approx([1e2, 1e3, 1e4, 1e5, 1e6], rel=1e-12)
    assert sorted({p.scenario.weights.switch_sample for p in study.points}) == [800, 1600, 2400]
    assert all(isinstance(p.scenario.weights.switch_sample, int) for p in study.points)
    assert study.name == "s" and study.profile == "sctm" and [p.label for p in study.points][:2] == ["p000", "p001"]


def test_zip_pairs_axes_and_vector_fields_take_components_or_whole_vectors(tmp_path: Path):
    study = load_study(_study(tmp_path, """
combine = "zip"
[[axis]]
field = "initial.q[0]"
values = [0.1, 0.2]
[[axis]]
field = "goal.q"
values = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.5]]
"""))
    assert [p.scenario.q0 for p in study.points] == [(0.1, 0.5, 1.0), (0.2, 0.5, 1.0)]
    assert study.points[1].scenario.goal_q == (0.1, 0.0, 0.5)


def test_random_samples_are_reproducible_and_inside_their_box(tmp_path: Path):
    body = """
[[axis]]
field = "initial.q"
random = { low = [-0.5, -0.5, -3.0], high = [0.5, 0.5, 3.0], n = 20, seed = 7 }
"""
    a, b = load_study(_study(tmp_path, body)), load_study(_study(tmp_path, body))
    qa = np.array([p.scenario.q0 for p in a.points])
    assert np.array_equal(qa, np.array([p.scenario.q0 for p in b.points]))
    assert qa.shape == (20, 3) and np.all(np.abs(qa[:, :2]) <= 0.5) and np.all(np.abs(qa[:, 2]) <= 3.0)
    other = load_study(_study(tmp_path, body.replace("seed = 7", "seed = 8")))
    assert not np.array_equal(qa, np.array([p.scenario.q0 for p in other.points]))


def test_start_poses_on_the_obstacle_are_left_out_when_asked(tmp_path: Path):
    body = """
skip_colliding_starts = true
[[axis]]
field = "initial.q"
values = [[0.25, 0.25, 0.0], [0.5, 0.5, 1.0], [0.13, 0.25, 0.0]]
"""
    study = load_study(_study(tmp_path, body))
    assert [p.scenario.q0 for p in study.points] == [(0.5, 0.5, 1.0)]
    assert len(study.skipped) == 2
    assert len(load_study(_study(tmp_path, body.replace("true", "false"))).points) == 3


BAD = [
    ("seeds = [1]\nbogus = 1\n", "bogus: unknown key"),
    ("seeds = []\n", "seeds.*non-empty"),
    ("seeds = [1, 1]\n", "repeats a seed"),
    ("seeds = [-1]\n", "seeds = -1 is invalid"),
    ('seeds = [1]\nprofile = "fast"\n', "profile: 'fast' is not a GA profile"),
    ('seeds = [1]\ngenerations = -2\n', "generations: -2"),
    ('seeds = [1]\n[[axis]]\nfield = "penalty.zetaa"\nvalues = [1.0]\n', "penalty.zetaa.*did you mean 'zeta'"),
    ('seeds = [1]\n[[axis]]\nfield = "penalty.zeta"\nvalues = []\n', r"axis\[0\].*no values"),
    ('seeds = [1]\n[[axis]]\nfield = "penalty.zeta"\nvalues = [1.0]\ngrid = { low = 1, high = 2, n = 2 }\n',
     "exactly one of values, grid, random"),
    ('seeds = [1]\n[[axis]]\nfield = "penalty.zeta"\nvalues = [1e3, -5.0]\n',
     r"point \(penalty.zeta = -5.0\).*penalty.zeta = -5.0"),
    ('seeds = [1]\n[[axis]]\nfield = "initial.q[5]"\nvalues = [0.0]\n', "index 5 is out of range"),
    ('seeds = [1]\n[[axis]]\nfield = "initial.q"\ngrid = { low = [0, 0], high = [1, 1], n = 2 }\n',
     "shaped like the field's base value"),
    ('seeds = [1]\n[[axis]]\nfield = "penalty.zeta"\nrandom = { low = 1, high = 2, n = 2 }\n', "its own seed"),
    ('seeds = [1]\n[[axis]]\nfield = "penalty.zeta"\ngrid = { low = 0, high = 2, n = 2, log = true }\n',
     "log = true needs low > 0"),
    ('seeds = [1]\n[[axis]]\nfield = "weights.switch_sample"\ngrid = { low = 1, high = 2, n = 5 }\n',
     "repeat after rounding"),
    ('seeds = [1]\ncombine = "zip"\n[[axis]]\nfield = "penalty.zeta"\nvalues = [1.0, 2.0]\n'
     '[[axis]]\nfield = "penalty.margin"\nvalues = [0.1]\n', "'zip' needs axes of one length"),
    ('seeds = [1]\n[[axis]]\nfield = "penalty..zeta"\nvalues = [1.0]\n', "is not a key or key"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_a_bad_study_file_is_refused_by_name(tmp_path: Path, text: str, message: str):
    path = tmp_path / "bad.toml"
    path.write_text(f'scenario = "{CASE1}"\n{text}')
    with pytest.raises(StudyError, match=message) as err:
        load_study(path)
    assert str(path) in str(err.value)


def test_a_missing_base_scenario_and_the_cli_exit_status(tmp_path: Path):
    path = tmp_path / "s.toml"
    path.write_text('scenario = "nowhere.toml"\nseeds = [1]\n')
    with pytest.raises(StudyError, match="scenario: the base scenario cannot be used.*file not found"):
        load_study(path)
    res = run_cli("study", str(path), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert res.returncode == 2 and "file not found" in res.stderr
    assert not (tmp_path / "out").exists()   # refused before any folder is made


@pytest.mark.parametrize("path", sorted((ROOT / "studies").glob("*.toml")), ids=lambda p: p.name)
def test_the_shipped_studies_load(path: Path):
    study = load_study(path)
    assert len(study.runs) >= 16 and study.description
    assert len({p.scenario.to_toml() for p in study.points}) == len(study.points)   # no two points alike
