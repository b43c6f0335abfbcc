"""The one closed loop in the project: nodes on one in-process python-can bus, stepped clock.

Every frame still goes through the codec and python-can's ``virtual`` bus. At each tick the
nodes are polled in order (the plant first, then the ECU, then anything else), so a run is
deterministic: the same inputs and seeds give the same frames. An ECU task among the nodes
(:class:`~espsim.ecu.task.PeriodicTask`) reports its compute time in virtual time
(:data:`LOCKSTEP_CYCLE_COST_S`), so its ``ESP_Monitor`` frames are the same in every run too;
what a cycle took on the wall clock goes to its summary only.

The cyclic garbage collector is the runner's own while it runs: it is off, and the runner
collects the young generations itself between two ticks, every :data:`GC_EVERY_TICKS`. With
the interpreter's collector on, a run had one long cycle at the same simulated time in every
run (issue 20: t = 75.7 s of the sine with dwell, 11–22 ms, counted as a deadline overrun):
the first collection of the middle generation after the start, about 70 s in (each young
collection came every 10 000 allocations, the middle one every 10th), ran inside the ECU's
cycle and traversed every object made since the run started and still alive: the recorder's
queued frames, some 55 000 ``can.Message`` objects and their tuples by then (measured: 97 ms
at t = 71.5 s pure Python, 149–320 ms at 69.6–73.9 s compiled, on a loaded machine; where it
falls moves with anything that allocates). Collected every second, the young generations never
hold more than a second's objects (0.3–0.5 ms a pass), and no pass falls inside a node's poll;
a full collection every :data:`GC_FULL_EVERY_TICKS` frees what outlived a young pass.
(``gc.freeze()``, which the runner used to call once and never undo, is gone: nothing is
frozen.)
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
GC_EVERY_TICKS = 1000
"""Ticks between two collections of the young generations (``gc.collect(1)``) while a lockstep
loop runs (1 s of simulated time at 1 ms): the interpreter's own collector is off meanwhile and
on again afterwards. (The loop makes no cyclic garbage: the passes of a 30 s run collected 0
objects.)"""
GC_FULL_EVERY_TICKS = 600 * GC_EVERY_TICKS
"""Ticks between two full collections (``gc.collect(2)``, 10 min simulated, instead of a young
one): garbage that outlived a young pass is freed in a long run too."""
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
        self.gc_full_every_ticks = GC_FULL_EVERY_TICKS
        """A multiple of :attr:`gc_every_ticks`."""

    def run(
        self,
        duration_s: float,
        until: Callable[[float], bool] | None = None,
        on_tick: Callable[[float], None] | None = None,
    ) -> float:
        """Run ``duration_s`` simulated seconds (or until ``until(now)``); returns the end time."""
        clock = self.clock
        ticks = round(duration_s / clock.tick_s)
        if not self._started:  # once: what was made before the clock starts, to the old generation
            gc.collect(1)
            self._started = True
        now = clock.now()
        enabled = gc.isenabled()
        gc.disable()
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
                    gc.collect(2 if self._ticks % self.gc_full_every_ticks == 0 else 1)
                if until is not None and until(now):
                    break
        finally:
            if enabled:
                gc.enable()
        return now
