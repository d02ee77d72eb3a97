"""Studies: many GA runs over axes of scenario fields (start poses, obstacles, weights), each
run in its own run folder, on one machine or a Dask cluster (README, docs/STUDIES.md).

``load_study(path)`` checks a study file (``spec.py``, ``axes.py``); ``run_study(study, out)``
runs it (``run.py``) on a back-end (``executors.py``), one `run` per point and seed
(``point_run.py``), into a study folder (``folder.py``) with ``study.csv`` (``table.py``) and
figures (``plots.py``)."""

from .axes import Axis
from .run import StudyOutcome, run_study
from .spec import Point, Study, StudyError, load_study, parse_study

__all__ = ["Axis", "Point", "Study", "StudyError", "StudyOutcome", "load_study", "parse_study", "run_study"]
