"""A study's axes: each ``[[axis]]`` table is a dotted scenario field and its values, given as a
list (``values``), an even grid (``grid``: low, high, n, optionally log; rounded to 12 significant digits) or uniform random samples
(``random``: low, high, n, seed); scalars or vectors of the field's length."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..scenario import valid_seed
from .fields import FieldError, get_field

MAX_AXIS_VALUES = 100_000
"""The most values an axis may have."""

KINDS = ("values", "grid", "random")


class AxisError(ValueError):
    """An axis table that cannot be used; ``spec.StudyError`` adds the file and axis number."""


@dataclass(frozen=True)
class Axis:
    """One axis: the dotted ``field``, how its values were given (``kind``) and the values."""

    field: str
    kind: str
    values: tuple[Any, ...]

    @property
    def numeric(self) -> bool:
        """Whether every value is one number (a parameter axis, drawn against its value)."""
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.values)


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise AxisError(f"{what} = {value!r} must be a finite number")
    return float(value)


def _bounds(table: dict[str, Any], kind: str, base: Any) -> tuple[np.ndarray, np.ndarray, int]:
    """(low, high, n) of a grid or random table, shaped like the field's base value."""
    for key in ("low", "high", "n"):
        if key not in table:
            raise AxisError(f"{kind} needs low, high and n (missing {key})")
    shape = np.shape(base) if isinstance(base, list) else ()
    low, high = (np.asarray(table[k], dtype=object) for k in ("low", "high"))
    for key, arr in (("low", low), ("high", high)):
        if arr.shape != shape:
            raise AxisError(f"{kind}.{key} = {table[key]!r} must be shaped like the field's base value "
                            f"{base!r} ({'a number' if not shape else f'{shape[0]} numbers'})")
    lo = np.array([_number(v, f"{kind}.low") for v in low.reshape(-1)]).reshape(shape)
    hi = np.array([_number(v, f"{kind}.high") for v in high.reshape(-1)]).reshape(shape)
    n = table["n"]
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_AXIS_VALUES:
        raise AxisError(f"{kind}.n = {n!r} must be a whole number from 1 to {MAX_AXIS_VALUES}")
    if np.any(hi < lo):
        raise AxisError(f"{kind}: high = {table['high']!r} is below low = {table['low']!r}")
    return lo, hi, n


def _tidy(values: np.ndarray) -> np.ndarray:
    """Grid values rounded to 12 significant digits: the decimals a user means by the grid."""
    return np.array([float(f"{v:.12g}") for v in np.ravel(values)]).reshape(np.shape(values))


def _grid(table: dict[str, Any], base: Any) -> list[Any]:
    unknown = set(table) - {"low", "high", "n", "log"}
    if unknown:
        raise AxisError(f"grid has unknown key {sorted(unknown)[0]!r} (expected low, high, n, log)")
    lo, hi, n = _bounds(table, "grid", base)
    log = table.get("log", False)
    if not isinstance(log, bool):
        raise AxisError(f"grid.log = {log!r} must be true or false")
    if log and np.any(lo <= 0):
        raise AxisError("grid.log = true needs low > 0 (the grid is even in log10)")
    t = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(1)
    if log:
        pts = [10.0 ** (np.log10(lo) + s * (np.log10(hi) - np.log10(lo))) for s in t]
    else:
        pts = [lo + s * (hi - lo) for s in t]
    return [_tidy(p).tolist() for p in pts]   # 0.225, not 0.22499999999999998


def _random(table: dict[str, Any], base: Any) -> list[Any]:
    unknown = set(table) - {"low", "high", "n", "seed"}
    if unknown:
        raise AxisError(f"random has unknown key {sorted(unknown)[0]!r} (expected low, high, n, seed)")
    if "seed" not in table:
        raise AxisError("random needs its own seed (random = { low = ..., high = ..., n = ..., seed = 1 })")
    try:
        seed = valid_seed(table["seed"], "random.seed")
    except ValueError as exc:
        raise AxisError(str(exc)) from None
    lo, hi, n = _bounds(table, "random", base)
    rng = np.random.default_rng(seed)
    return [rng.uniform(lo, hi).tolist() for _ in range(n)]


def _as_base_type(values: list[Any], base: Any) -> list[Any]:
    """Values of an integer field rounded to integers (a grid over ``weights.switch_sample``)."""
    if isinstance(base, bool) or not isinstance(base, int):
        return values
    out = [int(round(v)) if isinstance(v, float) and np.isfinite(v) else v for v in values]
    if len(set(map(repr, out))) < len(out):
        raise AxisError(f"the integer field's values {out!r} repeat after rounding: use fewer or wider-spaced values")
    return out


def parse_axis(table: Any, base_data: dict[str, Any]) -> Axis:
    """One ``[[axis]]`` table checked against the base scenario's dictionary."""
    if not isinstance(table, dict):
        raise AxisError(f"must be a table with field and one of {', '.join(KINDS)}, got {table!r}")
    unknown = set(table) - {"field", *KINDS}
    if unknown:
        raise AxisError(f"unknown key {sorted(unknown)[0]!r} (expected field and one of {', '.join(KINDS)})")
    if "field" not in table:
        raise AxisError("needs field, a dotted scenario field such as 'penalty.zeta' or 'initial.q[0]'")
    field = table["field"]
    given = [k for k in KINDS if k in table]
    if len(given) != 1:
        raise AxisError(f"field {field!r} needs exactly one of {', '.join(KINDS)}"
                        + (f" (got {', '.join(given)})" if given else ""))
    kind = given[0]
    try:
        base = get_field(base_data, field)
    except FieldError as exc:
        if kind != "values":   # a grid or random draw needs the base value's shape
            raise AxisError(str(exc)) from None
        base = None
    spec = table[kind]
    if kind == "values":
        if not isinstance(spec, list):
            raise AxisError(f"values = {spec!r} must be an array of the field's values")
        values = list(spec)
    elif not isinstance(spec, dict):
        raise AxisError(f"{kind} must be a table ({kind} = {{ low = ..., high = ..., n = ... }}), got {spec!r}")
    else:
        values = _grid(spec, base) if kind == "grid" else _random(spec, base)
    if not values:
        raise AxisError(f"field {field!r} has no values: an empty axis makes no points")
    if len(values) > MAX_AXIS_VALUES:
        raise AxisError(f"field {field!r} has {len(values)} values, more than {MAX_AXIS_VALUES}")
    return Axis(field, kind, tuple(_as_base_type(values, base)))
