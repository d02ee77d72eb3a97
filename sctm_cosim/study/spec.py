"""Study files (``studies/*.toml``): a base scenario, the GA profile and budget, seeds, fixed
overrides (``[set]``) and axes (``[[axis]]``, ``axes.py``).  The axes' product (or, with
``combine = "zip"``, their element-wise pairing) makes the points; each point and seed is one GA
run.  Every point's scenario is checked on load, so a bad value stops the study before any run
starts, with a ``StudyError`` naming the study file, the axis or point, and the fix."""

from __future__ import annotations

import itertools
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from ..ga.profiles import PROFILES
from ..scenario import Scenario, ScenarioError, load_scenario, parse_scenario, valid_seed
from .axes import Axis, AxisError, parse_axis

MAX_POINTS = 100_000
"""The most points (axes product times seeds) a study may have."""

KNOWN_KEYS = ("name", "description", "scenario", "profile", "generations", "seeds", "combine", "set", "axis",
              "skip_colliding_starts")


class StudyError(ValueError):
    """A study file that cannot be used; the message names the file, the part and the fix."""


@dataclass(frozen=True)
class Point:
    """One point of the study: its number, its axis values and the scenario they make."""

    index: int
    values: tuple[tuple[str, Any], ...]
    scenario: Scenario

    @property
    def label(self) -> str:
        """``p007``: the point's name in folder names and tables."""
        return f"p{self.index:03d}"

    def describe(self) -> str:
        return ", ".join(f"{f} = {v!r}" for f, v in self.values) or "the base scenario"


@dataclass(frozen=True)
class Study:
    """A checked study file."""

    source: str
    name: str
    description: str
    scenario_path: Path
    base: Scenario
    profile: str
    generations: int | None
    seeds: tuple[int, ...]
    combine: str
    fixed: dict[str, Any]
    axes: tuple[Axis, ...]
    points: tuple[Point, ...]
    skipped: tuple[tuple[tuple[str, Any], ...], ...]   # start poses left out (skip_colliding_starts)
    text: str   # the file as read: copied into the study folder, compared on --resume

    @property
    def runs(self) -> list[tuple[Point, int]]:
        """Every (point, seed) pair, in the order of the study's table."""
        return [(p, s) for p in self.points for s in self.seeds]


def _merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``overrides``' tables merged in key by key (arrays and values replace)."""
    out = dict(base)
    for key, value in overrides.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _seeds(raw: Any, fail: Any) -> tuple[int, ...]:
    if not isinstance(raw, list) or not raw:
        raise fail("seeds", f"seeds = {raw!r} must be a non-empty array of seeds, e.g. seeds = [1, 2]")
    try:
        seeds = tuple(valid_seed(s, "seeds") for s in raw)
    except ValueError as exc:
        raise fail("seeds", str(exc)) from None
    if len(set(seeds)) != len(seeds):
        raise fail("seeds", f"seeds = {list(seeds)} repeats a seed: each seed is one run of every point")
    return seeds


def _header(data: dict[str, Any], path: Path, fail: Any) -> dict[str, Any]:
    """The scalar settings of the study file, checked."""
    for key in data:
        if key not in KNOWN_KEYS:
            raise fail(key, f"unknown key (expected one of: {', '.join(KNOWN_KEYS)})")
    if not isinstance(data.get("scenario"), str):
        raise fail("scenario", "missing or not a string: the base scenario file, relative to the study file")
    profile = data.get("profile", "sctm")
    if profile not in PROFILES:
        raise fail("profile", f"{profile!r} is not a GA profile: choose one of {', '.join(PROFILES)}")
    gens = data.get("generations")
    if gens is not None and (isinstance(gens, bool) or not isinstance(gens, int) or gens < 0):
        raise fail("generations", f"{gens!r} must be a whole number >= 0 (or left out: the profile's)")
    combine = data.get("combine", "product")
    if combine not in ("product", "zip"):
        raise fail("combine", f"{combine!r} must be 'product' (every combination) or 'zip' (the axes side by side)")
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        raise fail("set", "must be a table of scenario fields set at every point, e.g. [set] ga.population = 50")
    skip = data.get("skip_colliding_starts", False)
    if not isinstance(skip, bool):
        raise fail("skip_colliding_starts", f"{skip!r} must be true or false")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise fail("name", f"{name!r} must be a non-empty string")
    return {"profile": profile, "generations": gens, "combine": combine, "fixed": fixed, "skip": skip,
            "name": name, "description": str(data.get("description", ""))}


def _combinations(axes: tuple[Axis, ...], combine: str, fail: Any) -> list[tuple[tuple[str, Any], ...]]:
    if combine == "zip":
        sizes = {len(a.values) for a in axes}
        if len(sizes) > 1:
            raise fail("combine", "'zip' needs axes of one length, got " +
                       ", ".join(f"{a.field}: {len(a.values)}" for a in axes))
        combos: Iterable[tuple[Any, ...]] = zip(*(a.values for a in axes))
    else:
        combos = itertools.product(*(a.values for a in axes))
    return [tuple((a.field, v) for a, v in zip(axes, combo)) for combo in combos]


def _start_collides(scenario: Scenario) -> bool:
    """Whether a checked link (those the penalty and the collision verdict judge) overlaps an
    obstacle at the start pose, by the exact check."""
    from ..geometry import clearance

    return not clearance([0.0], [[*scenario.q0, *scenario.qd0]], scenario).collision_free


def parse_study(data: dict[str, Any], path: Path, text: str = "") -> Study:
    """A study from its TOML dictionary; ``path`` locates the base scenario."""
    source = str(path)

    def fail(where: str, message: str) -> StudyError:
        return StudyError(f"{source}: {where}: {message}")

    head = _header(data, path, fail)
    scenario_path = (path.parent / data["scenario"]).resolve()
    try:
        base = load_scenario(scenario_path)
    except ScenarioError as exc:
        raise fail("scenario", f"the base scenario cannot be used: {exc}") from None
    base_data = _merge(base.to_dict(), head["fixed"])
    raw_axes = data.get("axis", [])
    if not isinstance(raw_axes, list):
        raise fail("axis", "must be an array of tables: write each axis as [[axis]]")
    axes = []
    for i, table in enumerate(raw_axes):
        try:
            axes.append(parse_axis(table, base_data))
        except AxisError as exc:
            raise fail(f"axis[{i}]", str(exc)) from None
    seeds = _seeds(data.get("seeds"), fail)
    combos = _combinations(tuple(axes), head["combine"], fail)
    if len(combos) * len(seeds) > MAX_POINTS:
        raise fail("axis", f"{len(combos)} points x {len(seeds)} seeds is more than {MAX_POINTS} runs")
    points, skipped = _points(combos, base_data, source, head, fail)
    return Study(source, head["name"], head["description"], scenario_path, base, head["profile"],
                 head["generations"], seeds, head["combine"], head["fixed"], tuple(axes), tuple(points),
                 tuple(skipped), text)


def _points(combos: list[tuple[tuple[str, Any], ...]], base_data: dict[str, Any], source: str,
            head: dict[str, Any], fail: Any) -> tuple[list[Point], list[tuple[tuple[str, Any], ...]]]:
    """Each combination's scenario, checked; those whose start collides left out when asked."""
    from .fields import FieldError, with_field

    points: list[Point] = []
    skipped = []
    for combo in combos:
        data = dict(base_data)
        label = ", ".join(f"{f} = {v!r}" for f, v in combo)
        try:
            for field, value in combo:
                data = with_field(data, field, value)
            data["name"] = f"{head['name']}-p{len(points):03d}"
            scenario = parse_scenario(data, f"{source} point ({label})")
        except (FieldError, ScenarioError) as exc:
            raise fail(f"point ({label})", str(exc)) from None
        if head["skip"] and _start_collides(scenario):
            skipped.append(combo)
            continue
        points.append(Point(len(points), combo, scenario))
    if not points:
        raise fail("axis", "every point's start pose touches an obstacle (skip_colliding_starts = true): "
                           "no point is left to run")
    return points, skipped


def load_study(path: str | Path) -> Study:
    """Read and check a study file; StudyError on any problem, before anything runs."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise StudyError(f"{path}: file not found (expected a study .toml file)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: cannot read the study file: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from None
    return parse_study(data, path, text)
