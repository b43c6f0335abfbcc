"""A gateway node between two buses: forwards every frame, through optional rules.

Plant and ECU sit on separate channels with a gateway between them, so a test (or the fault
injector) can drop, hold back or rewrite traffic on the way, like a real gateway or CANoe's
interaction layer, without touching either node. A rule may also hold a frame back: it then
returns ``(frame, delay_s)`` and the gateway sends it that much later.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import can

Rule = Callable[[can.Message, float], Any]
"""Gets each frame and the time; returns the frame to forward (the same or another), None to
drop it, or ``(frame, delay_s)`` to send it later."""
Source = Callable[[float, float], list[can.Message]]
"""Called every poll with (now, seconds since the last poll); returns frames to send."""


class Gateway:
    """Forwards ``a → b`` through ``rules_ab`` and ``b → a`` through ``rules_ba``."""

    def __init__(
        self,
        a: can.BusABC,
        b: can.BusABC,
        rules_ab: Sequence[Rule] = (),
        rules_ba: Sequence[Rule] = (),
    ) -> None:
        self.a, self.b = a, b
        self.rules_ab = list(rules_ab)
        self.rules_ba = list(rules_ba)
        self.sources_b: list[Source] = []
        """Frames made up on the way, sent on the ``b`` side (e.g. a babbling node)."""
        self._held: list[tuple[float, int, can.Message, can.BusABC]] = []
        self._seq = itertools.count()
        self._last: float | None = None

    def poll(self, now: float) -> None:
        self._forward(self.a, self.b, self.rules_ab, now)
        self._forward(self.b, self.a, self.rules_ba, now)
        while self._held and self._held[0][0] <= now + 1e-9:
            _, _, msg, dst = heapq.heappop(self._held)
            dst.send(msg)
        dt = 0.0 if self._last is None else now - self._last
        self._last = now
        for source in self.sources_b:
            for msg in source(now, dt):
                self.b.send(msg)

    def _forward(self, src: can.BusABC, dst: can.BusABC, rules: list[Rule], now: float) -> None:
        while (msg := src.recv(timeout=0.0)) is not None:
            out, delay = apply_rules(rules, msg, now)
            if out is None:
                continue
            if delay > 0:
                heapq.heappush(self._held, (now + delay, next(self._seq), out, dst))
            else:
                dst.send(out)


def apply_rules(
    rules: Iterable[Rule], msg: can.Message, now: float
) -> tuple[can.Message | None, float]:
    """Pass ``msg`` through ``rules`` in turn: (the frame to send or None to drop it, the total
    delay in s). A rule that drops the frame ends the chain."""
    out: can.Message = msg
    delay = 0.0
    for rule in rules:
        result = rule(out, now)
        if result is None:
            return None, 0.0
        if isinstance(result, tuple):
            out, extra = result
            delay += extra
        else:
            out = result
    return out, delay
