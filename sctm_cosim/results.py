"""The run folder: where one SCTM run's results are written, and how they are read back.

A run folder holds (``RESULT_FILES``)::

    scenario.toml       the resolved scenario (Scenario.to_toml()), loadable again
    best_sequence.csv   gene, t_start, t_end, law: one row per gene (gene = 0-based index)
    trajectory.csv      t, x, y, theta, vx, vy, omega, fx, fy, law, saturated, sample
    logbook.csv         one row per GA generation (header = the rows' keys); empty without a GA
    summary.json        fitness, final errors, clearance, convergence, timing, versions (see write_run)

and, once plotted, the figures of ``sctm_cosim.plotting`` (``FIGURE_FILES``), ``report.html``
(``sctm_cosim.report``); once checked, ``convergence.json`` (``CONVERGENCE_FILE``: the report of
``sctm_cosim.convergence``). Summary format 2 adds ``convergence`` (the report's ``to_json()``,
or null when not computed); format 1 folders have no such key and read back the same way.

Completeness rule: every file is written atomically (temp file in the same folder,
fsync, ``os.replace``) and ``summary.json`` is written LAST.  A folder that contains
``summary.json`` is therefore complete; one without it is a run that did not finish
(or is still being written).  ``write_run`` removes a stale ``summary.json`` before
it writes anything else, so replacing a run's results (``--force``) never leaves a
folder that looks complete while it is half old, half new.

Floats are written with 17 significant digits, so they read back bit for bit.
Non-finite floats in ``summary.json`` are written as ``null`` (never ``NaN``/``Infinity``
tokens, which are not JSON): for example ``min_clearance`` is null with no obstacles.
"""

from __future__ import annotations

import csv
import datetime as _dt
import importlib.metadata
import io
import json
import math
import os
import platform
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

import numpy as np

import tomllib

from .atomic import atomic_write_chunks, atomic_write_text, fsync_dir
from .evaluation import STATE_NAMES, Evaluation, Genes, Trajectory
from .scenario import Scenario, ScenarioError, parse_scenario

SCENARIO_FILE = "scenario.toml"
SUMMARY_FILE = "summary.json"
SEQUENCE_FILE = "best_sequence.csv"
TRAJECTORY_FILE = "trajectory.csv"
LOGBOOK_FILE = "logbook.csv"
CONVERGENCE_FILE = "convergence.json"
RESULT_FILES = (SCENARIO_FILE, SEQUENCE_FILE, TRAJECTORY_FILE, LOGBOOK_FILE, SUMMARY_FILE)
"""The files write_run writes, summary.json last."""
FIGURE_FILES = ("states.png", "velocities.png", "xy.png", "fitness.png", "laws.png", "strobe.png")
"""The figures plotting.plot_run draws into a run folder."""
REPORT_FILE, ANIMATION_FILE = "report.html", "animation.gif"   # report.py's one-file view; animate's default
KNOWN_FILES = RESULT_FILES + FIGURE_FILES + (CONVERGENCE_FILE, REPORT_FILE, ANIMATION_FILE, "front.csv", "front.png")
"""Everything that --force may replace in an existing folder; nothing else is touched."""

TRAJECTORY_COLUMNS = ("t", *STATE_NAMES, "fx", "fy", "law", "saturated", "sample")
SEQUENCE_COLUMNS = ("gene", "t_start", "t_end", "law")
SUMMARY_FORMAT = 2
"""2: summary.json has ``convergence`` (1: without it)."""


class RunDirError(ValueError):
    """A run folder that cannot be created or read; the message says why and what to do."""


class RunDirExistsError(RunDirError, FileExistsError):
    """An explicit output path that already exists (without --force, or as a file)."""


# --------------------------------------------------------------------------- folders


def timestamp() -> str:
    """Local time as YYYYmmdd-HHMMSS (a function so tests can pin it)."""
    return _dt.datetime.now().strftime("%Y%m%d-%H%M%S")


def _safe_name(name: str) -> str:
    """A scenario name usable as part of a folder name."""
    cleaned = re.sub(r"[^A-Za-z0-9._+-]+", "_", name).strip("._")
    return cleaned or "run"


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def new_run_dir(base: Path, scenario_name: str, force: bool = False, name: str | None = None,
                inputs: Sequence[Path] = ()) -> Path:
    """Create and return the folder for a new run.

    Without ``name``: ``base/<scenario>-<YYYYmmdd-HHMMSS>``, or with ``-2``, ``-3``, ... appended
    when that already exists (each candidate is created with ``mkdir(exist_ok=False)``, so two
    runs started in the same second never share a folder and nothing is overwritten).

    With ``name``: the folder ``base / name`` (an absolute ``name`` is used as is).  If it exists
    it is refused with RunDirExistsError unless ``force``; with ``force`` its known result
    files (``KNOWN_FILES``) are removed so they can be replaced, and nothing else is deleted;
    if one of them is one of the command's ``inputs`` (the scenario file, a sequence file), the
    folder is refused instead (RunDirError), before anything is removed.
    """
    base = Path(base)
    if name is not None:
        folder = base / name
        if folder.exists() or folder.is_symlink():
            if not folder.is_dir():
                raise RunDirExistsError(f"{folder} exists and is not a folder; choose another --out")
            if not force:
                raise RunDirExistsError(
                    f"run folder {folder} already exists; pass --force to replace its results "
                    "or choose another --out"
                )
            for known in KNOWN_FILES:
                hit = next((p for p in inputs if _same_file(Path(p), folder / known)), None)
                if hit is not None:
                    raise RunDirError(f"--force would delete {hit}, an input of this command (it is the "
                                      f"run folder's {known}): copy it out of {folder} or choose another --out")
            # summary.json first: from here on the folder reads as incomplete
            for known in (SUMMARY_FILE, *(f for f in KNOWN_FILES if f != SUMMARY_FILE)):
                target = folder / known
                if target.is_file() or target.is_symlink():
                    target.unlink()
            return folder
        try:
            folder.mkdir(parents=True, exist_ok=False)
        except FileExistsError:  # created by someone else since the check
            if not force:
                raise RunDirExistsError(
                    f"run folder {folder} already exists; pass --force to replace its results "
                    "or choose another --out"
                ) from None
        return folder

    base.mkdir(parents=True, exist_ok=True)
    stem = f"{_safe_name(scenario_name)}-{timestamp()}"
    for n in range(1, 10_000):
        folder = base / (stem if n == 1 else f"{stem}-{n}")
        try:
            folder.mkdir(exist_ok=False)
        except FileExistsError:
            continue
        return folder
    raise RunDirError(f"could not find a free run folder name for {base / stem}")


# --------------------------------------------------------------------------- helpers


def _num(value: float | np.floating[Any]) -> str:
    """A float as text that reads back exactly (17 significant digits; nan/inf as such)."""
    return format(float(value), ".17g")


def csv_text(header: Sequence[str] | None, rows: Iterable[Sequence[Any]]) -> str:
    """CSV text of ``rows`` under ``header`` (None: rows only, a continuation)."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows if header is None else [header, *rows])
    return buffer.getvalue()


def json_safe(value: Any) -> Any:
    """``value`` with numpy scalars/arrays, tuples and Paths made plain, non-finite floats -> None."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return number if math.isfinite(number) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    if hasattr(value, "__dataclass_fields__"):
        import dataclasses

        return json_safe(dataclasses.asdict(value))
    return str(value)


def _version(dist: str, module: str | None = None) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        pass
    if module is not None:
        try:
            mod = __import__(module)
            return str(getattr(mod, "__version__", "unknown"))
        except ImportError:
            return "not installed"
    return "dev"


def package_versions() -> dict[str, str]:
    """Versions of sctm_cosim ("dev" when not installed), fmpy, numpy, deap and python."""
    return {
        "sctm_cosim": _version("sctm-cosim"),
        "fmpy": _version("fmpy", "fmpy"),
        "numpy": _version("numpy", "numpy"),
        "deap": _version("deap", "deap"),
        "python": platform.python_version(),
    }


def _clearance_dict(clearance: Any) -> dict[str, Any] | None:
    if clearance is None:
        return None
    per_link = {
        name: {"min_clearance": lc.min_clearance, "time": lc.time, "obstacle": lc.obstacle}
        for name, lc in clearance.per_link.items()
    }
    return {
        "min_clearance": clearance.min_clearance,
        "collision_free": bool(clearance.collision_free),
        "time": clearance.time,
        "link": clearance.link,
        "obstacle": clearance.obstacle,
        "per_link": per_link,
    }


# --------------------------------------------------------------------------- writing


def sequence_text(genes: Genes, duration: float) -> str:
    """A schedule as best_sequence.csv holds it (SEQUENCE_COLUMNS), genes of ``duration`` s."""
    rows = ((i, _num(i * duration), _num((i + 1) * duration), int(k)) for i, k in enumerate(np.ravel(genes)))
    return csv_text(SEQUENCE_COLUMNS, rows)


def write_run(run_dir: str | Path, scenario: Scenario, genes: Genes, evaluation: Evaluation,
              trajectory: Trajectory, logbook_rows: list[dict[str, Any]] | None, summary_extra: dict[str, Any],
              clearance: Any, convergence: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write a run's result files into ``run_dir`` and return the summary that was written.

    ``clearance`` is a ``geometry.Clearance`` (or None if not computed).  ``summary_extra`` is
    merged into the summary last (its keys win); these keys are used when present:
    ``wall_time_s`` (float), ``evaluations`` (int; then ``evaluations_per_second`` is derived
    unless given) and ``seed`` (default: the scenario's ga.seed).  ``convergence`` is the
    convergence report (``ConvergenceReport.to_json()``) of this scenario and sequence, or None.
    A stale ``convergence.json`` (from ``sctm-cosim check`` of earlier results) is removed.

    summary.json keys: format, scenario, description, fitness {total, tracking, penalty}, collisions,
    penalty_depth (``Evaluation.depth``), fragile_samples, twin_deviation (the robustness measures of
    the scenario's ``[penalty]`` guards; twin_deviation null without a twin), error, switches, genes,
    final_state {x..omega}, goal, final_position_error {x, y, theta} = |q - q_d|, final_velocity
    {vx, vy, omega} = |q'|, clearance {min_clearance, collision_free, time, link, obstacle, per_link},
    min_clearance, collision_free, convergence, wall_time_s, evaluations, evaluations_per_second,
    seed, versions, files, created (``run`` adds resumed: null, or after a resume the resumed part's
    from_generation, evaluations, wall_time_s, evaluations_per_second; the whole run's at the top).
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunDirError(f"run folder {run_dir} does not exist (create it with new_run_dir)")
    for stale in (run_dir / SUMMARY_FILE, run_dir / CONVERGENCE_FILE):   # summary.json first
        if stale.exists():
            stale.unlink()
            fsync_dir(run_dir)

    g = np.asarray(genes).astype(np.int64).reshape(-1)
    if g.shape[0] != scenario.gene_count:
        raise ValueError(f"{g.shape[0]} genes given but scenario {scenario.name} has {scenario.gene_count}")
    atomic_write_text(run_dir / SCENARIO_FILE, scenario.to_toml())
    atomic_write_text(run_dir / SEQUENCE_FILE, sequence_text(g, scenario.gene_duration))
    atomic_write_chunks(run_dir / TRAJECTORY_FILE, _trajectory_csv(trajectory))
    atomic_write_text(run_dir / LOGBOOK_FILE, _logbook_csv(list(logbook_rows or [])))
    safe: dict[str, Any] = json_safe(_summary(scenario, int(g.shape[0]), evaluation, trajectory, clearance,
                                              convergence, summary_extra))
    atomic_write_text(run_dir / SUMMARY_FILE,
                      json.dumps(safe, indent=2, allow_nan=False, ensure_ascii=False) + "\n")
    return safe


def write_convergence(run_dir: str | Path, report: dict[str, Any], name: str = CONVERGENCE_FILE) -> Path:
    """Write ``report`` (a convergence report as plain JSON) as the folder's convergence.json, atomically.

    summary.json is not touched, so the folder stays complete (and summary.json stays the file the
    run wrote last); convergence.json is one of KNOWN_FILES, so --force and write_run remove it.
    """
    path = Path(run_dir) / name
    atomic_write_text(path, json.dumps(json_safe(report), indent=2, allow_nan=False, ensure_ascii=False) + "\n")
    return path


def _trajectory_csv(tr: Trajectory, rows_per_chunk: int = 10_000) -> Iterator[bytes]:
    """trajectory.csv in pieces of ``rows_per_chunk`` rows (a long run's file is streamed)."""
    for start in range(0, len(tr.time), rows_per_chunk):
        part = slice(start, start + rows_per_chunk)
        rows = (
            (_num(t), *(_num(v) for v in state), _num(force[0]), _num(force[1]),
             int(law), int(bool(sat)), int(bool(smp)))
            for t, state, force, law, sat, smp in zip(tr.time[part], tr.states[part], tr.forces[part],
                                                       tr.law[part], tr.saturated[part], tr.sample[part])
        )
        yield csv_text(TRAJECTORY_COLUMNS if start == 0 else None, rows).encode("utf-8")


def _logbook_csv(rows: list[dict[str, Any]]) -> str:
    """The logbook's rows under the union of their keys, in order of appearance ("" if none)."""
    if not rows:
        return ""
    header: list[str] = []
    for row in rows:
        for key in row:
            if key not in header:
                header.append(str(key))
    return csv_text(header, ([_cell(row.get(key, "")) for key in header] for row in rows))


def _summary(scenario: Scenario, gene_count: int, evaluation: Evaluation, tr: Trajectory, clearance: Any,
             convergence: dict[str, Any] | None, summary_extra: dict[str, Any]) -> dict[str, Any]:
    """summary.json's content (``write_run`` lists the keys); ``summary_extra``'s keys win."""
    final = tuple(float(v) for v in evaluation.final_state)
    if len(final) != 6 or not all(math.isfinite(v) for v in final):
        final = tuple(float(v) for v in tr.states[-1]) if len(tr.time) else (math.nan,) * 6
    goal = (*scenario.goal_q, *scenario.goal_qd)
    summary: dict[str, Any] = {
        "format": SUMMARY_FORMAT,
        "scenario": scenario.name,
        "description": scenario.description,
        "fitness": {"total": evaluation.total, "tracking": evaluation.tracking,
                    "penalty": evaluation.penalty},
        "collisions": evaluation.collisions, "penalty_depth": evaluation.depth,
        "fragile_samples": evaluation.fragile,
        "twin_deviation": evaluation.sensitivity,
        "error": evaluation.error,
        "switches": evaluation.switches,
        "effort_sum": evaluation.effort, "energy_sum": evaluation.energy, "saturated_time": evaluation.saturated_time,
        "genes": gene_count,
        "final_state": dict(zip(STATE_NAMES, final)),
        "goal": dict(zip(STATE_NAMES, goal)),
        "final_position_error": {n: abs(final[i] - goal[i]) for i, n in enumerate(STATE_NAMES[:3])},
        "final_velocity": {n: abs(final[i]) for i, n in enumerate(STATE_NAMES[3:], start=3)},
        "clearance": _clearance_dict(clearance),
        "min_clearance": None if clearance is None else clearance.min_clearance,
        "collision_free": None if clearance is None else bool(clearance.collision_free),
        "convergence": convergence,
        "wall_time_s": None,
        "evaluations": None,
        "evaluations_per_second": None,
        "seed": scenario.ga.seed,
        "versions": package_versions(),
        "files": list(RESULT_FILES),
        "created": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
    }
    extra = dict(summary_extra or {})
    summary.update(extra)
    if "evaluations_per_second" not in extra:
        wall, evals = summary.get("wall_time_s"), summary.get("evaluations")
        if isinstance(wall, (int, float)) and isinstance(evals, (int, float)) and wall > 0:
            summary["evaluations_per_second"] = evals / wall
    return summary


def _cell(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (float, np.floating)):
        return _num(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class RunData:
    """Everything read back from a complete run folder."""

    run_dir: Path
    scenario: Scenario
    genes: np.ndarray           # (gene_count,) int64 laws
    trajectory: Trajectory
    logbook: list[dict[str, Any]]   # numbers parsed back to int/float where they look like numbers
    summary: dict[str, Any]


def _parse_cell(text: str) -> Any:
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        pass
    if text in ("True", "False"):
        return text == "True"
    return text


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        return [], []
    return rows[0], rows[1:]


def _read_trajectory(path: Path) -> Trajectory:
    """trajectory.csv as written by write_run; RunDirError names a bad header, row or value."""
    with path.open(newline="", encoding="utf-8") as handle:
        header = next(csv.reader([handle.readline()]), [])
        if tuple(header) != TRAJECTORY_COLUMNS:
            raise RunDirError(f"{path}: expected columns {', '.join(TRAJECTORY_COLUMNS)}, "
                              f"got {', '.join(header) or 'none'}")
        try:   # numpy's parser: a long run's rows never become Python objects
            data = np.loadtxt(handle, delimiter=",", dtype=float, ndmin=2).reshape(-1, len(header))
        except ValueError as exc:
            raise RunDirError(f"{path}: bad row ({exc})") from None
    bad = np.argwhere(~np.isfinite(data))
    if len(bad):   # the FMU never outputs NaN or inf: the file was edited or damaged
        row, col = bad[0]
        raise RunDirError(f"{path}: row {row + 1} has {data[row, col]} in column "
                          f"{header[col]} ({len(bad)} non-finite value(s) in {len(set(bad[:, 0]))} row(s)): the "
                          "file is damaged; `sctm-cosim simulate` its best_sequence.csv again for a new one")
    return Trajectory(
        time=data[:, 0].copy(),
        states=data[:, 1:7].copy(),
        forces=data[:, 7:9].copy(),
        law=data[:, 9].astype(np.int64),
        saturated=data[:, 10] != 0,
        sample=data[:, 11] != 0,
    )


def read_run(run_dir: str | Path) -> RunData:
    """Read a run folder written by write_run; RunDirError says what is missing or broken."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise RunDirError(f"{run_dir}: no such run folder")
    if not run_dir.is_dir():
        raise RunDirError(f"{run_dir}: not a folder (expected a run folder with {SUMMARY_FILE})")
    summary_path = run_dir / SUMMARY_FILE
    if not summary_path.is_file():
        raise RunDirError(
            f"{run_dir}: no {SUMMARY_FILE}: the run did not finish (or is still running); "
            "its results are incomplete. Rerun it, or pass a complete run folder"
        )
    missing = [name for name in RESULT_FILES if not (run_dir / name).is_file()]
    if missing:
        raise RunDirError(f"{run_dir}: incomplete run folder, missing {', '.join(missing)}")
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunDirError(f"{summary_path}: not valid JSON ({exc})") from None

    scenario_path = run_dir / SCENARIO_FILE
    try:
        scenario = parse_scenario(tomllib.loads(scenario_path.read_text(encoding="utf-8")),
                                  str(scenario_path))
    except tomllib.TOMLDecodeError as exc:
        raise RunDirError(f"{scenario_path}: TOML syntax error: {exc}") from None
    except ScenarioError as exc:
        raise RunDirError(f"{scenario_path}: not a valid scenario: {exc}") from None

    header, rows = _read_csv(run_dir / SEQUENCE_FILE)
    if tuple(header) != SEQUENCE_COLUMNS:
        raise RunDirError(f"{run_dir / SEQUENCE_FILE}: expected columns {', '.join(SEQUENCE_COLUMNS)}, "
                          f"got {', '.join(header) or 'none'}")
    try:
        pairs = sorted((int(r[0]), int(r[3])) for r in rows)
    except (ValueError, IndexError) as exc:
        raise RunDirError(f"{run_dir / SEQUENCE_FILE}: bad row ({exc})") from None
    genes = np.array([law for _, law in pairs], dtype=np.int64)
    if [i for i, _ in pairs] != list(range(len(pairs))) or len(genes) != scenario.gene_count:
        raise RunDirError(f"{run_dir / SEQUENCE_FILE}: expected genes 0..{scenario.gene_count - 1}, "
                          f"got {len(pairs)} rows")

    trajectory = _read_trajectory(run_dir / TRAJECTORY_FILE)

    header, rows = _read_csv(run_dir / LOGBOOK_FILE)
    logbook = [dict(zip(header, (_parse_cell(v) for v in r))) for r in rows]

    return RunData(run_dir=run_dir, scenario=scenario, genes=genes, trajectory=trajectory,
                   logbook=logbook, summary=summary)
