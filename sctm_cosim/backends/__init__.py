"""TEMPORARY shim until the backends branch lands."""
from ..parallel import Mapper, WorkerCrashed, make_mapper  # noqa: F401


def chunk_edges(n: int, parts: int) -> list[tuple[int, int]]:
    parts = max(1, min(n, parts))
    edges = [round(k * n / parts) for k in range(parts + 1)]
    return list(zip(edges[:-1], edges[1:]))
