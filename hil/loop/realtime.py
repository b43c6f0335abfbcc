"""Running nodes in real time in their own process: a 1 ms loop, clean stops on signals."""

from __future__ import annotations

import gc
import json
import signal
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import can

from espsim.hil.bus.liveness import BusWatch
from espsim.hil.bus.opening import OneWrite
from espsim.hil.loop.clock import RealTimeClock
from espsim.hil.loop.lockstep import Node

TICK_S = 0.001


def stop_on_signals() -> threading.Event:
    """An event set by SIGTERM or SIGINT, so a node loop ends cleanly and writes its outputs."""
    stop = threading.Event()

    def handler(signum: int, frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop


SPIN_S = 0.0003
"""s: how long before a deadline a loop stops sleeping and spins (a sleeping vCPU of a virtual
machine can wake milliseconds late; a spinning one does not)."""
SPIN_GRACE_S = 0.0015
"""s: how long after an expected frame a waiting loop keeps spinning for it."""


class FrameTaker(Protocol):
    """A node that can be handed a frame its loop received (see ``wake_on``)."""

    def on_frame(self, msg: can.Message, now: float) -> None: ...


def deadline_sources(nodes: Sequence[Node]) -> list[Callable[[], float | None]]:
    """The ``next_deadline_s`` methods of the nodes that have one."""
    return [m for node in nodes if (m := getattr(node, "next_deadline_s", None)) is not None]


def next_deadline(sources: Sequence[Callable[[], float | None]]) -> float | None:
    """The earliest deadline the sources report (clock time, s), None if none has one."""
    return min((t for source in sources if (t := source()) is not None), default=None)


def run_realtime(
    nodes: Sequence[Node],
    until_s: float | None,
    stop: threading.Event,
    clock: RealTimeClock | None = None,
    tick_s: float = TICK_S,
    wake_on: tuple[can.BusABC, FrameTaker] | None = None,
    spin: bool = True,
    bus: can.BusABC | None = None,
    watch: can.BusABC | None = None,
) -> float:
    """Poll ``nodes`` every ``tick_s`` of ``clock`` until ``until_s`` (clock time) or ``stop``;
    returns the clock time. Late ticks are not repeated: the nodes catch up from the clock.

    With ``wake_on = (bus, node)`` the loop waits between ticks in ``bus.recv`` instead of
    sleeping: a frame that arrives is handed to ``node.on_frame`` and the nodes are polled at
    once, so a frame-triggered task starts when its frame arrives, not at the next tick.

    With ``spin`` the loop busy-waits the last ``SPIN_S`` before a node's deadline (a node's
    ``next_deadline_s()``: a frame to send, an expected frame to take), and with ``wake_on``
    until ``SPIN_GRACE_S`` after it, so timed frames do not inherit the scheduler's wake-up
    latency. It costs about 0.3–2 ms of CPU per deadline.

    With ``bus`` the frames the nodes send in one poll leave ``bus`` in one write
    (:class:`~espsim.hil.bus.opening.OneWrite`): the ECU's status frames then leave with its brake
    request instead of after the bus server has handled it. (Not for the plant: its IMU frame, which
    starts the ECU's task, would then wait for the other sensor frames.)

    With ``watch`` the loop ends with :class:`~espsim.hil.bus.liveness.BusLostError` when that
    bus goes away (the server closed the connection; a send that fails on a broken
    connection), checked before every poll.
    """
    gc.collect()
    gc.freeze()  # what exists now is never scanned again: shorter collector pauses
    clock = clock or RealTimeClock()
    now = next_tick = clock.now()
    sources = deadline_sources(nodes) if spin else []
    batch = OneWrite(bus) if bus is not None else None
    if batch is not None and not batch.active:
        batch = None
    watcher = BusWatch(watch) if watch is not None else None
    while not stop.is_set():
        now = clock.now()
        if until_s is not None and now >= until_s:
            break
        if batch is not None:
            batch.begin()
        if watcher is not None:
            watcher.check(now)
        try:
            for node in nodes:
                node.poll(now)
        except (ConnectionError, can.CanError) as exc:  # a send or receive on a lost bus
            raise _explained(watcher, exc) from None
        finally:
            if batch is not None:
                batch.end()
        if now >= next_tick:
            next_tick = (int(now / tick_s) + 1) * tick_s
        due = next_deadline(sources)
        if wake_on is None:
            precise = due is not None and due <= next_tick + 1e-9
            clock.sleep_until(next_tick, SPIN_S if precise else 0.0)
            continue
        wake_bus, taker = wake_on
        now = clock.now()
        spin_from = spin_until = next_tick
        if due is not None and now <= due + SPIN_GRACE_S:  # a frame is expected about now
            spin_from = min(next_tick, max(now, due - SPIN_S))
            spin_until = min(next_tick, due + SPIN_GRACE_S)
        msg = None
        try:
            if spin_from > now:
                msg = wake_bus.recv(timeout=spin_from - now)
            while msg is None and clock.now() < spin_until:
                msg = wake_bus.recv(timeout=0.0)
        except (ConnectionError, can.CanError) as exc:  # the wake-up bus lost while waiting
            raise _explained(watcher, exc) from None
        if msg is not None:
            taker.on_frame(msg, clock.now())
    return now


def _explained(watcher: BusWatch | None, exc: Exception) -> Exception:
    """The :class:`BusLostError` behind a failed send or receive, else ``exc`` itself."""
    gone = watcher.explain(exc) if watcher is not None else None
    return exc if gone is None else gone


def write_json(path: Path | None, data: dict[str, Any]) -> None:
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data, indent=2, default=str) + "\n")


def announce(text: str) -> None:
    """One line on stdout that a supervising process waits for."""
    print(text, flush=True)
