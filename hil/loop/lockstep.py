"""The one closed loop in the project: nodes on one in-process python-can bus, stepped clock.

Every frame still goes through the codec and python-can's ``virtual`` bus. At each tick the
nodes are polled in order (the plant first, then the ECU, then anything else), so a run is
deterministic: the same inputs and seeds give the same frames.
"""

from __future__ import annotations

import gc
import itertools
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Protocol

import can

from espsim.hil.loop.clock import SteppedClock

_channels = itertools.count()
YOUNG_COLLECTION_THRESHOLD = 10_000
"""Allocations between two young-generation collections while a lockstep loop runs (the
interpreter's default is 700); the old threshold is restored afterwards."""


class Node(Protocol):
    """Anything the runner can drive."""

    def poll(self, now: float) -> None: ...


def unique_channel(prefix: str = "espsim") -> str:
    """A virtual-bus channel name no other run in this process uses."""
    return f"{prefix}-{os.getpid()}-{next(_channels)}"


@contextmanager
def virtual_buses(
    count: int, channel: str | None = None, kind: str = "virtual"
) -> Iterator[list[can.BusABC]]:
    """``count`` buses on one channel, shut down afterwards: python-can ``virtual`` (frames
    deep-copied, timestamps preserved) or espsim's ``inproc`` (:mod:`~espsim.hil.bus.inproc`,
    no copies)."""
    name = channel or unique_channel()
    buses: list[can.BusABC] = []
    try:
        for _ in range(count):
            buses.append(open_lockstep_bus(name, kind))
        yield buses
    finally:
        for bus in buses:
            bus.shutdown()


def open_lockstep_bus(channel: str, kind: str = "virtual") -> can.BusABC:
    """One bus for a lockstep run."""
    if kind == "inproc":
        from espsim.hil.bus.inproc import InProcessBus

        return InProcessBus(channel)
    if kind == "virtual":
        return can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    raise ValueError(f"lockstep bus must be 'virtual' or 'inproc', not {kind!r}")


class LockstepRunner:
    """Polls ``nodes`` at every tick of a :class:`SteppedClock` (default 1 ms)."""

    def __init__(self, nodes: Sequence[Node], clock: SteppedClock | None = None) -> None:
        self.nodes = list(nodes)
        self.clock = clock or SteppedClock()
        self._frozen = False

    def run(
        self,
        duration_s: float,
        until: Callable[[float], bool] | None = None,
        on_tick: Callable[[float], None] | None = None,
    ) -> float:
        """Run ``duration_s`` simulated seconds (or until ``until(now)``); returns the end time."""
        clock = self.clock
        ticks = round(duration_s / clock.tick_s)
        if not self._frozen:  # once: a test that runs 1 ms at a time must not collect each time
            gc.collect()
            gc.freeze()  # the collector then skips everything made before the run: no long pauses
            self._frozen = True
        now = clock.now()
        threshold = gc.get_threshold()
        # the loop makes and drops small tuples by the million: collect the young generation
        # every YOUNG_COLLECTION_THRESHOLD allocations instead of 700 (0.9 % of its time)
        gc.set_threshold(max(threshold[0], YOUNG_COLLECTION_THRESHOLD), *threshold[1:])
        try:
            for node in self.nodes:
                node.poll(now)
            for _ in range(ticks):
                now = clock.advance()
                for node in self.nodes:
                    node.poll(now)
                if on_tick is not None:
                    on_tick(now)
                if until is not None and until(now):
                    break
        finally:
            gc.set_threshold(*threshold)
        return now
