"""Order statistics of repeated measurements: median, nearest-rank p99, max and count."""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from typing import TypedDict


class Stats(TypedDict):
    """median, p99 and max in the caller's unit (``None`` when there are no values); n values."""

    median: float | None
    p99: float | None
    max: float | None
    n: int


def stats(values: Sequence[float], scale: float = 1.0) -> Stats:
    """median, nearest-rank p99 and max of ``values`` × ``scale`` (e.g. 1000.0: s to ms)."""
    if not values:
        return {"median": None, "p99": None, "max": None, "n": 0}
    ordered = sorted(values)
    p99 = ordered[min(len(ordered) - 1, math.ceil(0.99 * len(ordered)) - 1)]
    return {
        "median": statistics.median(ordered) * scale,
        "p99": p99 * scale,
        "max": ordered[-1] * scale,
        "n": len(ordered),
    }
