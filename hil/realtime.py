"""Running nodes in real time in their own process: a 1 ms loop, clean stops on signals."""

from __future__ import annotations

import gc
import json
import signal
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import can

from .clock import RealTimeClock
from .lockstep import Node

TICK_S = 0.001


def stop_on_signals() -> threading.Event:
    """An event set by SIGTERM or SIGINT, so a node loop ends cleanly and writes its outputs."""
    stop = threading.Event()

    def handler(signum: int, frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop


class FrameTaker(Protocol):
    """A node that can be handed a frame its loop received (see ``wake_on``)."""

    def on_frame(self, msg: can.Message, now: float) -> None: ...


def run_realtime(
    nodes: Sequence[Node],
    until_s: float | None,
    stop: threading.Event,
    clock: RealTimeClock | None = None,
    tick_s: float = TICK_S,
    wake_on: tuple[can.BusABC, FrameTaker] | None = None,
) -> float:
    """Poll ``nodes`` every ``tick_s`` of ``clock`` until ``until_s`` (clock time) or ``stop``;
    returns the clock time. Late ticks are not repeated: the nodes catch up from the clock.

    With ``wake_on = (bus, node)`` the loop waits between ticks in ``bus.recv`` instead of
    sleeping: a frame that arrives is handed to ``node.on_frame`` and the nodes are polled at
    once, so a frame-triggered task starts when its frame arrives, not at the next tick.
    """
    gc.collect()
    gc.freeze()  # what exists now is never scanned again: shorter collector pauses
    clock = clock or RealTimeClock()
    next_tick = clock.now()
    while not stop.is_set():
        now = clock.now()
        if until_s is not None and now >= until_s:
            break
        for node in nodes:
            node.poll(now)
        if now >= next_tick:
            next_tick = (int(now / tick_s) + 1) * tick_s
        if wake_on is None:
            clock.sleep_until(next_tick)
            continue
        bus, taker = wake_on
        delay = next_tick - clock.now()
        if delay > 0.0:
            msg = bus.recv(timeout=delay)
            if msg is not None:
                taker.on_frame(msg, clock.now())
    return now


def write_json(path: Path | None, data: dict[str, Any]) -> None:
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data, indent=2, default=str) + "\n")


def announce(text: str) -> None:
    """One line on stdout that a supervising process waits for."""
    print(text, flush=True)
