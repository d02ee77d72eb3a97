"""A scenario checked by the FMU that will run it, before anything runs.

The ranges and rules of every value the FMU takes live once, in its variable table (the declared
min/max of modelDescription.xml) and its initialisation's checks. So a scenario is not compared
with a copy of them: PPRSCTM is initialised with the scenario's values, and a refusal is reported
under the scenario field that set the value.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Any

from .obstacles import polygon_of
from .scenario import Scenario, ScenarioError

MAX_OBSTACLES = 32
MAX_VERTICES = 128
"""PPRSCTM's obstacle slots and its shared pool of polygon vertices (SCTM_MAX_OBSTACLES and
SCTM_MAX_VERTICES of fmu_src/model/sctm.h): 32 obstacles, as many as 32 rectangles."""

_STATE = ("x", "y", "theta")
_NAMED = {
    **{n: f"robot.{n}" for n in ("m_x", "m_y", "m", "l_g", "I", "d_x", "d_y", "d_theta")},
    **{f"{c}0": f"initial.q[{i}]" for i, c in enumerate(_STATE)},
    **{f"v{c}0" if c != "theta" else "omega0": f"initial.qd[{i}]" for i, c in enumerate(_STATE)},
    **{f"{c}_d": f"goal.q[{i}]" for i, c in enumerate(_STATE)},
    **{f"v{c}_d" if c != "theta" else "omega_d": f"goal.qd[{i}]" for i, c in enumerate(_STATE)},
    **{n: f"controller.{n}" for n in ("f_max", "det_min", "dls_sigma", "smooth_limit")},
    **{n: f"penalty.{n}" for n in ("det_guard", "swing_guard", "twin_eps")},
    "step_size": "time.integrator_step", "sample_period": "time.sample_period",
    "n_obstacles": "obstacles", "arm_length": "links[2].length", "min_dwell": "genes.min_dwell",
}
_INDEXED = {
    "Kp": "controller.Kp[{i}]", "Kv": "controller.Kv[{i}]", "dls_lambda": "controller.dls_lambda[{i}]",
    "obstacle_x": "obstacles[{i}].x", "obstacle_y": "obstacles[{i}].y", "check_link": "links[{i}].checked",
    "obstacle_kind": "obstacles[{i}].shape", "obstacle_first": "obstacles[{i}] (its vertices)",
    "obstacle_count": "obstacles[{i}] (its vertices)",
    "ellipse_a": "links[{i}] (its ellipse's semi-axis a = length / 2 (1 + alpha) + penalty.margin)",
    "ellipse_b": "links[{i}] (its ellipse's semi-axis b = width / 2 (1 + beta) + penalty.margin)",
}


def obstacle_values(s: Scenario) -> dict[str, float | int | bool]:
    """PPRSCTM's obstacle parameters for the scenario's obstacles: a disc is the point of its centre
    (obstacle_kind 0), a rectangle or polygon (kind 1) the run of its vertices in the vertex pool;
    ValueError if there are more obstacles or vertices than the FMU has."""
    if len(s.obstacles) > MAX_OBSTACLES:
        raise ValueError(f"{s.source}: {len(s.obstacles)} obstacles; PPRSCTM.fmu takes at most {MAX_OBSTACLES}")
    v: dict[str, float | int | bool] = {}
    used = 0
    for i, o in enumerate(s.obstacles, start=1):
        vertices = polygon_of(o)
        v[f"obstacle_x[{i}]"], v[f"obstacle_y[{i}]"] = o.centre
        v[f"obstacle_kind[{i}]"] = 0 if vertices is None else 1
        if vertices is None:
            continue
        if used + len(vertices) > MAX_VERTICES:
            raise ValueError(f"{s.source}: the rectangles and polygons have {vertex_count(s)} vertices in all; "
                             f"PPRSCTM.fmu takes at most {MAX_VERTICES} (a rectangle has 4)")
        v[f"obstacle_first[{i}]"], v[f"obstacle_count[{i}]"] = used + 1, len(vertices)
        for k, (x, y) in enumerate(vertices, start=used + 1):
            v[f"vertex_x[{k}]"], v[f"vertex_y[{k}]"] = x, y
        used += len(vertices)
    return v


def vertex_count(s: Scenario) -> int:
    """The polygon vertices the scenario's obstacles take from PPRSCTM's pool."""
    return sum(len(polygon_of(o) or ()) for o in s.obstacles)


def scenario_field(variable: str) -> str | None:
    """The scenario field that sets PPRSCTM's ``variable`` (``Kp[1]`` -> ``controller.Kp[0]``)."""
    m = re.fullmatch(r"(\w+)\[(\d+)\]", variable)
    if m:
        pattern = _INDEXED.get(m.group(1))
        return pattern.format(i=int(m.group(2)) - 1) if pattern else None
    return _NAMED.get(variable)


def _vertex_field(scenario: Scenario, variable: str) -> str | None:
    """The scenario field of PPRSCTM's pool vertex ``variable`` (``vertex_y[6]``): a polygon's
    ``obstacles[i].vertices[k][1]``, or the rectangle ``obstacles[i]`` whose corner it is."""
    m = re.fullmatch(r"vertex_([xy])\[(\d+)\]", variable)
    if not m:
        return None
    left = int(m.group(2)) - 1
    for i, o in enumerate(scenario.obstacles):
        vertices = polygon_of(o)
        if vertices is None:
            continue
        if left < len(vertices):
            if o.shape == "polygon":
                return f"obstacles[{i}].vertices[{left}][{'xy'.index(m.group(1))}]"
            return f"obstacles[{i}] (a corner of the rectangle)"
        left -= len(vertices)
    return None


def _named_variable(message: str, values: dict[str, Any]) -> str | None:
    """The first of the FMU's variables that its refusal names."""
    tokens: list[str] = re.findall(r"[A-Za-z_]\w*(?:\[\d+\])?", message)   # no group: the matches
    for token in tokens:
        if token in values:
            return token
    return None


@lru_cache(maxsize=64)
def _refusal(fmu: str, items: tuple[tuple[str, Any], ...]) -> str | None:
    """PPRSCTM's reason for refusing these start values, or None if it initialises with them."""
    from .fmus import FMUError, FMUInstance

    with FMUInstance(fmu, instance_name="scenario_check") as inst:
        try:
            inst.start(dict(items), stop_time=None)
        except FMUError as exc:
            return re.sub(r"^\[\w+\] ", "", str(exc).split("returned status 3: ", 1)[-1])
    return None


def check_with_fmu(scenario: Scenario) -> None:
    """Raise ScenarioError, naming the field, if PPRSCTM refuses a value the scenario sets."""
    from .evaluation import fmu_start_values
    from .fmus import fmu_path

    try:
        values = fmu_start_values(scenario)
    except ValueError as exc:   # more obstacles than the FMU has
        raise ScenarioError(scenario.source, "obstacles", str(exc).split(": ", 1)[-1]) from None
    message = _refusal(str(fmu_path("PPRSCTM")), tuple(sorted(values.items())))
    if message is None:
        return
    variable = _named_variable(message, values)
    where = (scenario_field(variable) or _vertex_field(scenario, variable)) if variable else None
    if variable is not None and where is not None and " " not in where:
        where = f"{where} = {values[variable]!r}"
    raise ScenarioError(scenario.source, where or "", f"PPRSCTM.fmu refuses it: {message}")
