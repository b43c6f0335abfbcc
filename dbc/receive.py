"""Receive side of the codec: per-message state and E2E checks, in the spirit of opendbc's
``CANParser`` and the AUTOSAR E2E receiver.

Time is always passed in (``now``, seconds on any monotonic clock the caller chooses); nothing
here reads a wall clock, so a test can step time exactly. A frame that fails a check is counted
and its data discarded; :meth:`Receiver.receive` never raises for any frame content.

E2E (AUTOSAR profile 2, :mod:`espsim.dbc.e2e`): every frame of a protected message is one
``E2E_P02Check`` with new data, and its result one step of the message's E2E state machine
(``E2E_SMCheck``, :mod:`espsim.dbc.e2e_sm`). The check without new data (NONEWDATA) comes from
the receive cycle: :meth:`Receiver.update` runs one for every cycle time of the message
(``GenMsgCycleTime``) that passed without a frame, the first 1.5 cycle times after the last
check (so a frame up to half a cycle late is no NONEWDATA), then one per cycle time, at most
:data:`MAX_NO_NEW_DATA_CHECKS` per call. An ECU calls ``update(now)`` at the start of each
10 ms cycle, so its checks run as AUTOSAR's once per receive cycle, frames counted when they
arrive rather than sampled. A message's data may be used (:attr:`MessageState.usable`) only
while its state machine is VALID and its last frame was OK or OKSOMELOST: never in NODATA,
INIT or INVALID, and not from an INITIAL or SYNC frame (valid, but not yet trusted).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import cast

import can
from cantools.database.errors import DecodeError

from espsim.dbc.e2e import COUNTER_BYTE, COUNTER_MASK, P02CheckState, P02Status
from espsim.dbc.e2e_sm import PROFILE_STATUS, ProfileStatus, SmCheckState, SmState
from espsim.dbc.errors import UnknownMessageError
from espsim.dbc.spec import EXTENDED_FLAG, MessageSpec, Network, frame_key

NO_NEW_DATA_SLACK = 1.5
"""Cycle times after the last check before the first check without new data."""
MAX_NO_NEW_DATA_CHECKS = 16
"""Checks without new data one :meth:`Receiver.update` runs at most (after a long pause; the
profile's counters saturate at 15 and the window is full of NONEWDATA by then)."""


class MessageStatus(enum.Enum):
    """Status of a message at the receiver (and the verdict on each received frame)."""

    NO_DATA = "no data"
    """Nothing accepted yet."""
    OK = "ok"
    """Last frame passed every check; counter advanced by one."""
    LOST_FRAMES = "lost frames"
    """Last frame passed, but its counter jumped by 2..MaxDeltaCounter (OKSOMELOST): data
    used, loss counted."""
    INITIAL = "initial"
    """First valid frame (E2E INITIAL): values kept, not yet usable (no sequence checked)."""
    SYNC = "sync"
    """Valid frame in sequence while resynchronising (E2E SYNC, SyncCounterInit frames after
    a wrong sequence or too many checks without new data): values kept, not usable."""
    NO_NEW_DATA = "no new data"
    """Counts checks without a new frame (E2E NONEWDATA, from :meth:`Receiver.update`); never
    a message's status (the last frame's verdict stays)."""
    TIMEOUT = "timeout"
    """No frame of this message for longer than its timeout."""
    WRONG_CRC = "wrong crc"
    WRONG_DLC = "wrong dlc"
    REPEATED = "repeated counter"
    WRONG_SEQUENCE = "wrong sequence"
    """Counter jumped beyond MaxDeltaCounter: data discarded (resynchronised on this frame
    when SyncCounterInit > 0)."""
    OUT_OF_RANGE = "out of range"
    """Frame authentic and in sequence, but a signal decodes outside its DBC range."""

    __hash__ = object.__hash__  # members are singletons; Enum's own hash is Python code

    @property
    def usable(self) -> bool:
        """True for a frame that passed every check, its values taken (OK, LOST_FRAMES,
        INITIAL, SYNC). Whether a *message* may be used is :attr:`MessageState.usable`."""
        return self in _ACCEPTED

    @property
    def trusted(self) -> bool:
        """True for a frame whose values control may use (OK, LOST_FRAMES), in state VALID."""
        return self in _TRUSTED


_TRUSTED = frozenset({MessageStatus.OK, MessageStatus.LOST_FRAMES})
_ACCEPTED = _TRUSTED | {MessageStatus.INITIAL, MessageStatus.SYNC}
_VERDICT = {
    P02Status.OK: MessageStatus.OK,
    P02Status.OKSOMELOST: MessageStatus.LOST_FRAMES,
    P02Status.INITIAL: MessageStatus.INITIAL,
    P02Status.SYNC: MessageStatus.SYNC,
    P02Status.WRONGCRC: MessageStatus.WRONG_CRC,
    P02Status.REPEATED: MessageStatus.REPEATED,
    P02Status.WRONGSEQUENCE: MessageStatus.WRONG_SEQUENCE,
    P02Status.NONEWDATA: MessageStatus.NO_NEW_DATA,
}
_RESULT: dict[P02Status, tuple[ProfileStatus, MessageStatus]] = {
    result: (PROFILE_STATUS[result], verdict) for result, verdict in _VERDICT.items()
}
"""Per profile 2 result: what the state machine counts and the frame's verdict."""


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
    """Frames per verdict; TIMEOUT counts timeout events, NO_NEW_DATA checks without data."""
    p02: P02CheckState | None = None
    """The profile 2 check's state (None without E2E)."""
    sm: SmCheckState | None = None
    """The E2E state machine's state (None without E2E)."""
    check_time: float | None = None
    """``now`` of the last E2E check (a frame, or a cycle without one)."""
    sm_entries: dict[SmState, int] = field(default_factory=dict)
    """How often the state machine entered each state."""
    no_new_data_after_s: float = math.inf
    """Seconds after the last check before the first check without new data (E2E and
    cyclic messages: 1.5 cycle times)."""

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def usable(self) -> bool:
        """True while the values may be used: the last frame OK or LOST_FRAMES (so not timed
        out) and, with E2E, the state machine VALID."""
        if self.status not in _TRUSTED:
            return False
        sm = self.sm
        return sm is None or sm.state is SmState.VALID

    @property
    def e2e_state(self) -> SmState | None:
        """The E2E state machine's state (None without E2E)."""
        sm = self.sm
        return None if sm is None else sm.state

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
            if spec.e2e is not None and spec.e2e_sm is not None:
                state.p02 = P02CheckState()
                state.sm = SmCheckState(spec.e2e_sm)
                if spec.cycle_time_s is not None:
                    state.no_new_data_after_s = NO_NEW_DATA_SLACK * spec.cycle_time_s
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
        state.last_frame_time = now
        e2e = spec.e2e
        p02 = state.p02
        if dlc != spec.length or len(data) != spec.length:
            if p02 is not None:  # the check refuses its input: E2E_P_ERROR
                state.check_time = now
                self._sm_step(state, ProfileStatus.ERROR)
            return self._reject(state, MessageStatus.WRONG_DLC)
        status = MessageStatus.OK
        sm = state.sm
        if e2e is not None and p02 is not None and sm is not None:
            state.check_time = now
            crc_ok = e2e.crc(data) == data[0]
            result = p02.check_frame(e2e, crc_ok, data[COUNTER_BYTE] & COUNTER_MASK)
            profile, status = _RESULT[result]
            before = sm.state
            config = spec.e2e_sm
            if config is not None and sm.check(profile, config) is not before:
                self._entered(state)
            if status not in _ACCEPTED:
                return self._reject(state, status)
            if status is MessageStatus.LOST_FRAMES or status is MessageStatus.SYNC:
                state.lost_frames += p02.lost_data
            state.counter = p02.last_valid_counter
        try:  # raw values from cantools, scaled here as cantools scales (a third of its cost)
            raw = spec.cantools_message.decode_simple(data, False, False)  # type: ignore[arg-type]
        except (DecodeError, ValueError):  # cannot happen at the right length; never propagate
            return self._reject(state, MessageStatus.WRONG_DLC)
        values = spec.scale_in_place(cast("dict[str, int]", raw))
        for signal, low, high, named in spec.decode_checks:
            value = values[signal]
            if (value < low or value > high) and value not in named:
                return self._reject(state, MessageStatus.OUT_OF_RANGE)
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

    @staticmethod
    def _sm_step(state: MessageState, result: ProfileStatus) -> None:
        sm, config = state.sm, state.spec.e2e_sm
        if sm is None or config is None:
            return
        before = sm.state
        if sm.check(result, config) is not before:
            Receiver._entered(state)

    @staticmethod
    def _entered(state: MessageState) -> None:
        """Count the state machine's entry into its new state."""
        sm = state.sm
        if sm is not None:
            state.sm_entries[sm.state] = state.sm_entries.get(sm.state, 0) + 1

    # -- time -------------------------------------------------------------------------------
    def update(self, now: float) -> list[MessageState]:
        """Apply timeouts and run the E2E checks without new data at ``now``; returns the
        messages that timed out just now.

        A message times out when no frame with its ID arrived for more than its timeout.
        An E2E-protected message gets one NONEWDATA check per cycle time without a frame
        (module docstring); after a pause, the profile 2 check decides how the next frames
        count (a counter jump within the widened MaxDeltaCounter, then SYNC frames).
        """
        expired = []
        for state in self._states.values():
            timeout = state.timeout_s
            last = state.last_frame_time
            if last is None:
                continue
            check_time = state.check_time
            if check_time is not None and now - check_time >= state.no_new_data_after_s:
                self._no_new_data(state, now)
            if (
                timeout is not None
                and state.status is not MessageStatus.TIMEOUT
                and now - last > timeout
            ):
                state.status = MessageStatus.TIMEOUT
                state.counts[MessageStatus.TIMEOUT] += 1
                expired.append(state)
        return expired

    def _no_new_data(self, state: MessageState, now: float) -> None:
        cycle = state.spec.cycle_time_s
        p02, check_time, e2e = state.p02, state.check_time, state.spec.e2e
        if cycle is None or p02 is None or check_time is None or e2e is None:
            return
        due = int((now - check_time) / cycle - NO_NEW_DATA_SLACK) + 1
        if now - check_time < NO_NEW_DATA_SLACK * cycle or due <= 0:
            return
        state.check_time = check_time + due * cycle
        p02.new_data_available = False
        for _ in range(min(due, MAX_NO_NEW_DATA_CHECKS)):
            self._sm_step(state, PROFILE_STATUS[p02.check(e2e, False, 0)])
            state.counts[MessageStatus.NO_NEW_DATA] += 1
        p02.new_data_available = True

    # -- reporting --------------------------------------------------------------------------
    def summary(self) -> dict[str, object]:
        """Counts for reports and JSON metrics: per message, per verdict."""
        messages = {
            state.name: {
                "status": state.status.value,
                "lost_frames": state.lost_frames,
                **{status.value: n for status, n in state.counts.items() if n},
                **_e2e_summary(state),
            }
            for state in self._states.values()
        }
        return {
            "messages": messages,
            "unknown_frames": {f"0x{k:03X}": n for k, n in sorted(self.unknown_frames.items())},
            "error_frames": self.error_frames,
            "remote_frames": self.remote_frames,
        }


def _e2e_summary(state: MessageState) -> dict[str, object]:
    """The E2E state machine's state and how often it entered INVALID (E2E messages only)."""
    sm = state.sm
    if sm is None:
        return {}
    return {
        "e2e_state": sm.state.value,
        "e2e_invalid_entries": state.sm_entries.get(SmState.INVALID, 0),
    }
