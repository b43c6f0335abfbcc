"""Bounded pictures of long signals: a min/max envelope of fixed size and event windows.

:class:`Envelope` keeps at most ``capacity`` time buckets per signal (min, max and mean of
every sample in each); when the run outgrows them, neighbouring buckets merge in pairs and
the bucket width doubles, so an 8-hour run takes the same memory as a 10-minute one.
:class:`Windows` keeps the full-resolution samples around events (a ring of the last
``pre_s`` seconds, copied when an event happens, and the ``post_s`` seconds after it), for
at most ``first + last`` events (the first ones and the latest ones). Pure numpy, no I/O.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


class Envelope:
    """Min, max and mean of ``width`` signals in at most ``capacity`` buckets of time."""

    def __init__(self, width: int, capacity: int = 2048, bucket_s: float = 0.05) -> None:
        if capacity < 2 or capacity % 2:
            raise ValueError(f"capacity must be an even number >= 2, not {capacity!r}")
        self.width = width
        self.capacity = capacity
        self.bucket_s = bucket_s
        """s: the width of one bucket now (doubles at each merge)."""
        self.origin: float | None = None
        self._lo = np.full((capacity, width), np.inf)
        self._hi = np.full((capacity, width), -np.inf)
        self._sum = np.zeros((capacity, width))
        self._n = np.zeros(capacity)

    def add(self, times: np.ndarray, values: np.ndarray) -> None:
        """Samples at ``times`` (s, non-decreasing; shape (n,)), ``values`` of shape (n, width)."""
        if times.size == 0:
            return
        if self.origin is None:
            self.origin = float(times[0])
        index = np.floor((times - self.origin) / self.bucket_s).astype(np.int64)
        while index[-1] >= self.capacity:
            self._merge()
            index //= 2
        np.minimum.at(self._lo, index, values)
        np.maximum.at(self._hi, index, values)
        np.add.at(self._sum, index, values)
        np.add.at(self._n, index, 1.0)

    def _merge(self) -> None:
        half = self.capacity // 2
        for array, combine, empty in (
            (self._lo, np.minimum, np.inf),
            (self._hi, np.maximum, -np.inf),
            (self._sum, np.add, 0.0),
        ):
            array[:half] = combine(array[0::2], array[1::2])
            array[half:] = empty
        self._n[:half] = self._n[0::2] + self._n[1::2]
        self._n[half:] = 0.0
        self.bucket_s *= 2.0

    def series(self, column: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(bucket mid times, min, max, mean) of one signal, over the buckets with samples."""
        used = self._n > 0
        if self.origin is None or not used.any():
            empty = np.zeros(0)
            return empty, empty, empty, empty
        t = self.origin + (np.flatnonzero(used) + 0.5) * self.bucket_s
        n = self._n[used]
        return t, self._lo[used, column], self._hi[used, column], self._sum[used, column] / n


@dataclass
class Window:
    """The samples of every recorded message from ``start_s`` to ``end_s`` around one event."""

    at_s: float
    label: str
    start_s: float
    end_s: float
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = field(default_factory=dict)

    def add(self, message: str, times: np.ndarray, values: np.ndarray) -> None:
        keep = (times >= self.start_s) & (times <= self.end_s)
        if keep.any():
            self.parts.setdefault(message, []).append((times[keep], values[keep]))

    def samples(self, message: str) -> tuple[np.ndarray, np.ndarray]:
        """(times, values of shape (n, width)) of ``message`` in the window."""
        parts = self.parts.get(message, [])
        if not parts:
            return np.zeros(0), np.zeros((0, 0))
        return np.concatenate([t for t, _ in parts]), np.concatenate([v for _, v in parts])


class Windows:
    """Full-resolution windows of ``pre_s`` before and ``post_s`` after each event; the
    ``first`` events' and the ``last`` latest ones' are kept, the others only counted."""

    def __init__(
        self, pre_s: float = 2.0, post_s: float = 4.0, first: int = 8, last: int = 8
    ) -> None:
        self.pre_s, self.post_s = pre_s, post_s
        self.first: list[Window] = []
        self.latest: deque[Window] = deque(maxlen=last)
        self._first_max = first
        self.events = 0
        """Events seen (kept or not)."""
        self._open: list[Window] = []
        self._recent: dict[str, deque[tuple[np.ndarray, np.ndarray]]] = {}

    def add(self, message: str, times: np.ndarray, values: np.ndarray) -> None:
        """A chunk of one message's samples (in time order)."""
        ring = self._recent.setdefault(message, deque())
        ring.append((times, values))
        horizon = float(times[-1]) - self.pre_s
        while len(ring) > 1 and float(ring[0][0][-1]) < horizon:
            ring.popleft()
        for window in self._open:
            window.add(message, times, values)

    def mark(self, at_s: float, label: str) -> None:
        """An event at ``at_s``: a window opens with what the ring holds."""
        self.events += 1
        window = Window(at_s, label, at_s - self.pre_s, at_s + self.post_s)
        for message, ring in self._recent.items():
            for times, values in ring:
                window.add(message, times, values)
        self._open.append(window)
        if len(self.first) < self._first_max:
            self.first.append(window)
        else:
            self.latest.append(window)

    def close_until(self, now: float) -> None:
        """Stop filling the windows that ended before ``now``."""
        self._open = [w for w in self._open if w.end_s >= now]

    def kept(self) -> list[Window]:
        """The kept windows, in time order."""
        return [*self.first, *self.latest]
