"""Figures of a process fault, worked out from the frames a bus carried. Pure: no I/O.

Every time is a frame's bus timestamp (s, as the bus server stamped it). What "the HCU returned
to the driver" means is measured two ways (:class:`Release`): the HCU reports its valves
de-energised (``HCU_FailSafe`` = Released), and every wheel pressure it reports is within
``tolerance_bar`` of the master cylinder.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import NamedTuple

import can

from espsim.dbc import Codec

REQUEST = "ESP_BrakeRequest"
HCU = "HCU_BrakePressure"
WHEELS = ("FL", "FR", "RL", "RR")


class Frame(NamedTuple):
    """One frame as the bus carried it: bus time (s), identifier, data."""

    t: float
    arbitration_id: int
    data: bytes


def decoded(codec: Codec, frames: list[Frame], name: str) -> list[tuple[float, dict[str, float]]]:
    """(bus time, signal values) of every frame of message ``name`` whose E2E check (CRC,
    counter) passes, in order: what a receiver would have accepted (the first one too, which
    E2E calls INITIAL)."""
    spec = codec.network.message(name)
    rx = codec.receiver()
    out = []
    for f in frames:
        if f.arbitration_id != spec.frame_id:
            continue
        msg = can.Message(
            timestamp=f.t, arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False
        )
        status = rx.receive(msg, f.t)
        if status is not None and status.usable:
            out.append((f.t, dict(rx[name].values)))
    return out


def controls(values: dict[str, float], min_bar: float = 0.0) -> bool:
    """A brake request that controls a wheel (with a target above ``min_bar``, bar)."""
    return any(
        values[f"BrkReq_Control{w}"] == 1 and values[f"BrkReq_Pressure{w}"] > min_bar
        for w in WHEELS
    )


def above_master(values: dict[str, float]) -> float:
    """The largest wheel pressure above the master cylinder in an HCU frame, bar."""
    master = values["HCU_MasterCylinderPressure"]
    return max(values[f"HCU_Pressure{w}"] - master for w in WHEELS)


@dataclass(frozen=True)
class Release:
    """How the HCU handed the brakes back after the last valid request (bus times, s)."""

    last_request_s: float
    """The last valid brake request before the fault."""
    controlled_bar: float
    """The largest wheel pressure above the master cylinder in the HCU frame before the last
    request's time, bar: what the ESP had built."""
    failsafe_after_s: float | None
    """From the last request to the first HCU frame with HCU_FailSafe set (None: never)."""
    pressure_after_s: float | None
    """From the last request to the first HCU frame with every wheel within the tolerance
    of the master cylinder (None: never)."""


def release(
    codec: Codec, frames: list[Frame], fault_s: float, tolerance_bar: float = 1.0
) -> Release:
    """The HCU's release after a fault at ``fault_s`` (s, the bus's clock): the last valid
    request sent before it, and the HCU frames after that."""
    requests = [t for t, _ in decoded(codec, frames, REQUEST) if t <= fault_s]
    if not requests:
        raise ValueError("no valid brake request before the fault")
    last = requests[-1]
    hcu = decoded(codec, frames, HCU)
    before = [v for t, v in hcu if t <= last]
    built = above_master(before[-1]) if before else 0.0
    after = [(t, v) for t, v in hcu if t > last]
    failsafe = next((t - last for t, v in after if v["HCU_FailSafe"] == 1), None)
    settled = next((t - last for t, v in after if above_master(v) <= tolerance_bar), None)
    return Release(last, built, failsafe, settled)


def rates(frames: list[Frame], start_s: float, end_s: float) -> dict[int, float]:
    """Frames per second per identifier between two bus times (s)."""
    span = end_s - start_s
    if span <= 0:
        raise ValueError(f"an empty window: {start_s} to {end_s}")
    counts = Counter(f.arbitration_id for f in frames if start_s <= f.t < end_s)
    return {ident: n / span for ident, n in sorted(counts.items())}


def first_after(
    samples: list[tuple[float, dict[str, float]]], after_s: float, signal: str, value: float
) -> float | None:
    """Bus time of the first sample after ``after_s`` with ``signal`` == ``value``."""
    return next((t for t, v in samples if t > after_s and v[signal] == value), None)


def saturated(
    frames: list[Frame], frame_id: int, capacity_hz: float, bin_s: float = 0.05, share: float = 0.9
) -> list[tuple[float, float]]:
    """The ``bin_s`` windows (bus times, s) in which ``frame_id`` alone took at least ``share``
    of the bus (``capacity_hz``: frames/s it can carry of that frame): where a babbler had
    frames waiting all the time. Bins start at its first frame."""
    times = [f.t for f in frames if f.arbitration_id == frame_id]
    if not times:
        return []
    first, need = times[0], share * capacity_hz * bin_s
    counts = Counter(int((t - first) / bin_s) for t in times)
    return [
        (first + k * bin_s, first + (k + 1) * bin_s) for k, n in sorted(counts.items()) if n >= need
    ]


def rates_in(frames: list[Frame], windows: list[tuple[float, float]]) -> dict[int, float]:
    """Frames per second per identifier over a set of windows (bus times, s)."""
    span = sum(end - start for start, end in windows)
    if span <= 0:
        raise ValueError("no window")
    counts = Counter(
        f.arbitration_id for f in frames if any(start <= f.t < end for start, end in windows)
    )
    return {ident: n / span for ident, n in sorted(counts.items())}
