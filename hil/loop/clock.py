"""Clocks that drive nodes: a stepped one for lockstep runs, a real-time one for processes."""

from __future__ import annotations

import time


class SteppedClock:
    """Simulated time that moves only when told to; integer ticks, so no drift."""

    def __init__(self, tick_s: float = 0.001) -> None:
        if not tick_s > 0:
            raise ValueError(f"tick must be > 0 s, got {tick_s!r}")
        self.tick_s = tick_s
        self.ticks = 0

    def now(self) -> float:
        """Seconds since the start."""
        return self.ticks * self.tick_s

    def advance(self, ticks: int = 1) -> float:
        """Move on by ``ticks`` ticks; returns the new time."""
        self.ticks += ticks
        return self.now()


class RealTimeClock:
    """Wall-clock time (monotonic) since the clock was made, with sleeping to a deadline."""

    def __init__(self) -> None:
        self._start = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._start

    def sleep_until(self, t: float, spin_s: float = 0.0) -> float:
        """Sleep until ``now() >= t`` (the last ``spin_s`` busy-waiting); returns how late it
        woke, s (never negative)."""
        delay = t - spin_s - self.now()
        if delay > 0:
            time.sleep(delay)
        while self.now() < t:
            pass
        return max(0.0, self.now() - t)
