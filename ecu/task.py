"""An ECU's 10 ms task on a CAN bus: when a cycle is due, and its deadline monitor.

With ``sync_on`` (e.g. ``IMU_YawRateAccel``) the task runs as soon as that message arrives, as
ECUs synchronise their task to a sensor cluster; the 10 ms grid (stretched by 20 %) is the
fallback when it does not come. Without it the task is purely time-triggered. The compute time
of every cycle is measured; a cycle that takes longer than its period, or starts more than a
period late, is a deadline overrun. "Late" is measured against the time grid and against the
previous cycle's start: a task synced to a frame that was stalled (a stopped process, a frozen
scheduler) starts its next cycle on the first frame it takes, on time for the grid, but the
gap since its last cycle shows the cycles that never ran (``missed_cycles``).

In lockstep (:class:`~espsim.hil.loop.lockstep.LockstepRunner` sets
:attr:`PeriodicTask.virtual_cost_s`) the monitor reports the cycle's cost in virtual time
instead: the stepped clock stands still while a node computes, so the same seed gives the same
``ESP_Monitor`` frames, byte for byte, and only the virtual schedule (never the wall clock)
counts deadline overruns. The measured wall-clock cost still goes to
:attr:`PeriodicTask.cycle_times` and the summary (``cycle_ms``, ``wall_overruns``). Compute
times are kept in a fixed-size histogram (:class:`CycleTimes`): a run of any length holds the
same few kilobytes.

Shared by espsim's ECU node (:class:`espsim.ecu.node.EcuNode`) and the FMU ECU node
(:class:`espsim.hil.fmi.node.FmuEcuNode`): a subclass implements :meth:`PeriodicTask.run_cycle`
and calls :meth:`PeriodicTask.cycle_done` at its end.
"""

from __future__ import annotations

import logging
import math

import can

from espsim.dbc import Codec
from espsim.dbc.secoc import SecOcSender
from espsim.dbc.spec import MessageSpec

log = logging.getLogger(__name__)

PERIOD_S = 0.010
SYNC_MIN_GAP = 0.5
"""With ``sync_on``: a sync frame starts a cycle only this many periods after the last one."""
SYNC_FALLBACK = 1.2
"""With ``sync_on``: without a sync frame, the next cycle runs this many periods later."""


HISTOGRAM_MIN_S = 1e-7
"""The smallest compute time :class:`CycleTimes` tells apart (0.1 µs); shorter ones share its
first bin."""
HISTOGRAM_MAX_S = 10.0
"""Compute times from here up share the last bin (their exact maximum is still kept)."""
HISTOGRAM_STEP = 0.01
"""Relative bin width (1 %): a percentile is within half of it (0.5 %) of the exact
nearest-rank value."""
_BIN_LOG = math.log1p(HISTOGRAM_STEP)
HISTOGRAM_BINS = int(math.log(HISTOGRAM_MAX_S / HISTOGRAM_MIN_S) / _BIN_LOG) + 2


class CycleTimes:
    """Compute times (s) in bounded memory: count, sum, exact min, max and last, and a
    log-spaced histogram (:data:`HISTOGRAM_BINS` bins, 1 % wide) for the percentiles. Two of
    them merge (:meth:`merge`), so runs can be pooled."""

    def __init__(self) -> None:
        self.count = 0
        self.total_s = 0.0
        self.min_s = math.inf
        self.max_s = 0.0
        self.last_s = 0.0
        self.bins: list[int] = [0] * HISTOGRAM_BINS

    def add(self, seconds: float) -> None:
        """Record one compute time (s)."""
        self.count += 1
        self.total_s += seconds
        self.last_s = seconds
        if seconds < self.min_s:
            self.min_s = seconds
        if seconds > self.max_s:
            self.max_s = seconds
        self.bins[_bin(seconds)] += 1

    def merge(self, other: CycleTimes) -> None:
        """Add ``other``'s times to these (``last_s`` becomes ``other``'s if it has any)."""
        if other.count == 0:
            return
        self.count += other.count
        self.total_s += other.total_s
        self.min_s = min(self.min_s, other.min_s)
        self.max_s = max(self.max_s, other.max_s)
        self.last_s = other.last_s
        bins = self.bins
        for i, n in enumerate(other.bins):
            if n:
                bins[i] += n

    def quantile(self, q: float) -> float | None:
        """The nearest-rank ``q`` quantile (0 ≤ q ≤ 1) in s: the value of rank ``int(q·n)``
        (0-based) as a sorted list would give it, to within half a bin (0.5 %), clamped to the
        exact min and max (the first and last bins: those); None without times."""
        n = self.count
        if n == 0:
            return None
        rank = min(n - 1, int(q * n))
        seen = 0
        for i, k in enumerate(self.bins):
            seen += k
            if seen > rank:
                if i == 0:  # below HISTOGRAM_MIN_S
                    return self.min_s
                if i == HISTOGRAM_BINS - 1:  # HISTOGRAM_MAX_S and beyond
                    return self.max_s
                value = HISTOGRAM_MIN_S * math.exp((i - 0.5) * _BIN_LOG)  # the bin's middle
                return min(max(value, self.min_s), self.max_s)
        return self.max_s  # not reached: the bins hold n times

    def summary_ms(self) -> dict[str, float | None]:
        """``median``, ``p99`` and ``max`` in ms (None without times): the report's
        ``cycle_ms``."""
        median, p99 = self.quantile(0.5), self.quantile(0.99)
        return {
            "median": None if median is None else median * 1000,
            "p99": None if p99 is None else p99 * 1000,
            "max": self.max_s * 1000 if self.count else None,
        }


def _bin(seconds: float) -> int:
    """The histogram bin of a compute time: bin i ≥ 1 holds
    [MIN·(1+STEP)^(i−1), MIN·(1+STEP)^i); bin 0 everything below MIN."""
    if not seconds >= HISTOGRAM_MIN_S:  # also NaN
        return 0
    if seconds >= HISTOGRAM_MAX_S:  # also inf
        return HISTOGRAM_BINS - 1
    return min(int(math.log(seconds / HISTOGRAM_MIN_S) / _BIN_LOG) + 1, HISTOGRAM_BINS - 1)


class PeriodicTask:
    """The task's schedule, frames in (checked by the codec's receiver) and its monitor;
    ``poll(now)`` is called by a clock-driven loop (≥ 100 Hz). ``what`` names the task in log
    lines ("ESP", "FMU ECU")."""

    def __init__(
        self,
        bus: can.BusABC,
        codec: Codec,
        period_s: float = PERIOD_S,
        sync_on: str | None = None,
        what: str = "ESP",
    ) -> None:
        self.bus = bus
        self.codec = codec
        self.tx = codec.transmitter()
        self.rx = codec.receiver()
        self.period_s = period_s
        self.what = what
        self.cycles = 0
        self.overruns = 0
        """Deadline overruns: on the bus (``ESPMon_OverrunCount``) and in the summary."""
        self.cycle_times = CycleTimes()
        """Every cycle's measured (wall-clock) compute time, s."""
        self.wall_overruns = 0
        """Cycles whose measured compute time exceeded the period. In real time each is also a
        deadline overrun; in lockstep (:attr:`virtual_cost_s` set) it is not: the wall clock
        is not the task's clock there."""
        self.virtual_cost_s: float | None = None
        """None: the monitor reports the measured compute time (real time). A number: each
        cycle costs this much virtual time instead (lockstep: 0, the stepped clock stands still
        while a node computes); a cost above the period is a deadline overrun, in virtual time."""
        self._last_cost_s = 0.0
        self.sent: dict[str, int] = {}
        self.send_errors = 0
        self.fault: str | None = None
        self._next_cycle: float | None = None
        self._last_cycle: float | None = None
        self._sync_id = None if sync_on is None else codec.network.message(sync_on).frame_id
        self._sync_pending = False
        """A usable sync frame arrived since the last poll."""
        self._last_sync: float | None = None
        """``now`` of the poll that took the last sync frame."""
        self.missed_cycles = 0
        """Cycles that never ran: a gap between two cycle starts of more than two periods."""
        self.longest_gap_s = 0.0
        """The longest time between two cycle starts, s."""
        self._overrun_flag = False
        self._max_since_monitor = 0.0
        self.authenticator: SecOcSender | None = None
        """With ``--auth-key``: sends each secured PDU's authenticator right after it."""

    def poll(self, now: float) -> None:
        """Take pending frames; run the 10 ms cycle when it is due (or, with ``sync_on``, as
        soon as the sync message arrives)."""
        recv = self.bus.recv
        while (msg := recv(timeout=0.0)) is not None:
            self.on_frame(msg, now)
        synced, self._sync_pending = self._sync_pending, False
        if synced:
            self._last_sync = now
        if self._next_cycle is None:
            self._next_cycle = now
        if (
            synced
            and self._last_cycle is not None
            and now - self._last_cycle >= SYNC_MIN_GAP * (self.period_s)
        ):
            # the cycle follows its sensor frame; the time grid is only the fallback
            self._next_cycle = now
        if now + 1e-9 < self._next_cycle:
            return
        late = now - self._next_cycle
        behind = late  # against the grid, and against the last cycle (a stalled synced task)
        if self._last_cycle is not None:
            gap = now - self._last_cycle
            self.longest_gap_s = max(self.longest_gap_s, gap)
            behind = max(behind, gap - self.period_s)
        if behind > self.period_s:  # a whole period missed: the deadline has passed
            missed = int(behind // self.period_s)
            self.missed_cycles += missed
            self._count_overrun(now, missed, f"started {behind * 1000:.1f} ms late")
        if late > self.period_s:  # the grid skips the cycles that did not run
            self._next_cycle += self.period_s * int(late // self.period_s)
        self._next_cycle += self.period_s * (SYNC_FALLBACK if self._sync_id is not None else 1.0)
        self._last_cycle = now
        self.run_cycle(now)

    def next_deadline_s(self) -> float | None:
        """When the next sync frame is expected (one period after the last), s; None without
        ``sync_on`` or before the first. A real-time loop can be awake for it."""
        if self._last_sync is None:
            return None
        return self._last_sync + self.period_s

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Check one frame received at ``now`` (the next ``poll`` takes the rest and runs the
        cycle if this was the sync message). For loops that wait on the bus themselves."""
        status = self.rx.receive(msg, now)
        if (
            msg.arbitration_id == self._sync_id
            and not msg.is_extended_id
            and status is not None
            and status.usable
        ):
            self._sync_pending = True

    def run_cycle(self, now: float) -> None:
        """One cycle of the task (the subclass's)."""
        raise NotImplementedError

    def close(self) -> None:
        """Free what the task holds beyond its bus (an FMU ECU: its instance); idempotent."""

    def send(self, spec: MessageSpec, now: float, values: dict[str, float]) -> None:
        """Saturate ``values`` at the DBC range (in place), encode (counter and CRC) and send
        one frame; a refused send is counted, not raised."""
        msg = self.tx.encode(spec.name, saturate(spec, values), timestamp=now)
        try:
            self.bus.send(msg)
        except can.CanError:
            self.send_errors += 1
            return
        self.sent[spec.name] = self.sent.get(spec.name, 0) + 1
        if self.authenticator is not None:
            self._authenticate(msg, now)

    def _authenticate(self, msg: can.Message, now: float) -> None:
        """Send the authenticator of ``msg`` if it is a secured PDU."""
        assert self.authenticator is not None
        auth = self.authenticator.authenticate(msg.arbitration_id, msg.data)
        if auth is None:
            return
        frame = can.Message(
            arbitration_id=auth[0], data=auth[1], is_extended_id=False, timestamp=now
        )
        try:
            self.bus.send(frame)
        except can.CanError:
            self.send_errors += 1
            return
        name = self.authenticator.auth_name(msg.arbitration_id)
        self.sent[name] = self.sent.get(name, 0) + 1

    def cycle_done(self, now: float, elapsed: float) -> None:
        """Record a cycle that took ``elapsed`` s of (measured, wall-clock) compute time."""
        self.cycles += 1
        self.cycle_times.add(elapsed)
        if elapsed > self.period_s:
            self.wall_overruns += 1
        cost = elapsed if self.virtual_cost_s is None else self.virtual_cost_s
        self._last_cost_s = cost
        self._max_since_monitor = max(self._max_since_monitor, cost)
        if cost > self.period_s:
            self._count_overrun(now, 1, f"took {cost * 1000:.2f} ms")

    def monitor_values(self) -> dict[str, float]:
        """The ``ESP_Monitor`` signals since the last call (which starts a new interval): the
        measured compute time, or in lockstep the virtual one (:attr:`virtual_cost_s`)."""
        last = self._last_cost_s * 1000 if self.cycles else 0.0
        values: dict[str, float] = {
            "ESPMon_Overrun": int(self._overrun_flag),
            "ESPMon_OverrunCount": min(self.overruns, 65535),
            "ESPMon_CycleTimeMax": self._max_since_monitor * 1000,
            "ESPMon_CycleTimeLast": last,
        }
        self._overrun_flag = False
        self._max_since_monitor = 0.0
        return values

    def timing_summary(self) -> dict[str, object]:
        """Cycles, deadline overruns and the measured compute-time percentiles (ms, to within
        1 %; the max exact) for reports; ``wall_overruns``: cycles whose measured compute time
        exceeded the period (in lockstep not deadline overruns)."""
        return {
            "cycles": self.cycles,
            "deadline_overruns": self.overruns,
            "missed_cycles": self.missed_cycles,
            "longest_gap_ms": self.longest_gap_s * 1000,
            "cycle_ms": self.cycle_times.summary_ms(),
            "wall_overruns": self.wall_overruns,
        }

    def _count_overrun(self, now: float, count: int, why: str) -> None:
        before = self.overruns
        self.overruns += count
        self._overrun_flag = True
        if before == 0 or before // 100 != self.overruns // 100:  # the first, then every 100th
            log.warning(
                "%s cycle at t=%.3f s %s: %d deadline overrun(s) so far",
                self.what,
                now,
                why,
                self.overruns,
            )


def saturate(spec: MessageSpec, values: dict[str, float]) -> dict[str, float]:
    """An ECU's own output saturation at the DBC range, in place (before the strict encode)."""
    for sig in spec.signals:
        v = values[sig.name]
        if v < sig.minimum:
            values[sig.name] = sig.minimum
        elif v > sig.maximum:
            values[sig.name] = sig.maximum
    return values
