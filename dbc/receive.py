"""Receive side of the codec: per-message state and E2E checks, in the spirit of opendbc's
``CANParser`` and the AUTOSAR E2E receiver.

Time is always passed in (``now``, seconds on any monotonic clock the caller chooses); nothing
here reads a wall clock, so a test can step time exactly. A frame that fails a check is counted
and its data discarded; :meth:`Receiver.receive` never raises for any frame content.
"""

from __future__ import annotations

import enum
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import cast

import can
from cantools.database.errors import DecodeError

from espsim.dbc.e2e import COUNTER_BYTE, COUNTER_MASK, CounterCheck
from espsim.dbc.errors import UnknownMessageError
from espsim.dbc.spec import EXTENDED_FLAG, MessageSpec, Network, frame_key


class MessageStatus(enum.Enum):
    """Status of a message at the receiver (and the verdict on each received frame)."""

    NO_DATA = "no data"
    """Nothing accepted yet."""
    OK = "ok"
    """Last frame passed every check; counter advanced by one."""
    LOST_FRAMES = "lost frames"
    """Last frame passed, but its counter jumped by 2..MaxDeltaCounter: data used, loss counted."""
    TIMEOUT = "timeout"
    """No frame of this message for longer than its timeout."""
    WRONG_CRC = "wrong crc"
    WRONG_DLC = "wrong dlc"
    REPEATED = "repeated counter"
    WRONG_SEQUENCE = "wrong sequence"
    """Counter jumped beyond MaxDeltaCounter: data discarded, counter resynchronised."""
    OUT_OF_RANGE = "out of range"
    """Frame authentic and in sequence, but a signal decodes outside its DBC range."""

    __hash__ = object.__hash__  # members are singletons; Enum's own hash is Python code

    @property
    def usable(self) -> bool:
        """True when the message's last values may be used."""
        return self in _USABLE


_USABLE = frozenset({MessageStatus.OK, MessageStatus.LOST_FRAMES})
_SYNCED = frozenset(
    {
        MessageStatus.OK,
        MessageStatus.LOST_FRAMES,
        MessageStatus.REPEATED,
        MessageStatus.WRONG_SEQUENCE,
        MessageStatus.OUT_OF_RANGE,
        MessageStatus.WRONG_CRC,
        MessageStatus.WRONG_DLC,
    }
)


def _zero_counts() -> dict[MessageStatus, int]:
    return dict.fromkeys(MessageStatus, 0)


@dataclass(slots=True)
class MessageState:
    """What the receiver knows about one message."""

    spec: MessageSpec
    timeout_s: float | None
    status: MessageStatus = MessageStatus.NO_DATA
    values: dict[str, float] = field(default_factory=dict)
    """Last accepted physical values (including the E2E counter and CRC signals)."""
    timestamp: float | None = None
    """``now`` of the last accepted frame."""
    last_frame_time: float | None = None
    """``now`` of the last frame with this ID, accepted or not."""
    counter: int | None = None
    """Last accepted alive counter."""
    lost_frames: int = 0
    """Frames inferred lost from counter jumps."""
    counts: dict[MessageStatus, int] = field(default_factory=_zero_counts)
    """Frames per verdict; TIMEOUT counts timeout events."""

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def usable(self) -> bool:
        """True while the status allows the values to be used."""
        return self.status in _USABLE

    def age(self, now: float) -> float | None:
        """Seconds since the last accepted frame, or None before the first."""
        return None if self.timestamp is None else now - self.timestamp

    def __getitem__(self, signal: str) -> float:
        return self.values[signal]


class Receiver:
    """Checks and decodes every received frame; keeps a :class:`MessageState` per message.

    ``timeouts`` overrides the default timeout (3 cycle times) per message name, in seconds.
    """

    def __init__(self, network: Network, timeouts: Mapping[str, float] | None = None) -> None:
        self.network = network
        overrides = dict(timeouts or {})
        for name, value in overrides.items():
            network.message(name)
            if not value > 0:
                raise ValueError(f"timeout for {name} must be > 0 s, got {value!r}")
        self._states: dict[str, MessageState] = {}
        self._by_id: dict[int, MessageState] = {}
        for spec in network.messages:
            state = MessageState(spec, overrides.get(spec.name, spec.default_timeout_s))
            self._states[spec.name] = state
            self._by_id[frame_key(spec.frame_id, spec.is_extended)] = state
        self.unknown_frames: dict[int, int] = {}
        """Frames with an identifier the network does not define (or an extended ID), by ID."""
        self.error_frames = 0
        self.remote_frames = 0

    # -- access -----------------------------------------------------------------------------
    def __getitem__(self, name: str) -> MessageState:
        try:
            return self._states[name]
        except KeyError:
            raise UnknownMessageError(
                f"unknown message {name!r}; the network has {', '.join(self._states)}"
            ) from None

    def __iter__(self) -> Iterator[MessageState]:
        return iter(self._states.values())

    def value(self, message: str, signal: str) -> float:
        """Last accepted physical value of ``message.signal``."""
        state = self[message]
        try:
            return state.values[signal]
        except KeyError:
            state.spec.signal(signal)  # raises for a signal the message does not have
            raise LookupError(f"{message}.{signal}: no data accepted yet") from None

    # -- the hot path -----------------------------------------------------------------------
    def receive(self, msg: can.Message, now: float) -> MessageStatus | None:
        """Check and decode one frame received at ``now``; returns its verdict.

        Returns None (and counts it) for error frames, remote frames and unknown identifiers.
        """
        if msg.is_error_frame:
            self.error_frames += 1
            return None
        if msg.is_remote_frame:
            self.remote_frames += 1
            return None
        key = msg.arbitration_id
        if msg.is_extended_id:
            key |= EXTENDED_FLAG
        state = self._by_id.get(key)
        if state is None:
            key = msg.arbitration_id
            self.unknown_frames[key] = self.unknown_frames.get(key, 0) + 1
            return None
        return self._check(state, msg.data, msg.dlc, now)

    def _check(self, state: MessageState, data: bytearray, dlc: int, now: float) -> MessageStatus:
        spec = state.spec
        previous = state.status
        state.last_frame_time = now
        if dlc != spec.length or len(data) != spec.length:
            return self._reject(state, MessageStatus.WRONG_DLC)
        e2e = spec.e2e
        lost = 0  # frames the counter says were lost before this one
        if e2e is not None:
            if e2e.crc(data) != data[0]:
                return self._reject(state, MessageStatus.WRONG_CRC)
            counter = data[COUNTER_BYTE] & COUNTER_MASK
            last = state.counter
            state.counter = counter
            if last is not None and previous in _SYNCED:
                check, delta = e2e.check_counter(counter, last)
                if check is CounterCheck.REPEATED:
                    return self._reject(state, MessageStatus.REPEATED)
                if check is CounterCheck.WRONG_SEQUENCE:
                    return self._reject(state, MessageStatus.WRONG_SEQUENCE)
                lost = delta - 1
        try:  # raw values from cantools, scaled here as cantools scales (a third of its cost)
            raw = spec.cantools_message.decode_simple(data, False, False)  # type: ignore[arg-type]
        except (DecodeError, ValueError):  # cannot happen at the right length; never propagate
            return self._reject(state, MessageStatus.WRONG_DLC)
        values = spec.scale_in_place(cast("dict[str, int]", raw))
        for signal, low, high, named in spec.decode_checks:
            value = values[signal]
            if (value < low or value > high) and value not in named:
                return self._reject(state, MessageStatus.OUT_OF_RANGE)
        status = MessageStatus.OK
        if lost:
            status = MessageStatus.LOST_FRAMES
            state.lost_frames += lost
        state.values = values
        state.timestamp = now
        state.status = status
        state.counts[status] += 1
        return status

    @staticmethod
    def _reject(state: MessageState, status: MessageStatus) -> MessageStatus:
        state.status = status
        state.counts[status] += 1
        return status

    # -- time -------------------------------------------------------------------------------
    def update(self, now: float) -> list[MessageState]:
        """Apply timeouts at ``now``; returns the messages that timed out just now.

        A message times out when no frame with its ID arrived for more than its timeout.
        The next frame after a timeout resynchronises the counter and counts as OK.
        """
        expired = []
        for state in self._states.values():
            timeout = state.timeout_s
            if (
                timeout is not None
                and state.last_frame_time is not None
                and state.status is not MessageStatus.TIMEOUT
                and now - state.last_frame_time > timeout
            ):
                state.status = MessageStatus.TIMEOUT
                state.counts[MessageStatus.TIMEOUT] += 1
                expired.append(state)
        return expired

    # -- reporting --------------------------------------------------------------------------
    def summary(self) -> dict[str, object]:
        """Counts for reports and JSON metrics: per message, per verdict."""
        messages = {
            state.name: {
                "status": state.status.value,
                "lost_frames": state.lost_frames,
                **{status.value: n for status, n in state.counts.items() if n},
            }
            for state in self._states.values()
        }
        return {
            "messages": messages,
            "unknown_frames": {f"0x{k:03X}": n for k, n in sorted(self.unknown_frames.items())},
            "error_frames": self.error_frames,
            "remote_frames": self.remote_frames,
        }
