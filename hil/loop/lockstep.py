"""The one closed loop in the project: nodes on one in-process python-can bus, stepped clock.

Every frame still goes through the codec and python-can's ``virtual`` bus. At each tick the
nodes are polled in order (the plant first, then the ECU, then anything else), so a run is
deterministic: the same inputs and seeds give the same frames. An ECU task among the nodes
(:class:`~espsim.ecu.task.PeriodicTask`) reports its compute time in virtual time
(:data:`LOCKSTEP_CYCLE_COST_S`), so its ``ESP_Monitor`` frames are the same in every run too;
what a cycle took on the wall clock goes to its summary only.

A lockstep run had one long cycle at the same simulated time in every run (issue 20:
t = 75.7 s of the sine with dwell, 11–22 ms, counted as a deadline overrun): with the young
threshold at :data:`YOUNG_COLLECTION_THRESHOLD` the interpreter first collected the middle
generation about 70 s into a run, inside whichever node allocated then (the ECU's cycle), and
that pass traversed every object made since the start and still alive: the recorder's queued
frames, some 55 000 ``can.Message`` objects and their tuples by then (measured: 97 ms at
t = 71.5 s pure Python, 149–320 ms at 69.6–73.9 s compiled, on a loaded machine; where it falls
moves with anything that allocates). The runner now collects the young and middle generations
itself every :data:`GC_EVERY_TICKS`, between two ticks (0.3–0.5 ms a pass), so the
interpreter's own passes never find more than a second's objects. (Turning the collector off
for the run instead, with the passes only between ticks, made two full quick-suite runs die of
a segmentation fault inside a later collection, cause not found; ``gc.freeze()`` is kept as it
was.)
"""

from __future__ import annotations

import gc
import itertools
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Protocol

import can

from espsim.ecu.task import PeriodicTask
from espsim.hil.loop.clock import SteppedClock

_channels = itertools.count()
YOUNG_COLLECTION_THRESHOLD = 10_000
"""Allocations between two young-generation collections while a lockstep loop runs (the
interpreter's default is 700); the old threshold is restored afterwards."""
GC_EVERY_TICKS = 1000
"""Ticks between two collections of the young and middle generations (``gc.collect(1)``) that
the runner makes itself, between two ticks (1 s of simulated time at 1 ms): the middle
generation never holds more than a second's objects, so the interpreter's own passes stay
short."""
LOCKSTEP_CYCLE_COST_S = 0.0
"""The compute time (s) an ECU task reports per cycle in lockstep: virtual time, which stands
still while a node computes."""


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
    """Polls ``nodes`` at every tick of a :class:`SteppedClock` (default 1 ms); an ECU task
    among them reports virtual compute time (:data:`LOCKSTEP_CYCLE_COST_S`) unless it was given
    another ``virtual_cost_s``."""

    def __init__(self, nodes: Sequence[Node], clock: SteppedClock | None = None) -> None:
        self.nodes = list(nodes)
        self.clock = clock or SteppedClock()
        for node in self.nodes:
            if isinstance(node, PeriodicTask) and node.virtual_cost_s is None:
                node.virtual_cost_s = LOCKSTEP_CYCLE_COST_S
        self._started = False
        self._ticks = 0
        """Ticks run so far (over every call of :meth:`run`): when to collect."""
        self.gc_every_ticks = GC_EVERY_TICKS

    def run(
        self,
        duration_s: float,
        until: Callable[[float], bool] | None = None,
        on_tick: Callable[[float], None] | None = None,
    ) -> float:
        """Run ``duration_s`` simulated seconds (or until ``until(now)``); returns the end time."""
        clock = self.clock
        ticks = round(duration_s / clock.tick_s)
        if not self._started:  # once: a test that runs 1 ms at a time must not collect each time
            gc.collect()
            gc.freeze()  # the collector then skips everything made before the run
            self._started = True
        now = clock.now()
        threshold = gc.get_threshold()
        # the loop makes and drops small tuples by the million: the interpreter's young
        # collections every YOUNG_COLLECTION_THRESHOLD allocations instead of 700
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
                self._ticks += 1
                if self._ticks % self.gc_every_ticks == 0:  # between ticks, not inside a poll
                    gc.collect(1)
                if until is not None and until(now):
                    break
        finally:
            gc.set_threshold(*threshold)
        return now
