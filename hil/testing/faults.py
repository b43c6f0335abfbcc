"""The fault vocabulary: one immutable dataclass per kind of fault, in a registry by name.

Each fault acts on one message (or one signal of it, or one sending node) from ``start_s`` for
``duration_s`` seconds or ``count`` frames (neither: until the end), and is undone afterwards.
The names follow CANoe's interaction layer where it fits: ``value`` (stuck at), ``freeze``
(stuck at the last value), ``offset``, ``gain``, ``random`` (noise); for the counter of a frame
whose signal is rewritten, ``continue`` (a correct counter) or ``freeze`` (the last valid
counter repeated). :data:`FAULTS` maps each kind's name to its class, as python-can's
``BACKENDS`` maps interface names; :class:`~espsim.hil.testing.injector.FaultInjector` applies
them (importable from here too). This module imports neither python-can nor cantools.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from espsim.dbc.errors import EspsimError

if TYPE_CHECKING:
    from espsim.hil.testing.injector import FaultInjector

__tracebackhide__ = True
"""pytest leaves this module's frames (the dataclasses' generated ``__init__`` too) out of a
failure report: a bad parameter shows the test's line and the message (``--fulltrace``: all)."""

__all__ = [
    "FAULTS",
    "Babble",
    "BitFlip",
    "BusOff",
    "CorruptCrc",
    "CounterPolicy",
    "Delay",
    "Drop",
    "Fault",
    "FaultError",
    "FaultInjector",
    "Freeze",
    "FreezeCounter",
    "Gain",
    "MessageFault",
    "Noise",
    "Offset",
    "SignalFault",
    "StuckAt",
    "make_fault",
]

CounterPolicy = Literal["continue", "freeze"]
"""The alive counter of a frame whose signal a fault rewrites: ``continue`` (the sender's
counter) or ``freeze`` (the counter of the first faulted frame, repeated)."""


class FaultError(EspsimError, ValueError):
    """A fault with an impossible parameter; the message names the fault and the value."""


@dataclass(frozen=True, kw_only=True)
class Fault:
    """When a fault acts: from ``start_s`` (s of the SIL's clock) for ``duration_s`` (s) or
    ``count`` frames; neither: until the end of the run."""

    kind: ClassVar[str] = ""
    start_s: float
    duration_s: float | None = None
    count: int | None = None

    def __post_init__(self) -> None:
        self._number("start_s", self.start_s)
        if self.duration_s is not None and not (_is_real(self.duration_s) and self.duration_s > 0):
            self._bad("duration_s", self.duration_s, "must be > 0 s")
        if self.count is not None and not (_is_int(self.count) and self.count >= 1):
            self._bad("count", self.count, "must be a whole number >= 1")

    def active(self, now: float, hits: int) -> bool:
        """Whether the fault acts at ``now`` (s), having hit ``hits`` frames so far."""
        if now < self.start_s:
            return False
        if self.duration_s is not None and now >= self.start_s + self.duration_s:
            return False
        return not (self.count is not None and hits >= self.count)

    # -- checks for the subclasses -------------------------------------------------------
    def _bad(self, name: str, value: object, problem: str) -> None:
        raise FaultError(f"{self.kind} fault: {name} {problem}, got {value!r}")

    def _number(self, name: str, value: object, *, at_least: float | None = None) -> None:
        if not _is_number(value):
            self._bad(name, value, "must be a finite number")
        if at_least is not None and value < at_least:  # type: ignore[operator]
            self._bad(name, value, f"must be >= {at_least:g}")

    def _text(self, name: str, value: object) -> None:
        if not isinstance(value, str) or not value:
            self._bad(name, value, "must be a name")


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return _is_real(value) and math.isfinite(value)  # type: ignore[arg-type]


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


# -- faults on one message ---------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class MessageFault(Fault):
    """A fault on every frame of one DBC message (by name)."""

    message: str

    def __post_init__(self) -> None:
        super().__post_init__()
        self._text("message", self.message)


@dataclass(frozen=True, kw_only=True)
class Drop(MessageFault):
    """The message stops arriving (a timeout)."""

    kind: ClassVar[str] = "drop"


@dataclass(frozen=True, kw_only=True)
class Delay(MessageFault):
    """Every frame arrives ``delay_s`` (s, >= 0) later."""

    kind: ClassVar[str] = "delay"
    delay_s: float

    def __post_init__(self) -> None:
        super().__post_init__()
        self._number("delay_s", self.delay_s, at_least=0.0)


@dataclass(frozen=True, kw_only=True)
class FreezeCounter(MessageFault):
    """The alive counter stays at its value in the first faulted frame (CANoe: last valid
    counter); the CRC is recomputed, so the frames are judged repeated."""

    kind: ClassVar[str] = "freeze_counter"


@dataclass(frozen=True, kw_only=True)
class CorruptCrc(MessageFault):
    """The E2E CRC byte inverted: always a wrong CRC."""

    kind: ClassVar[str] = "corrupt_crc"


@dataclass(frozen=True, kw_only=True)
class BitFlip(MessageFault):
    """Payload bit ``bit`` inverted on the wire (bit 0 = LSB of byte 0; the CRC no longer
    matches). The injector checks it against the message's length."""

    kind: ClassVar[str] = "bit_flip"
    bit: int

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (_is_int(self.bit) and self.bit >= 0):
            self._bad("bit", self.bit, "must be a payload bit number >= 0")


# -- faults on one signal: the frame re-encoded with a correct CRC -----------------------
@dataclass(frozen=True, kw_only=True)
class SignalFault(MessageFault):
    """A fault that rewrites one signal (physical value, clamped to what its bits carry) and
    re-encodes the frame with a valid CRC; ``counter``: see :data:`CounterPolicy`."""

    signal: str
    counter: CounterPolicy = "continue"

    def __post_init__(self) -> None:
        super().__post_init__()
        self._text("signal", self.signal)
        policy: object = self.counter  # checked at run time: a caller may pass any string
        if policy not in ("continue", "freeze"):
            self._bad("counter", policy, "must be 'continue' or 'freeze'")


@dataclass(frozen=True, kw_only=True)
class StuckAt(SignalFault):
    """The signal stuck at ``value`` (the signal's unit)."""

    kind: ClassVar[str] = "value"
    value: float

    def __post_init__(self) -> None:
        super().__post_init__()
        self._number("value", self.value)


@dataclass(frozen=True, kw_only=True)
class Freeze(SignalFault):
    """The signal stuck at its value in the first faulted frame."""

    kind: ClassVar[str] = "freeze"


@dataclass(frozen=True, kw_only=True)
class Offset(SignalFault):
    """``offset`` (the signal's unit) added to the signal."""

    kind: ClassVar[str] = "offset"
    offset: float

    def __post_init__(self) -> None:
        super().__post_init__()
        self._number("offset", self.offset)


@dataclass(frozen=True, kw_only=True)
class Gain(SignalFault):
    """The signal multiplied by ``gain`` (dimensionless)."""

    kind: ClassVar[str] = "gain"
    gain: float

    def __post_init__(self) -> None:
        super().__post_init__()
        self._number("gain", self.gain)


@dataclass(frozen=True, kw_only=True)
class Noise(SignalFault):
    """Gaussian noise of standard deviation ``std`` (the signal's unit, >= 0) added; seeded by
    the injector's seed."""

    kind: ClassVar[str] = "random"
    std: float

    def __post_init__(self) -> None:
        super().__post_init__()
        self._number("std", self.std, at_least=0.0)


# -- faults of a node ---------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Babble(Fault):
    """A babbling node floods ``frame_id`` with ``data`` at ``rate_hz`` (frames/s; 4500 is a
    full 500 kbit/s bus): every frame with a higher identifier loses arbitration while it
    lasts (``count`` counts those lost frames)."""

    kind: ClassVar[str] = "babble"
    frame_id: int = 0x000
    rate_hz: float = 4500.0
    data: bytes = bytes(8)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (_is_int(self.frame_id) and 0 <= self.frame_id <= 0x1FFFFFFF):
            self._bad("frame_id", self.frame_id, "must be a CAN identifier (0 to 0x1FFFFFFF)")
        self._number("rate_hz", self.rate_hz, at_least=0.0)
        if not isinstance(self.data, (bytes, bytearray)) or len(self.data) > 8:
            self._bad("data", self.data, "must be at most 8 bytes")
        object.__setattr__(self, "data", bytes(self.data))  # frozen: not a mutable bytearray


@dataclass(frozen=True, kw_only=True)
class BusOff(Fault):
    """A node (a DBC sender: SAS, IMU, WSS, HCU, ESP) goes bus-off: none of its frames
    arrive. The injector checks that the DBC has the node."""

    kind: ClassVar[str] = "bus_off"
    node: str

    def __post_init__(self) -> None:
        super().__post_init__()
        self._text("node", self.node)


FAULTS: dict[str, type[Fault]] = {
    cls.kind: cls
    for cls in (
        Drop,
        Delay,
        FreezeCounter,
        CorruptCrc,
        BitFlip,
        StuckAt,
        Freeze,
        Offset,
        Gain,
        Noise,
        Babble,
        BusOff,
    )
}
"""Every kind of fault by name (``fault.kind``) -> its class."""


def make_fault(kind: str, **fields: Any) -> Fault:
    """The fault named ``kind`` (a key of :data:`FAULTS`) with ``fields``, e.g.
    ``make_fault("offset", message="IMU_YawRateAccel", signal="IMU_YawRate", offset=20.0,
    start_s=1.0)``."""
    cls = FAULTS.get(kind)
    if cls is None:
        raise FaultError(f"unknown fault {kind!r}; kinds: {', '.join(FAULTS)}")
    try:
        return cls(**fields)
    except TypeError as exc:  # a missing or unknown field
        raise FaultError(f"{kind} fault: {exc}") from None


def __getattr__(name: str) -> Any:
    if name == "FaultInjector":  # where it lived before; it imports python-can
        from espsim.hil.testing.injector import FaultInjector

        return FaultInjector
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
