"""The checks of a scenario file: walks its tables section by section, refusing any unknown,
missing, mistyped or out-of-range field with a ``ScenarioError`` that names the file, the dotted
field and what would be accepted.  The values the FMU takes are then checked by the FMU itself
(``scenario_fmu``), so its ranges are not repeated here."""

from __future__ import annotations

import difflib
import math
from typing import Any, Callable

from .obstacles import SHAPES, AnyObstacle, Obstacle, PolygonObstacle, RectangleObstacle, convexity_problem
from .scenario import (LINK_NAMES, MAX_SEED, Controller, GASettings, Link, Penalty, Robot, Scenario, ScenarioError,
                       Timing, Vec3, Weights)


def _fmt(value: Any) -> str:
    """A short TOML-like rendering of a value for error messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, dict):
        return "{...}" if value else "{}"
    if isinstance(value, list):
        text = "[" + ", ".join(_fmt(v) for v in value) + "]"
        return text if len(text) <= 60 else text[:57] + "...]"
    return repr(value)


_TYPE_NAMES = ((bool, "a boolean"), (int, "an integer"), (float, "a float"), (str, "a string"),
               (list, "an array"), (dict, "a table"))   # bool first: it is an int too


def _type_name(value: Any) -> str:
    """TOML-ish name of a value's type, for error messages."""
    return next((name for kind, name in _TYPE_NAMES if isinstance(value, kind)), type(value).__name__)


Check = Callable[[float], bool]


MAX_GENES = 1_000_000
"""The most genes a chromosome may have (the shipped scenarios have 1000)."""
MIN_GENE_DURATION = 1e-6
"""The shortest gene [s]: the FMU takes at least this as a sample period; a shorter switch interval
is below what its time tolerance (1e-9 s) separates reliably."""

MAX_STEPS = 10_000_000
"""The most RK4 steps a candidate may take, t_end / integrator_step (the paper's: 3,200): a GA
evaluates tens of thousands of candidates, and `simulate` keeps every sample of one."""

MAX_SAMPLES = 1_000_000
"""The most sample instants t_end / sample_period (the paper's: 3,200): `simulate` writes a
trajectory row at each (about 170 bytes a row)."""

MAX_WEIGHT = 1e12
"""The largest weight of eq. (30)-(32) and zeta (the paper's largest is 1e4): eq. (30) sums
w e^2 over up to a million samples, and a larger weight turns moderate errors into inf."""

GUARDS = (
    ("det_guard", "the |det(Mc)| below which a law's use is fragile, 0 = off"),
    ("swing_guard", "the force swing in N within a sample period that makes a law's use fragile, 0 = off"),
    ("twin_eps", "the start offset of the twin that measures sensitivity, 0 = no twin"),
)
"""The optional robustness fields of [penalty] (docs/FIDELITY.md): name, meaning.  Their ranges are
PPRSCTM's own (``scenario_fmu``)."""


_OBSTACLE_KEYS = {
    "disc": ("shape", "x", "y", "r"),
    "rectangle": ("shape", "x", "y", "width", "height", "angle"),
    "polygon": ("shape", "vertices"),
}
"""The keys of an [[obstacles]] table for each shape."""


class ScenarioParser:
    """Walks the dictionary section by section; every check knows its dotted path."""

    def __init__(self, source: str):
        self.source = source

    # -- error helpers
    def fail(self, path: str, message: str) -> ScenarioError:
        return ScenarioError(self.source, path, message)

    def fail_value(self, path: str, value: Any, message: str) -> ScenarioError:
        return ScenarioError(self.source, f"{path} = {_fmt(value)}", message)

    # -- structure
    def table(self, parent: dict[str, Any], key: str, path: str, known: tuple[str, ...]) -> dict[str, Any]:
        if key not in parent:
            raise self.fail(path, f"missing table (expected [{path}] with keys {', '.join(known)})")
        value = parent[key]
        if not isinstance(value, dict):
            raise self.fail_value(path, value, f"must be a table, got {_type_name(value)}")
        self.no_unknown(value, path, known)
        return value

    def no_unknown(self, table: dict[str, Any], path: str, known: tuple[str, ...]) -> None:
        for key in table:
            if key not in known:
                where = f"{path}.{key}" if path else key
                lowered = {k.lower(): k for k in known}
                close = difflib.get_close_matches(str(key).lower(), list(lowered), n=1, cutoff=0.5)
                hint = (f"did you mean '{lowered[close[0]]}'?" if close
                        else f"expected one of: {', '.join(known)}")
                raise self.fail(where, f"unknown key ({hint})")

    def get(self, table: dict[str, Any], key: str, path: str, what: str) -> Any:
        if key not in table:
            raise self.fail(path, f"missing (expected {what})")
        return table[key]

    # -- scalars
    def number(self, table: dict[str, Any], key: str, path: str, what: str,
               check: Check | None = None, rule: str = "") -> float:
        value = self.get(table, key, path, what)
        return self.as_number(value, path, what, check, rule)

    def as_number(self, value: Any, path: str, what: str,
                  check: Check | None = None, rule: str = "") -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail_value(path, value, f"must be a number, got {_type_name(value)} (expected {what})")
        number = float(value)
        if not math.isfinite(number):
            raise self.fail_value(path, value, f"must be finite (expected {what})")
        if check is not None and not check(number):
            raise self.fail_value(path, value, f"must be {rule} ({what})")
        return number

    def integer(self, table: dict[str, Any], key: str, path: str, what: str,
                check: Check | None = None, rule: str = "") -> int:
        value = self.get(table, key, path, what)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail_value(path, value, f"must be an integer, got {_type_name(value)} (expected {what})")
        if check is not None and not check(value):
            raise self.fail_value(path, value, f"must be {rule} ({what})")
        return value

    def string(self, table: dict[str, Any], key: str, path: str, what: str, nonempty: bool = False) -> str:
        value = self.get(table, key, path, what)
        if not isinstance(value, str):
            raise self.fail_value(path, value, f"must be a string, got {_type_name(value)} (expected {what})")
        if nonempty and not value.strip():
            raise self.fail_value(path, value, f"must not be empty (expected {what})")
        return value

    def boolean(self, table: dict[str, Any], key: str, path: str, what: str) -> bool:
        value = self.get(table, key, path, what)
        if not isinstance(value, bool):
            raise self.fail_value(path, value, f"must be true or false, got {_type_name(value)} ({what})")
        return value

    def vector(self, table: dict[str, Any], key: str, path: str, length: int, what: str,
               check: Check | None = None, rule: str = "") -> tuple[float, ...]:
        value = self.get(table, key, path, f"an array of {length} numbers: {what}")
        if not isinstance(value, list):
            raise self.fail_value(path, value,
                                  f"must be an array of {length} numbers, got {_type_name(value)} ({what})")
        if len(value) != length:
            raise self.fail_value(path, value,
                                  f"has {len(value)} elements, expected {length} ({what})")
        return tuple(self.as_number(v, f"{path}[{i}]", what, check, rule) for i, v in enumerate(value))

    # -- sections
    def scenario(self, data: dict[str, Any]) -> Scenario:
        if not isinstance(data, dict):
            raise self.fail("", f"must be a table of sections, got {_type_name(data)}")
        top = ("name", "description", "robot", "controller", "initial", "goal", "time",
               "genes", "weights", "penalty", "links", "obstacles", "ga", "policy")
        self.no_unknown(data, "", top)
        name = self.string(data, "name", "name", "a short scenario name", nonempty=True)
        description = self.string(data, "description", "description", "a one-line description")
        robot = self.robot(data)
        controller = self.controller(data)
        q0, qd0 = self.state(data, "initial", "initial")
        goal_q, goal_qd = self.state(data, "goal", "desired final")
        timing = self.timing(data)
        genes = self.table(data, "genes", "genes", ("count", "min_dwell"))
        gene_count = self.integer(genes, "count", "genes.count", "the number of genes per chromosome",
                                  lambda v: 1 <= v <= MAX_GENES,
                                  f"from 1 to {MAX_GENES:,} (a population of such chromosomes must fit in memory)")
        if timing.t_end / gene_count < MIN_GENE_DURATION:
            raise self.fail_value("genes.count", gene_count,
                                  f"gives genes of {timing.t_end / gene_count:.3g} s, below {MIN_GENE_DURATION:g} s: "
                                  f"use at most {int(timing.t_end / MIN_GENE_DURATION):,} genes for "
                                  f"t_end = {timing.t_end:g} s")
        min_dwell = (self.number(genes, "min_dwell", "genes.min_dwell",
                                 "the shortest time in s a law holds before the next switch (0: any)",
                                 lambda v: 0 <= v <= timing.t_end, f"in [0, t_end = {timing.t_end:g}]")
                     if "min_dwell" in genes else 0.0)
        weights = self.weights(data, timing.n_samples)
        penalty = self.penalty(data)
        links = self.links(data)
        obstacles = self.obstacles(data)
        ga = self.ga(data)
        return Scenario(name=name, description=description, robot=robot, controller=controller,
                        q0=q0, qd0=qd0, goal_q=goal_q, goal_qd=goal_qd, timing=timing,
                        gene_count=gene_count, min_dwell=min_dwell, weights=weights, penalty=penalty, links=links,
                        obstacles=obstacles, ga=ga, start_region=self.start_region(data), source=self.source)

    def robot(self, data: dict[str, Any]) -> Robot:
        positive = {"m_x": "mass of carriage X in kg", "m_y": "mass of carriage Y in kg",
                    "m": "mass of the arm in kg", "l_g": "pivot to arm centre of mass in m",
                    "I": "arm moment of inertia about its centre of mass in kg m^2"}
        damping = {"d_x": "damping of X in N s/m", "d_y": "damping of Y in N s/m",
                   "d_theta": "damping of the arm joint in N m s/rad"}
        t = self.table(data, "robot", "robot", tuple(positive) + tuple(damping))
        values = {k: self.number(t, k, f"robot.{k}", w, lambda v: v > 0, "> 0") for k, w in positive.items()}
        values |= {k: self.number(t, k, f"robot.{k}", w, lambda v: v >= 0, ">= 0") for k, w in damping.items()}
        return Robot(**values)

    def controller(self, data: dict[str, Any]) -> Controller:
        t = self.table(data, "controller", "controller", ("Kp", "Kv", "f_max", "det_min", "dls_lambda",
                                                              "dls_sigma", "smooth_limit"))
        kp = self.vector(t, "Kp", "controller.Kp", 3, "position gains for x, y, theta",
                         lambda v: v > 0, "> 0")
        kv = self.vector(t, "Kv", "controller.Kv", 3, "velocity gains for x, y, theta",
                         lambda v: v > 0, "> 0")
        f_max = self.number(t, "f_max", "controller.f_max", "force limit per carriage in N",
                            lambda v: v > 0, "> 0")
        det_min = self.number(t, "det_min", "controller.det_min",
                              "smallest usable |det| of the law's 2x2 matrix", lambda v: v > 0, "> 0")
        return Controller(Kp=kp, Kv=kv, f_max=f_max, det_min=det_min, **self.smooth_loop(t))  # type: ignore[arg-type]

    def smooth_loop(self, t: dict[str, Any]) -> dict[str, Any]:
        """The optional fields of the smooth closed loop (docs/FIDELITY.md); absent: the exact law."""
        extra: dict[str, Any] = {}
        if "dls_lambda" in t:
            extra["dls_lambda"] = self.vector(t, "dls_lambda", "controller.dls_lambda", 3,
                                              "the damping of laws 1, 2, 3 solved by damped least squares "
                                              "everywhere, 0 = the exact law")
        if "dls_sigma" in t:
            extra["dls_sigma"] = self.number(t, "dls_sigma", "controller.dls_sigma",
                                             "the singular value over which the damping fades, 0 = no fading")
        if "smooth_limit" in t:
            extra["smooth_limit"] = self.boolean(t, "smooth_limit", "controller.smooth_limit",
                                                 "whether forces are limited by F / sqrt(1 + (F / f_max)^2) "
                                                 "instead of clipped")
        return extra

    def state(self, data: dict[str, Any], key: str, what: str) -> tuple[Vec3, Vec3]:
        t = self.table(data, key, key, ("q", "qd"))
        q = self.vector(t, "q", f"{key}.q", 3, f"{what} x in m, y in m, theta in rad")
        qd = self.vector(t, "qd", f"{key}.qd", 3, f"{what} velocities in m/s, m/s, rad/s")
        return q, qd  # type: ignore[return-value]

    def timing(self, data: dict[str, Any]) -> Timing:
        t = self.table(data, "time", "time", ("t_end", "sample_period", "integrator_step"))
        t_end = self.number(t, "t_end", "time.t_end", "the time frame t_N in s", lambda v: v > 0, "> 0")
        period = self.number(t, "sample_period", "time.sample_period", "the sampling period in s",
                             lambda v: v > 0, "> 0")
        step = self.number(t, "integrator_step", "time.integrator_step", "the integrator step in s",
                           lambda v: v > 0, "> 0")
        n = round(t_end / period)
        if n > MAX_SAMPLES:
            raise self.fail_value("time.t_end", t["t_end"],
                                  f"gives t_end / sample_period = {n:,} sample instants, more than "
                                  f"{MAX_SAMPLES:,} (each is a row of the trajectory): shorten t_end or "
                                  "lengthen time.sample_period")
        if n < 1 or abs(n * period - t_end) > 1e-9 * t_end:
            raise self.fail_value("time.t_end", t["t_end"],
                                  f"must be a whole multiple of time.sample_period = {_fmt(t['sample_period'])}"
                                  f" (t_end / sample_period = {t_end / period:.12g})")
        if step > period * (1 + 1e-12):
            raise self.fail_value("time.integrator_step", t["integrator_step"],
                                  f"must be <= time.sample_period = {_fmt(t['sample_period'])}")
        if t_end / step > MAX_STEPS:
            raise self.fail_value("time.t_end", t["t_end"],
                                  f"needs t_end / integrator_step = {t_end / step:.3g} RK4 steps for every "
                                  f"candidate, more than {MAX_STEPS:.0e} (a run evaluates tens of thousands): "
                                  "shorten t_end or lengthen time.integrator_step")
        return Timing(t_end=t_end, sample_period=period, integrator_step=step)

    def weights(self, data: dict[str, Any], n_samples: int) -> Weights:
        t = self.table(data, "weights", "weights", ("switch_sample", "w", "w_star"))
        switch = self.integer(t, "switch_sample", "weights.switch_sample",
                              f"first sample using w_star, 1..N with N = {n_samples}",
                              lambda v: 1 <= v <= n_samples, f"in 1..{n_samples}")
        rule = (lambda v: 0 <= v <= MAX_WEIGHT), f"in [0, {MAX_WEIGHT:g}]"
        w = self.vector(t, "w", "weights.w", 6, "early weights for x, y, theta, vx, vy, omega", *rule)
        w_star = self.vector(t, "w_star", "weights.w_star", 6, "late weights for x, y, theta, vx, vy, omega", *rule)
        return Weights(switch_sample=switch, w=w, w_star=w_star)  # type: ignore[arg-type]

    def penalty(self, data: dict[str, Any]) -> Penalty:
        t = self.table(data, "penalty", "penalty", ("zeta", "margin", "det_guard", "swing_guard", "twin_eps"))
        zeta = self.number(t, "zeta", "penalty.zeta", "penalty per obstacle inside an ellipse per sample",
                           lambda v: 0 <= v <= MAX_WEIGHT, f"in [0, {MAX_WEIGHT:g}]")
        margin = self.number(t, "margin", "penalty.margin", "ellipse margin d in m", lambda v: v >= 0, ">= 0")
        guards = {k: self.as_number(t[k], f"penalty.{k}", what) for k, what in GUARDS if k in t}
        return Penalty(zeta=zeta, margin=margin, **guards)

    def links(self, data: dict[str, Any]) -> tuple[Link, Link, Link]:
        if "links" not in data:
            raise self.fail("links", f"missing (expected 3 [[links]] tables: {', '.join(LINK_NAMES)})")
        items = data["links"]
        if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
            raise self.fail_value("links", items, "must be an array of tables ([[links]])")
        if len(items) != len(LINK_NAMES):
            raise self.fail("links", f"has {len(items)} tables, expected exactly 3 "
                                     f"({', '.join(LINK_NAMES)} in that order)")
        keys = ("name", "length", "width", "alpha", "beta", "checked")
        links = []
        for i, (item, expected) in enumerate(zip(items, LINK_NAMES)):
            p = f"links[{i}]"
            self.no_unknown(item, p, keys)
            name = self.string(item, "name", f"{p}.name", f"'{expected}'")
            if name != expected:
                raise self.fail_value(f"{p}.name", name,
                                      f"expected '{expected}' (links are {', '.join(LINK_NAMES)} in that order)")
            links.append(Link(
                name=name,
                length=self.number(item, "length", f"{p}.length", "a length in m", lambda v: v > 0, "> 0"),
                width=self.number(item, "width", f"{p}.width", "a width in m", lambda v: v > 0, "> 0"),
                alpha=self.number(item, "alpha", f"{p}.alpha", "an inflation factor", lambda v: v >= 0, ">= 0"),
                beta=self.number(item, "beta", f"{p}.beta", "an inflation factor", lambda v: v >= 0, ">= 0"),
                checked=self.boolean(item, "checked", f"{p}.checked", "whether the penalty checks this link"),
            ))
        return tuple(links)  # type: ignore[return-value]

    def obstacles(self, data: dict[str, Any]) -> tuple[AnyObstacle, ...]:
        items = data.get("obstacles", [])
        if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
            raise self.fail_value("obstacles", items, "must be an array of tables ([[obstacles]])")
        out: list[AnyObstacle] = []
        for i, item in enumerate(items):
            p = f"obstacles[{i}]"
            shape = item.get("shape", "disc")
            if shape not in SHAPES:
                raise self.fail_value(f"{p}.shape", shape, "must be one of " + ", ".join(repr(s) for s in SHAPES)
                                      + " (or left out for a disc)")
            self.no_unknown(item, p, _OBSTACLE_KEYS[shape])
            if shape == "disc":
                out.append(Obstacle(
                    x=self.number(item, "x", f"{p}.x", "the centre's x in m"),
                    y=self.number(item, "y", f"{p}.y", "the centre's y in m"),
                    r=self.number(item, "r", f"{p}.r", "a radius in m", lambda v: v > 0, "> 0"),
                ))
            elif shape == "rectangle":
                out.append(self.rectangle(item, p))
            else:
                out.append(self.polygon(item, p))
        return tuple(out)

    def rectangle(self, item: dict[str, Any], p: str) -> RectangleObstacle:
        return RectangleObstacle(
            x=self.number(item, "x", f"{p}.x", "the centre's x in m"),
            y=self.number(item, "y", f"{p}.y", "the centre's y in m"),
            width=self.number(item, "width", f"{p}.width", "the side along the rectangle's angle in m",
                              lambda v: v > 0, "> 0"),
            height=self.number(item, "height", f"{p}.height", "the side across the rectangle's angle in m",
                               lambda v: v > 0, "> 0"),
            angle=(self.number(item, "angle", f"{p}.angle", "the rotation in rad, counter-clockwise from X")
                   if "angle" in item else 0.0),
        )

    def polygon(self, item: dict[str, Any], p: str) -> PolygonObstacle:
        what = "the corners of a convex polygon in order, [[x, y], ...] in m, at least 3"
        value = self.get(item, "vertices", f"{p}.vertices", what)
        if not isinstance(value, list):
            raise self.fail_value(f"{p}.vertices", value, f"must be an array, got {_type_name(value)} ({what})")
        if len(value) < 3:
            raise self.fail_value(f"{p}.vertices", value, f"has {len(value)} vertices, expected at least 3 ({what})")
        vertices = []
        for k, pair in enumerate(value):
            where = f"{p}.vertices[{k}]"
            if not isinstance(pair, list) or len(pair) != 2:
                raise self.fail_value(where, pair, "must be a pair [x, y] of numbers in m")
            vertices.append((self.as_number(pair[0], f"{where}[0]", "a vertex's x in m"),
                             self.as_number(pair[1], f"{where}[1]", "a vertex's y in m")))
        problem = convexity_problem(tuple(vertices))
        if problem is not None:
            raise self.fail(f"{p}.vertices", problem)
        return PolygonObstacle(vertices=tuple(vertices))

    def start_region(self, data: dict[str, Any]) -> tuple[Vec3, Vec3] | None:
        """The optional [policy] table: the box of start poses the policy commands draw from."""
        if "policy" not in data:
            return None
        t = self.table(data, "policy", "policy", ("start_low", "start_high"))
        low = self.vector(t, "start_low", "policy.start_low", 3, "the start box's low corner x [m], y [m], theta [rad]")
        high = self.vector(t, "start_high", "policy.start_high", 3, "the start box's high corner x [m], y [m], theta [rad]")
        below = [n for n, lo, hi in zip(("x", "y", "theta"), low, high) if lo > hi]
        if below:
            raise self.fail_value("policy.start_high", list(high), f"is below start_low = {list(low)} in "
                                  f"{', '.join(below)}: give start_low <= start_high in every coordinate")
        return (low[0], low[1], low[2]), (high[0], high[1], high[2])

    def ga(self, data: dict[str, Any]) -> GASettings:
        keys = ("population", "crossover_rate", "swap_probability", "mutation_rate", "elite",
                "generations", "seed", "checkpoint_every")
        t = self.table(data, "ga", "ga", keys)
        population = self.integer(t, "population", "ga.population", "the number of chromosomes",
                                  lambda v: v >= 2, ">= 2")
        prob = (lambda v: 0.0 <= v <= 1.0), "in [0, 1]"
        crossover = self.number(t, "crossover_rate", "ga.crossover_rate", "a probability", *prob)
        swap = self.number(t, "swap_probability", "ga.swap_probability",
                           "a per-gene probability for uniform crossover", *prob)
        mutation = self.number(t, "mutation_rate", "ga.mutation_rate", "a per-gene probability", *prob)
        elite = self.integer(t, "elite", "ga.elite", f"the survivors per generation, < population = {population}",
                             lambda v: 0 <= v < population, f"in 0..{population - 1}")
        generations = self.integer(t, "generations", "ga.generations", "the number of generations",
                                   lambda v: v >= 1, ">= 1")
        seed = self.integer(t, "seed", "ga.seed", "a random seed", lambda v: 0 <= v <= MAX_SEED,
                            "from 0 to 2**63 - 1")
        every = self.integer(t, "checkpoint_every", "ga.checkpoint_every", "generations between checkpoints",
                             lambda v: v >= 1, ">= 1")
        return GASettings(population=population, crossover_rate=crossover, swap_probability=swap,
                          mutation_rate=mutation, elite=elite, generations=generations, seed=seed,
                          checkpoint_every=every)
