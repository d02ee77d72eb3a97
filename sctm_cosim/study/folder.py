"""A study folder: ``study.toml`` (the file as given), ``points/pNNN.toml`` (each point's
scenario), ``runs/pNNN-sS/`` (each run's folder, the format of `run`), ``study.csv``, the
figures, and ``study.json``, written last, which marks the study complete.  ``--resume`` takes a
folder only if its points, profile, budget and seeds are the study's."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..atomic import atomic_write_text
from .spec import Study, StudyError

STUDY_COPY, SETTINGS_FILE, STUDY_SUMMARY = "study.toml", "settings.json", "study.json"


def settings_of(study: Study) -> dict[str, Any]:
    """What a resumed study must share with the folder, besides the points' scenarios."""
    from ..results import json_safe

    return {"name": study.name, "profile": study.profile, "generations": study.generations,
            "seeds": list(study.seeds), "points": len(study.points),
            "axes": [{"field": a.field, "kind": a.kind, "values": json_safe(list(a.values))} for a in study.axes]}


def point_file(folder: Path, label: str) -> Path:
    return folder / "points" / f"{label}.toml"


def run_folder(folder: Path, label: str, seed: int) -> Path:
    return folder / "runs" / f"{label}-s{seed}"


def _check_resumable(study: Study, folder: Path) -> None:
    """StudyError unless ``folder`` holds this study (same settings and point scenarios)."""
    try:
        stored = json.loads((folder / SETTINGS_FILE).read_text())
    except (OSError, ValueError):
        raise StudyError(f"{folder} is not a study folder (no readable {SETTINGS_FILE}): "
                         "give the --out of the interrupted study, or leave out --resume") from None
    if stored != settings_of(study):
        changed = [k for k in settings_of(study) if stored.get(k) != settings_of(study)[k]]
        raise StudyError(f"{folder} holds another study: {', '.join(changed)} differ from {study.source}; "
                         "resume with the study file it was started with, or choose another --out")
    for p in study.points:
        path = point_file(folder, p.label)
        if not path.is_file() or path.read_text() != p.scenario.to_toml():
            raise StudyError(f"{folder}: point {p.label} ({p.describe()}) is not the one in {path}: the "
                             f"study file or its base scenario changed since; choose another --out")


def prepare(study: Study, folder: Path, resume: bool) -> None:
    """Make (or, with ``resume``, check) the study folder; nothing in it is overwritten."""
    if resume:
        if not folder.is_dir():
            raise StudyError(f"--resume: {folder} does not exist; start the study without --resume")
        _check_resumable(study, folder)
        (folder / STUDY_SUMMARY).unlink(missing_ok=True)   # incomplete again until the end
        return
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise StudyError(f"{folder} already exists and is not empty: resume it with --resume, or choose "
                         "another --out (a study never overwrites results)")
    (folder / "points").mkdir(parents=True, exist_ok=True)
    (folder / "runs").mkdir(exist_ok=True)
    atomic_write_text(folder / STUDY_COPY, study.text or "")
    for p in study.points:
        atomic_write_text(point_file(folder, p.label), p.scenario.to_toml())
    atomic_write_text(folder / SETTINGS_FILE, json.dumps(settings_of(study), indent=1) + "\n")
