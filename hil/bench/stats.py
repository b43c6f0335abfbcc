"""Order statistics of repeated measurements: median, nearest-rank p99, max and count."""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from typing import TYPE_CHECKING, TypedDict

if TYPE_CHECKING:
    from espsim.ecu.task import CycleTimes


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


def histogram_stats(times: CycleTimes, scale: float = 1.0) -> Stats:
    """:func:`stats` of compute times kept as a histogram (the ECU task's, bounded): median and
    p99 to within its 1 % bins, max exact."""
    median, p99 = times.quantile(0.5), times.quantile(0.99)
    if median is None or p99 is None:
        return {"median": None, "p99": None, "max": None, "n": 0}
    return {
        "median": median * scale,
        "p99": p99 * scale,
        "max": times.max_s * scale,
        "n": times.count,
    }
