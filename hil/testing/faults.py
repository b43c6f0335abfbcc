"""Time-scheduled fault injection on the way between the plant and the ECU.

A :class:`FaultInjector` is a :class:`~espsim.hil.bus.gateway.Gateway` rule. Each fault acts on one
message (or one signal of it, or one sending node) from ``start_s`` for ``duration_s`` seconds
or ``count`` frames, and is undone afterwards. The vocabulary follows CANoe's interaction layer
where it fits: ``value`` (stuck at), ``freeze`` (stuck at the last value), ``offset``, ``gain``,
``random`` (noise); for the counter, ``continue`` (a correct counter) or ``freeze`` (the last
valid counter repeated).
"""

from __future__ import annotations

import functools
import random
from dataclasses import dataclass, field
from typing import Any, cast

import can

from espsim.dbc import Codec
from espsim.dbc.e2e import COUNTER_BYTE, COUNTER_MASK
from espsim.dbc.raw import frame, with_bit_flipped, with_crc_corrupted
from espsim.hil.bus.gateway import apply_rules


@dataclass
class Fault:
    """One scheduled fault. ``apply`` gets the frame and the time; returns the frame to
    forward, None to drop it, or a (frame, delay_s) pair to hold it back."""

    kind: str
    message: str | None
    start_s: float
    duration_s: float | None = None
    count: int | None = None
    signal: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    hits: int = 0
    frame_ids: frozenset[int] = frozenset()

    def active(self, now: float) -> bool:
        if now < self.start_s:
            return False
        if self.duration_s is not None and now >= self.start_s + self.duration_s:
            return False
        return not (self.count is not None and self.hits >= self.count)


class FaultInjector:
    """Holds the scheduled faults; call it like a gateway rule."""

    def __init__(self, codec: Codec, seed: int = 0) -> None:
        self.codec = codec
        self.faults: list[Fault] = []
        self._rules: list[functools.partial[Any]] = []
        """One gateway rule per fault, made when it is added (not per frame)."""
        self._tx = codec.transmitter()
        self._rng = random.Random(seed)
        self._frozen: dict[int, dict[str, Any]] = {}

    # -- scheduling ----------------------------------------------------------------------
    def add(self, fault: Fault) -> Fault:
        if fault.kind not in KINDS:
            raise ValueError(f"unknown fault {fault.kind!r}; kinds: {', '.join(KINDS)}")
        if fault.message is not None:
            spec = self.codec.network.message(fault.message)
            if fault.signal is not None:
                spec.signal(fault.signal)  # a clear error for a signal the message lacks
            fault.frame_ids = frozenset({spec.frame_id})
        elif fault.kind == "bus_off":
            fault.frame_ids = self.node_frame_ids(str(fault.params["node"]))
        if fault.duration_s is not None and not fault.duration_s > 0:
            raise ValueError(f"duration must be > 0 s, got {fault.duration_s!r}")
        if fault.count is not None and fault.count < 1:
            raise ValueError(f"count must be >= 1, got {fault.count!r}")
        self.faults.append(fault)
        self._rules.append(functools.partial(self._fault_rule, fault))
        return fault

    def node_frame_ids(self, node: str) -> frozenset[int]:
        """Every frame ID the DBC says ``node`` sends."""
        ids = frozenset(s.frame_id for s in self.codec.network.messages if node in s.senders)
        if not ids:
            nodes = sorted({n for s in self.codec.network.messages for n in s.senders})
            raise ValueError(f"no messages are sent by node {node!r}; senders: {nodes}")
        return ids

    # -- the rule ------------------------------------------------------------------------
    def __call__(self, msg: can.Message, now: float) -> can.Message | tuple[Any, float] | None:
        out, delay = apply_rules(self._rules, msg, now)
        if out is not None and delay > 0:
            return out, delay
        return out

    def _fault_rule(
        self, fault: Fault, msg: can.Message, now: float
    ) -> can.Message | tuple[can.Message, float] | None:
        """One fault as a gateway rule: frames it does not touch pass unchanged."""
        if not fault.active(now):
            return msg
        if fault.kind == "babble":
            if msg.arbitration_id > fault.params["frame_id"]:
                fault.hits += 1
                return None  # lost arbitration for as long as the babbler floods
            return msg
        if msg.arbitration_id not in fault.frame_ids:
            return msg
        fault.hits += 1
        return self._apply(fault, msg, now)

    def tick(self, now: float, dt: float) -> list[can.Message]:
        """Frames active faults create by themselves this tick (a babbling node)."""
        frames: list[can.Message] = []
        for fault in self.faults:
            if fault.kind == "babble" and fault.active(now):
                rate = fault.params["rate_hz"]
                owed = fault.params.get("owed", 0.0) + rate * dt
                n = int(owed)
                fault.params["owed"] = owed - n
                payload = fault.params["data"]
                frames.extend(frame(fault.params["frame_id"], payload, now) for _ in range(n))
        return frames

    def _apply(
        self, fault: Fault, msg: can.Message, now: float
    ) -> can.Message | tuple[can.Message, float] | None:
        kind = fault.kind
        if kind in ("drop", "bus_off"):
            return None
        if kind == "delay":
            return msg, float(fault.params["delay_s"])
        if kind == "corrupt_crc":
            return with_crc_corrupted(msg)
        if kind == "bit_flip":
            return with_bit_flipped(msg, int(fault.params["bit"]))
        if kind == "freeze_counter":
            counter = fault.params.setdefault("counter", msg.data[COUNTER_BYTE] & COUNTER_MASK)
            return self._reencode(msg, {}, counter)
        return self._signal_fault(fault, msg, now)

    def _decoded(self, msg: can.Message) -> dict[str, float]:
        spec = self.codec.network.by_frame_id(msg.arbitration_id)
        assert spec is not None
        decoded = cast(
            "dict[str, float]", spec.cantools_message.decode(bytes(msg.data), decode_choices=False)
        )
        return {name: float(value) for name, value in decoded.items()}

    def _signal_fault(self, fault: Fault, msg: can.Message, now: float) -> can.Message:
        assert fault.signal is not None
        values = self._decoded(msg)
        old = values[fault.signal]
        p = fault.params
        if fault.kind == "value":
            new = float(p["value"])
        elif fault.kind == "freeze":
            new = float(p.setdefault("held", old))
        elif fault.kind == "offset":
            new = old + float(p["offset"])
        elif fault.kind == "gain":
            new = old * float(p["gain"])
        elif fault.kind == "random":
            new = old + self._rng.gauss(0.0, float(p["std"]))
        else:  # pragma: no cover - add() only accepts known kinds
            raise ValueError(f"unknown fault kind {fault.kind!r}")
        counter = None
        if p.get("counter", "continue") == "freeze":
            counter = p.setdefault("frozen_counter", msg.data[COUNTER_BYTE] & COUNTER_MASK)
        return self._reencode(msg, {fault.signal: new}, counter, values)

    def _reencode(
        self,
        msg: can.Message,
        changes: dict[str, float],
        counter: int | None,
        values: dict[str, float] | None = None,
    ) -> can.Message:
        """The frame with ``changes``, the original (or a frozen) counter and a valid CRC;
        ``values`` are the frame's decoded values when the caller has them already."""
        spec = self.codec.network.by_frame_id(msg.arbitration_id)
        assert spec is not None
        if values is None:
            values = self._decoded(msg)
        for name, value in changes.items():  # what the signal's bits can carry, no more
            sig = spec.signal(name)
            low, high = sorted((sig.to_physical(sig.raw_min), sig.to_physical(sig.raw_max)))
            values[name] = min(max(value, low), high)
        payload = {s.name: values[s.name] for s in spec.signals}
        own = msg.data[COUNTER_BYTE] & COUNTER_MASK if counter is None else counter
        out = self._tx.encode_raw(spec.name, payload, counter=own, timestamp=msg.timestamp)
        out.channel = msg.channel
        return out


KINDS = (
    "drop",
    "delay",
    "freeze_counter",
    "corrupt_crc",
    "bit_flip",
    "value",
    "freeze",
    "offset",
    "gain",
    "random",
    "babble",
    "bus_off",
)
