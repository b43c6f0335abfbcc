"""One client's broadcast manager (socketcand's BCM mode): cyclic send jobs and receive
filters, as the Linux kernel's CAN_BCM runs them for the daemon. Pure: times are passed in (s).

Send jobs (``add``): the frame goes out at once and then every interval (``add`` is the
kernel's TX_SETUP with SETTIMER|STARTTIMER, which announces the frame when the timer starts);
``update`` changes its data and leaves the timer; ``delete`` ends it. A late caller gets the
missed sends, each at its own time, up to :data:`MAX_CATCH_UP` a call; past that the timer
skips ahead, as the kernel's does.

Receive filters (``subscribe``: every frame of the ID; ``filter``: a frame when the masked data
changed; ``muxfilter``: the same per multiplex value), each with an optional throttle: at most
one frame per throttle period, the latest change sent when the period ends (the kernel's
bcm_rx_update_and_send and its throttle timer). The first frame of an ID always passes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from espsim.hil.bus.protocol import Add, Filter, Update

MAX_CATCH_UP = 1000
"""Sends of one job a single :meth:`Bcm.due` call makes up for."""
MAX_JOBS = 4096
"""Send jobs plus receive filters one client may hold."""

Key = tuple[int, bool]
"""(arbitration ID, extended)."""
Frame = tuple[int, bool, bytes, float]
"""(arbitration ID, extended, data, time in s)."""


@dataclass
class TxJob:
    arbitration_id: int
    extended: bool
    data: bytes
    interval: float
    """s; 0: no timer."""
    started: float = 0.0
    """s: when the timer started."""
    cycles: int = 0
    """Intervals since then; the next send is due at ``started + (cycles + 1) * interval``
    (no rounding error builds up)."""

    @property
    def next_at(self) -> float | None:
        """s: the next cyclic send; None without a timer."""
        if self.interval <= 0:
            return None
        return self.started + (self.cycles + 1) * self.interval


@dataclass
class RxFilter:
    throttle: float
    masks: tuple[int, ...]
    last: dict[int, int] = field(default_factory=dict)
    """Per filter index: the data (8 bytes, big-endian) of the last frame passed on."""
    pending: dict[int, Frame] = field(default_factory=dict)
    """Per filter index: a change held back by the throttle."""
    last_sent: float | None = None
    flush_at: float | None = None


def _u64(data: bytes) -> int:
    return int.from_bytes(data[:8].ljust(8, b"\0"), "big")


class Bcm:
    """The jobs and filters of one BCM-mode client."""

    def __init__(self) -> None:
        self.jobs: dict[Key, TxJob] = {}
        self.filters: dict[Key, RxFilter] = {}

    def full(self) -> bool:
        return len(self.jobs) + len(self.filters) >= MAX_JOBS

    def add(self, command: Add, now: float) -> Frame:
        """A send job; the frame to send now."""
        key = (command.arbitration_id, command.extended)
        self.jobs[key] = TxJob(*key, command.data, command.interval, now)
        return (*key, command.data, now)

    def update(self, command: Update) -> None:
        key = (command.arbitration_id, command.extended)
        job = self.jobs.get(key)
        if job is None:
            self.jobs[key] = TxJob(*key, command.data, 0.0)
        else:
            job.data = command.data

    def delete(self, key: Key, receive: bool) -> None:
        (self.filters if receive else self.jobs).pop(key, None)

    def set_filter(self, command: Filter) -> None:
        key = (command.arbitration_id, command.extended)
        self.filters[key] = RxFilter(command.throttle, command.masks)

    def next_deadline(self) -> float | None:
        """s: the earliest send or throttle end; None when nothing is timed."""
        times = [j.next_at for j in self.jobs.values() if j.next_at is not None]
        times += [f.flush_at for f in self.filters.values() if f.flush_at is not None]
        return min(times) if times else None

    def due(self, now: float) -> tuple[list[Frame], list[Frame]]:
        """Up to ``now``: (frames the jobs send, frames the throttled filters pass on)."""
        sends: list[Frame] = []
        for job in self.jobs.values():
            fired = 0
            while (at := job.next_at) is not None and at <= now:
                if fired == MAX_CATCH_UP:  # skip ahead past what cannot be made up for
                    job.cycles = int((now - job.started) / job.interval)
                    break
                sends.append((job.arbitration_id, job.extended, job.data, at))
                job.cycles += 1
                fired += 1
        passed: list[Frame] = []
        for rx in self.filters.values():
            if rx.flush_at is not None and rx.flush_at <= now:
                if rx.pending:
                    passed += [rx.pending[i] for i in sorted(rx.pending)]
                    rx.pending.clear()
                    rx.last_sent = rx.flush_at
                    rx.flush_at += rx.throttle  # the kernel restarts its throttle timer
                else:
                    rx.flush_at = rx.last_sent = None
        return sends, passed

    def receive(self, arbitration_id: int, extended: bool, data: bytes, stamp: float) -> bool:
        """Whether the frame (received at ``stamp``, s) passes now; a throttled change is kept
        for :meth:`due`."""
        rx = self.filters.get((arbitration_id, extended))
        if rx is None:
            return False
        frame = (arbitration_id, extended, data, stamp)
        masks = rx.masks
        if not masks:  # subscribe: every frame
            return self._changed(rx, 0, frame)
        value = _u64(data)
        if len(masks) == 1:
            return self._compare(rx, 0, value, frame)
        mux = masks[0]
        for index in range(1, len(masks)):
            if value & mux == masks[index] & mux:
                return self._compare(rx, index, value, frame)
        return False

    def _compare(self, rx: RxFilter, index: int, value: int, frame: Frame) -> bool:
        last = rx.last.get(index)
        if last is None or (frame[2] and rx.masks[index] & (value ^ last)):
            return self._changed(rx, index, frame)
        return False

    def _changed(self, rx: RxFilter, index: int, frame: Frame) -> bool:
        rx.last[index] = _u64(frame[2])
        stamp = frame[3]
        if rx.throttle <= 0:
            return True
        if rx.flush_at is not None:  # inside a throttle period: keep the latest
            rx.pending[index] = frame
            return False
        if rx.last_sent is not None and stamp - rx.last_sent < rx.throttle:
            rx.pending[index] = frame
            rx.flush_at = rx.last_sent + rx.throttle
            return False
        rx.last_sent = stamp
        return True
