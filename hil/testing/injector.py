"""The fault injector: applies :mod:`espsim.hil.testing.faults` on the way between plant and ECU.

A :class:`FaultInjector` is a :class:`~espsim.hil.bus.gateway.Gateway` rule (and a frame source
for a babbling node). It keeps each fault with what the fault has done so far
(:class:`ScheduledFault`: frames hit, the frozen value or counter), so the faults themselves stay
immutable.
"""

from __future__ import annotations

import functools
import random
from dataclasses import dataclass
from typing import Any, cast

import can

from espsim.dbc import Codec
from espsim.dbc.e2e import COUNTER_BYTE, COUNTER_MASK
from espsim.dbc.errors import UnknownMessageError
from espsim.dbc.raw import frame, with_bit_flipped, with_crc_corrupted
from espsim.hil.bus.gateway import apply_rules
from espsim.hil.testing.faults import (
    FAULTS,
    Babble,
    BitFlip,
    BusOff,
    CorruptCrc,
    Delay,
    Drop,
    Fault,
    FaultError,
    Freeze,
    FreezeCounter,
    Gain,
    MessageFault,
    Noise,
    Offset,
    SignalFault,
    StuckAt,
)

_KNOWN = tuple(FAULTS.values())


@dataclass(eq=False)
class ScheduledFault:
    """A fault as the injector holds it: the fault and what it has done so far."""

    fault: Fault
    frame_ids: frozenset[int] = frozenset()
    """The frame IDs it acts on (none for a babbling node: it acts on every higher ID)."""
    hits: int = 0
    """Frames it has acted on so far (dropped, delayed, rewritten, or lost to a babbler)."""
    held: float | None = None
    """:class:`Freeze`: the signal's value in the first faulted frame."""
    frozen_counter: int | None = None
    """:class:`FreezeCounter`, or ``counter="freeze"``: the counter repeated."""
    owed: float = 0.0
    """:class:`Babble`: the fraction of a frame due but not yet sent."""

    @property
    def kind(self) -> str:
        return self.fault.kind

    def active(self, now: float) -> bool:
        return self.fault.active(now, self.hits)


class FaultInjector:
    """Holds the scheduled faults; call it like a gateway rule."""

    def __init__(self, codec: Codec, seed: int = 0) -> None:
        self.codec = codec
        self.faults: list[ScheduledFault] = []
        self._rules: list[functools.partial[Any]] = []
        """One gateway rule per fault, made when it is added (not per frame)."""
        self._tx = codec.transmitter()
        self._rng = random.Random(seed)

    # -- scheduling ----------------------------------------------------------------------
    def add(self, fault: Fault) -> ScheduledFault:
        """Schedule ``fault``; its message, signal or node must be in the DBC."""
        __tracebackhide__ = True  # a user's mistake: the report shows their line
        if not isinstance(fault, _KNOWN):
            raise FaultError(
                f"not a fault the injector knows: {fault!r}; kinds: {', '.join(FAULTS)}"
            )
        scheduled = ScheduledFault(fault, self._frame_ids(fault))
        self.faults.append(scheduled)
        self._rules.append(functools.partial(self._fault_rule, scheduled))
        return scheduled

    def discard(self, scheduled: ScheduledFault) -> None:
        """Take a fault (as :meth:`add` returned it) off the schedule, e.g. once it is over."""
        index = self.faults.index(scheduled)
        del self.faults[index]
        del self._rules[index]

    def _frame_ids(self, fault: Fault) -> frozenset[int]:
        __tracebackhide__ = True
        if isinstance(fault, MessageFault):
            try:  # a clear error for a message not in the DBC, or a signal it lacks
                spec = self.codec.network.message(fault.message)
                if isinstance(fault, SignalFault):
                    spec.signal(fault.signal)
            except UnknownMessageError as exc:
                raise UnknownMessageError(f"{fault.kind} fault: {exc}") from None
            if isinstance(fault, BitFlip) and fault.bit >= 8 * spec.length:
                raise FaultError(
                    f"bit_flip fault: bit must be below {8 * spec.length} "
                    f"({fault.message} has {spec.length} bytes), got {fault.bit!r}"
                )
            return frozenset({spec.frame_id})
        if isinstance(fault, BusOff):
            return self.node_frame_ids(fault.node)
        return frozenset()

    def node_frame_ids(self, node: str) -> frozenset[int]:
        """Every frame ID the DBC says ``node`` sends."""
        __tracebackhide__ = True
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
        self, scheduled: ScheduledFault, msg: can.Message, now: float
    ) -> can.Message | tuple[can.Message, float] | None:
        """One fault as a gateway rule: frames it does not touch pass unchanged."""
        if not scheduled.active(now):
            return msg
        fault = scheduled.fault
        if isinstance(fault, Babble):
            if msg.arbitration_id > fault.frame_id:
                scheduled.hits += 1
                return None  # lost arbitration for as long as the babbler floods
            return msg
        if msg.arbitration_id not in scheduled.frame_ids:
            return msg
        scheduled.hits += 1
        return self._apply(scheduled, msg)

    def tick(self, now: float, dt: float) -> list[can.Message]:
        """Frames active faults create by themselves this tick (a babbling node)."""
        frames: list[can.Message] = []
        for scheduled in self.faults:
            fault = scheduled.fault
            if isinstance(fault, Babble) and scheduled.active(now):
                owed = scheduled.owed + fault.rate_hz * dt
                n = int(owed)
                scheduled.owed = owed - n
                frames.extend(frame(fault.frame_id, fault.data, now) for _ in range(n))
        return frames

    def _apply(
        self, scheduled: ScheduledFault, msg: can.Message
    ) -> can.Message | tuple[can.Message, float] | None:
        fault = scheduled.fault
        if isinstance(fault, (Drop, BusOff)):
            return None
        if isinstance(fault, Delay):
            return msg, float(fault.delay_s)
        if isinstance(fault, CorruptCrc):
            return with_crc_corrupted(msg)
        if isinstance(fault, BitFlip):
            return with_bit_flipped(msg, int(fault.bit))
        if isinstance(fault, FreezeCounter):
            if scheduled.frozen_counter is None:
                scheduled.frozen_counter = msg.data[COUNTER_BYTE] & COUNTER_MASK
            return self._reencode(msg, {}, scheduled.frozen_counter)
        assert isinstance(fault, SignalFault), fault  # add() takes only known kinds
        return self._signal_fault(scheduled, fault, msg)

    def _decoded(self, msg: can.Message) -> dict[str, float]:
        spec = self.codec.network.by_frame_id(msg.arbitration_id)
        assert spec is not None
        decoded = cast(
            "dict[str, float]", spec.cantools_message.decode(bytes(msg.data), decode_choices=False)
        )
        return {name: float(value) for name, value in decoded.items()}

    def _signal_fault(
        self, scheduled: ScheduledFault, fault: SignalFault, msg: can.Message
    ) -> can.Message:
        values = self._decoded(msg)
        old = values[fault.signal]
        if isinstance(fault, StuckAt):
            new = float(fault.value)
        elif isinstance(fault, Freeze):
            if scheduled.held is None:
                scheduled.held = old
            new = scheduled.held
        elif isinstance(fault, Offset):
            new = old + float(fault.offset)
        elif isinstance(fault, Gain):
            new = old * float(fault.gain)
        elif isinstance(fault, Noise):
            new = old + self._rng.gauss(0.0, float(fault.std))
        else:  # pragma: no cover - add() only accepts known kinds
            raise FaultError(f"no rule for the {fault.kind} fault")
        counter = None
        if fault.counter == "freeze":
            if scheduled.frozen_counter is None:
                scheduled.frozen_counter = msg.data[COUNTER_BYTE] & COUNTER_MASK
            counter = scheduled.frozen_counter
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
