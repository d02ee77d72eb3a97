"""Dotted scenario fields (``penalty.zeta``, ``initial.q[0]``, ``obstacles[1].x``): read and set
in a scenario's TOML-layout dictionary (``Scenario.to_dict``), so that a study's axes reach any
field the scenario file has."""

from __future__ import annotations

import copy
import re
from typing import Any

_TOKEN = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


class FieldError(ValueError):
    """A dotted field that cannot be read or set; the message says which part and why."""


def parse_field(field: str) -> list[str | int]:
    """``"obstacles[1].x"`` -> ``["obstacles", 1, "x"]``; FieldError on a malformed name."""
    if not isinstance(field, str) or not field:
        raise FieldError(f"field {field!r} must be a dotted scenario field such as 'penalty.zeta' or 'initial.q[0]'")
    parts: list[str | int] = []
    for token in field.split("."):
        m = _TOKEN.match(token)
        if m is None:
            raise FieldError(f"field {field!r}: {token!r} is not a key or key[index] "
                             "(write e.g. 'penalty.zeta', 'initial.q[0]', 'obstacles[1].x')")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def _step(node: Any, part: str | int, field: str, create: bool) -> Any:
    """The child ``part`` of ``node``; with ``create``, a missing table key becomes a new table."""
    if isinstance(part, int):
        if not isinstance(node, list):
            raise FieldError(f"field {field!r}: [{part}] indexes something that is not an array")
        if not 0 <= part < len(node):
            raise FieldError(f"field {field!r}: index {part} is out of range (the base scenario has {len(node)})")
        return node[part]
    if not isinstance(node, dict):
        raise FieldError(f"field {field!r}: .{part} follows something that is not a table")
    if part not in node:
        if not create:
            raise FieldError(f"field {field!r}: the base scenario has no {part!r}")
        node[part] = {}
    return node[part]


def get_field(data: dict[str, Any], field: str) -> Any:
    """The value of ``field`` in ``data``; FieldError when it is not there."""
    node: Any = data
    for part in parse_field(field):
        node = _step(node, part, field, create=False)
    return node


def with_field(data: dict[str, Any], field: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``data`` with ``field`` set to ``value`` (missing tables on the way are made,
    so optional fields left out of the base can be set; the scenario check judges the result)."""
    out = copy.deepcopy(data)
    parts = parse_field(field)
    node: Any = out
    for part in parts[:-1]:
        node = _step(node, part, field, create=True)
    last = parts[-1]
    if isinstance(last, int):
        _step(node, last, field, create=False)   # the index must exist
    elif not isinstance(node, dict):
        raise FieldError(f"field {field!r}: .{last} follows something that is not a table")
    node[last] = copy.deepcopy(value)
    return out
