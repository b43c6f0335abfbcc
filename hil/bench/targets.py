"""``espsim bench``'s targets and their verdicts on a report."""

from __future__ import annotations

from collections.abc import Callable

from espsim.hil.bench.report import Measurements, TargetRow

FLOOR_MARGIN_MS = 0.5
"""How far the worst message's transmit jitter p99 may lie above the timer floor's p99 (ms)."""

TARGETS = {
    "lockstep real-time factor (sine with dwell, one core)": ">= 50x",
    "ECU 10 ms task compute, p99": "<= 1 ms",
    "reaction latency over the bus server, p99": "<= 2 ms",
    "periodic transmit jitter, p99": "<= 1 ms",
    "frame loss at 4 500 frames/s": "0",
    "bus server, 2 clients, 8-byte frames": ">= 100 000 frames/s",
    "periodic transmit jitter, p99, against the timer floor": (
        f"<= timer floor p99 + {FLOOR_MARGIN_MS:g} ms"
    ),
}
"""Each figure and its target, in the order of the report's rows (new rows go last)."""


def jitter_within_floor(
    worst_jitter_p99_ms: float, floor_p99_ms: float, margin_ms: float = FLOOR_MARGIN_MS
) -> bool:
    """Whether the worst message's jitter p99 is at most the floor's p99 + ``margin_ms``."""
    return worst_jitter_p99_ms <= floor_p99_ms + margin_ms


def summary(r: Measurements) -> list[TargetRow]:
    """One row per entry of :data:`TARGETS`: the measured figure, its unit, the target and
    whether it was met (None where the figure is missing, e.g. after a failed run)."""
    lock, proc, srv = r["lockstep"], r["processes"], r["bus_server"]
    fastest = [
        x["frames_per_s"]
        for x in srv["bus_server_2_clients"]
        if x["offered_frames_per_s"] == "as fast as possible"
    ]
    ran = None if "error" in proc else proc
    latency = ran["reaction_latency_ms"]["p99"] if ran else None
    jitter = ran["transmit_jitter_p99_worst_ms"] if ran else None
    floor = ran["timer_floor"]["lateness_ms"]["p99"] if ran and "timer_floor" in ran else None
    rows: list[tuple[float | None, str, Callable[[float], bool], str]] = [
        (lock["real_time_factor_inproc"]["median"], ">= 50", lambda v: v >= 50, "x"),
        (lock["ecu_cycle_ms"]["p99"], "<= 1", lambda v: v <= 1.0, "ms"),
        (latency, "<= 2", lambda v: v <= 2.0, "ms"),
        (jitter, "<= 1", lambda v: v <= 1.0, "ms"),
        (r["loss_at_4500_fps"]["lost"], "0", lambda v: v == 0, "frames"),
        (fastest[0] if fastest else None, ">= 100000", lambda v: v >= 100_000, "frames/s"),
        (
            jitter if floor is not None else None,
            f"<= {floor:.2f} + {FLOOR_MARGIN_MS:g}"
            if floor is not None
            else f"<= floor + {FLOOR_MARGIN_MS:g}",
            lambda v: floor is not None and jitter_within_floor(v, floor),
            "ms",
        ),
    ]
    out: list[TargetRow] = []
    for (value, target, ok, unit), name in zip(rows, TARGETS, strict=True):
        out.append(
            {
                "figure": name,
                "measured": value,
                "unit": unit,
                "target": target,
                "met": None if value is None else bool(ok(value)),
            }
        )
    return out
