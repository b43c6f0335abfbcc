"""One modelled CAN wire: arbitration, frame times, bus load, error frames; time passed in.

Pure: no clock is read here. The caller (:mod:`espsim.hil.bus.server`) pushes each frame with
the time it was sent and calls :meth:`Wire.advance` with the time now; it gets back what the
bus finished by then, in order, each with the time it ended on the wire. Times are seconds on
any one clock (the server uses the epoch, like its frame timestamps).

Frames wait for the bus; the lowest identifier wins arbitration; each takes its real time on
the wire (stuff bits included, :func:`~espsim.hil.bus.canbits.frame_bits`); a frame hit by an
error (injected on demand, or at random with probability ``error_rate``) becomes an error frame
and goes back into arbitration (automatic retransmission).
"""

from __future__ import annotations

import heapq
import random
from dataclasses import dataclass, field
from typing import Generic, TypeVar

from espsim.hil.bus.canbits import ERROR_FRAME_BITS, frame_bits

S = TypeVar("S")
"""Whatever identifies a frame's sender to the caller (the server: its client)."""


def priority(arbitration_id: int, extended: bool) -> tuple[int, int, int]:
    """Arbitration order key, lowest wins: dominant bits win, so the lower ID goes first; a
    standard frame beats an extended one with the same 11-bit base ID; extended frames with the
    same base go by their 18-bit extension."""
    base = arbitration_id >> 18 if extended else arbitration_id
    return (base, 1 if extended else 0, arbitration_id)


def frame_time(arbitration_id: int, data: bytes, extended: bool, bitrate: int) -> float:
    """Seconds a data frame occupies the bus at ``bitrate`` (bit/s), interframe space included."""
    return frame_bits(arbitration_id, data, extended) / bitrate


@dataclass(order=True)
class Pending(Generic[S]):
    """A frame waiting for, or on, the bus; ordered by arbitration, then arrival."""

    priority: tuple[int, int, int]
    seq: int
    arbitration_id: int = field(compare=False)
    extended: bool = field(compare=False)
    data: bytes = field(compare=False)
    sender: S = field(compare=False)
    queued_at: float = field(compare=False)
    """s: when it was sent."""


@dataclass(frozen=True)
class Delivered(Generic[S]):
    """``frame`` went through; ``at``: when its last bit left the wire (s)."""

    frame: Pending[S]
    at: float


@dataclass(frozen=True)
class ErrorFrame:
    """An error frame ended at ``at`` (s); the frame it hit is back in arbitration."""

    at: float


Event = Delivered[S] | ErrorFrame


@dataclass
class WireStats:
    """What the modelled wire carried."""

    error_frames: int = 0
    busy_s: float = 0.0
    """s the bus was busy: frames, retransmissions and error frames."""
    first_frame: float | None = None
    """s: when the first frame started."""
    last_frame: float | None = None
    """s: when the last frame that went through ended."""

    def load(self) -> float | None:
        """Share of the time the modelled bus was busy, between its first and last frame."""
        if self.first_frame is None or self.last_frame is None:
            return None
        span = self.last_frame - self.first_frame
        return self.busy_s / span if span > 0 else None


class Wire(Generic[S]):
    """One channel's wire: the arbitration queue, the frame on the bus, error injection.

    ``bitrate`` in bit/s; ``error_rate``: probability that a frame is hit by an error, drawn
    from ``rng`` (several wires may share one generator)."""

    def __init__(self, bitrate: int, error_rate: float, rng: random.Random) -> None:
        self.bitrate = bitrate
        self.error_rate = error_rate
        self.rng = rng
        self.queue: list[Pending[S]] = []
        self.current: Pending[S] | None = None
        """The frame on the bus, if any."""
        self.done_at = 0.0
        """s: when the bus is free again (the current frame or error frame ends)."""
        self.forced_errors = 0
        """Errors still to inject, one per frame from the next to end on the wire."""
        self.seq = 0
        self.stats = WireStats()

    def push(self, arbitration_id: int, extended: bool, data: bytes, sender: S, now: float) -> None:
        """A frame from ``sender``, sent at ``now`` (s), starts waiting for the bus."""
        self.seq += 1
        heapq.heappush(
            self.queue,
            Pending(
                priority(arbitration_id, extended),
                self.seq,
                arbitration_id,
                extended,
                data,
                sender,
                now,
            ),
        )

    def inject_errors(self, count: int = 1) -> None:
        """Corrupt the next ``count`` frames to end on the wire."""
        self.forced_errors += count

    def wait(self, now: float) -> float | None:
        """Seconds from ``now`` until :meth:`advance` has something to do (0.0: at once, may
        be negative when overdue); None when the wire is idle."""
        if self.current is not None:
            return self.done_at - now
        return 0.0 if self.queue else None

    def advance(self, now: float) -> list[Event[S]]:
        """Run the wire up to ``now`` (s): what ended on it by then, in order."""
        events: list[Event[S]] = []
        stats = self.stats
        while True:
            if self.current is not None:
                if now < self.done_at:
                    break
                frame = self.current
                self.current = None
                hit = self.forced_errors > 0 or (
                    self.error_rate > 0 and self.rng.random() < self.error_rate
                )
                if hit:
                    if self.forced_errors:
                        self.forced_errors -= 1
                    stats.error_frames += 1
                    error_time = ERROR_FRAME_BITS / self.bitrate
                    stats.busy_s += error_time
                    events.append(ErrorFrame(self.done_at))
                    # automatic retransmission: back into arbitration after the error frame
                    heapq.heappush(self.queue, frame)
                    self.done_at += error_time
                    continue
                events.append(Delivered(frame, self.done_at))
                stats.last_frame = self.done_at
            if not self.queue:
                break
            frame = heapq.heappop(self.queue)
            start = max(self.done_at, frame.queued_at)
            if start > now:
                heapq.heappush(self.queue, frame)
                break
            duration = frame_time(frame.arbitration_id, frame.data, frame.extended, self.bitrate)
            if stats.first_frame is None:
                stats.first_frame = start
            stats.busy_s += duration
            self.current = frame
            self.done_at = start + duration
        return events
