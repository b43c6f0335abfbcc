"""A compiled, validated view of the DBC: what the codec needs per message, precomputed once."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Final, cast

from cantools.database.can import Database, Message, Signal

from espsim.dbc.e2e import COUNTER_MODULO, Profile2, parse_data_id_list
from espsim.dbc.e2e_sm import SmConfig
from espsim.dbc.errors import NetworkDefinitionError, UnknownMessageError

E2E_PROFILE_ATTRIBUTE = "E2E_Profile"
E2E_DATA_IDS_ATTRIBUTE = "E2E_DataIDList"
E2E_CHECK_ATTRIBUTES = {
    "E2E_MaxDeltaCounterInit": "max_delta_counter_init",
    "E2E_MaxNoNewOrRepeatedData": "max_no_new_or_repeated_data",
    "E2E_SyncCounterInit": "sync_counter_init",
}
"""Message attributes of the profile 2 check (INT), by :class:`~espsim.dbc.e2e.Profile2`
field; a DBC without them gets that class's defaults."""
E2E_SM_ATTRIBUTES = {
    "E2E_SM_WindowSize": "window_size",
    "E2E_SM_MinOkStateInit": "min_ok_state_init",
    "E2E_SM_MaxErrorStateInit": "max_error_state_init",
    "E2E_SM_MinOkStateValid": "min_ok_state_valid",
    "E2E_SM_MaxErrorStateValid": "max_error_state_valid",
    "E2E_SM_MinOkStateInvalid": "min_ok_state_invalid",
    "E2E_SM_MaxErrorStateInvalid": "max_error_state_invalid",
}
"""Message attributes of the E2E state machine (INT), by :class:`~espsim.dbc.e2e_sm.SmConfig`
field; a DBC without them gets that class's defaults."""
TIMEOUT_CYCLES = 3
"""Default receive timeout, in cycle times."""
EXTENDED_FLAG: Final = 0x80000000
"""Added to a 29-bit identifier where standard and extended IDs share one key (as Linux's
CAN_EFF_FLAG): 0x200 and extended 0x200 are different frames."""
MAX_EXTENDED_ID: Final = 0x1FFFFFFF
MAX_STANDARD_ID: Final = 0x7FF


def frame_key(frame_id: int, extended: bool) -> int:
    """One key for a standard (11-bit) or extended (29-bit, CAN 2.0B) identifier."""
    return frame_id | EXTENDED_FLAG if extended else frame_id


def id_text(frame_id: int, extended: bool) -> str:
    """``0x0B0`` for a standard identifier, ``0x18FEF100`` for an extended one."""
    return f"0x{frame_id:08X}" if extended else f"0x{frame_id:03X}"


def raw_bounds(length: int, is_signed: bool) -> tuple[int, int]:
    """Smallest and largest raw value ``length`` bits hold (two's complement when signed)."""
    if is_signed:
        return -(1 << (length - 1)), (1 << (length - 1)) - 1
    return 0, (1 << length) - 1


@dataclass(frozen=True, slots=True)
class SignalSpec:
    """One payload signal: physical limits, scaling and named values."""

    name: str
    minimum: float
    maximum: float
    scale: float
    offset: float
    length: int
    is_signed: bool
    unit: str
    comment: str
    choices: Mapping[str, int]
    """Named raw values (value table), name -> raw."""
    named_physical: frozenset[float]
    """Physical values of named raw values outside [minimum, maximum] (e.g. 'Invalid')."""
    integer: bool = False
    """cantools decodes the signal to an int (no factor, or an integer factor and offset)."""

    @property
    def raw_min(self) -> int:
        """Smallest raw value the signal's bits can hold."""
        return raw_bounds(self.length, self.is_signed)[0]

    @property
    def raw_max(self) -> int:
        """Largest raw value the signal's bits can hold."""
        return raw_bounds(self.length, self.is_signed)[1]

    def to_physical(self, raw: int) -> float:
        """Physical value of a raw value (factor and offset applied)."""
        return raw * self.scale + self.offset

    @property
    def bits_within_limits(self) -> bool:
        """True when every raw value the bits can hold decodes inside [minimum, maximum]."""
        low, high = self.limits
        ends = (self.to_physical(self.raw_min), self.to_physical(self.raw_max))
        return low <= min(ends) and max(ends) <= high

    @property
    def limits(self) -> tuple[float, float]:
        """[minimum, maximum] widened by 1e-6 resolution, for float rounding of raw * factor."""
        margin = abs(self.scale) * 1e-6
        return self.minimum - margin, self.maximum + margin


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """One message of the network with everything the codec checks, precomputed."""

    name: str
    frame_id: int
    length: int
    senders: tuple[str, ...]
    receivers: tuple[str, ...]
    cycle_time_s: float | None
    comment: str
    e2e: Profile2 | None
    counter_signal: str | None
    crc_signal: str | None
    signals: tuple[SignalSpec, ...]
    """Payload signals, without the E2E counter and CRC."""
    cantools_message: Message = field(repr=False)
    is_extended: bool = False
    """A 29-bit (CAN 2.0B extended) identifier."""
    e2e_sm: SmConfig | None = None
    """The E2E state machine's configuration (with ``e2e``; None without E2E)."""
    payload_names: frozenset[str] = field(init=False)
    range_checks: tuple[tuple[str, float, float, frozenset[float]], ...] = field(
        init=False, repr=False
    )
    """(signal, low, high, named values) per payload signal: the range checks of both sides."""
    decode_checks: tuple[tuple[str, float, float, frozenset[float]], ...] = field(
        init=False, repr=False
    )
    """The range checks a decoded frame can fail: those of signals whose bits can hold raw
    values outside the physical range (the others always decode in range)."""
    encode_plan: tuple[tuple[str, float, float, float, float], ...] = field(init=False, repr=False)
    """(signal, low, high, factor, offset) per payload signal: range check and raw value."""
    float_scaling: tuple[tuple[str, float, float], ...] = field(init=False, repr=False)
    """(signal, factor, offset) of the signals cantools decodes to a float."""
    integer_scaling: tuple[tuple[str, int, int], ...] = field(init=False, repr=False)
    """(signal, factor, offset) of the int signals with a factor or offset (not 1 and 0)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "payload_names", frozenset(s.name for s in self.signals))
        checks = tuple((s.name, *s.limits, s.named_physical) for s in self.signals)
        object.__setattr__(self, "range_checks", checks)
        by_name = {s.name: s for s in self.signals}
        can_fail = tuple(c for c in checks if not by_name[c[0]].bits_within_limits)
        object.__setattr__(self, "decode_checks", can_fail)
        plan = tuple((s.name, *s.limits, s.scale, s.offset) for s in self.signals)
        object.__setattr__(self, "encode_plan", plan)
        floats = tuple((s.name, s.scale, s.offset) for s in self.signals if not s.integer)
        object.__setattr__(self, "float_scaling", floats)
        integers = tuple(
            (s.name, int(s.scale), int(s.offset))
            for s in self.signals
            if s.integer and (s.scale, s.offset) != (1.0, 0.0)
        )
        object.__setattr__(self, "integer_scaling", integers)

    def scale_in_place(self, raw: dict[str, int]) -> dict[str, float]:
        """cantools' scaling of decoded raw values, in place: ``raw * factor + offset``, an
        int where cantools gives one (no factor, integer factor and offset)."""
        values = cast("dict[str, float]", raw)  # the same dict (typed int for mypyc's reads)
        for name, scale, offset in self.float_scaling:
            values[name] = raw[name] * scale + offset
        for name, iscale, ioffset in self.integer_scaling:
            raw[name] = raw[name] * iscale + ioffset
        return values

    @property
    def default_timeout_s(self) -> float | None:
        """Receive timeout unless configured: 3 cycle times; None for non-cyclic messages."""
        return None if self.cycle_time_s is None else TIMEOUT_CYCLES * self.cycle_time_s

    def signal(self, name: str) -> SignalSpec:
        """The payload signal called ``name``."""
        for sig in self.signals:
            if sig.name == name:
                return sig
        raise UnknownMessageError(
            f"message {self.name} has no signal {name!r}; "
            f"its signals are {', '.join(sorted(self.payload_names))}"
        )


class Network:
    """The messages of a DBC, checked against the E2E contract, by name and by frame ID."""

    def __init__(self, database: Database) -> None:
        self.database = database
        specs = [_message_spec(database, m) for m in database.messages]
        self.messages: tuple[MessageSpec, ...] = tuple(
            sorted(specs, key=lambda s: (s.is_extended, s.frame_id))
        )
        self._by_name = {s.name: s for s in self.messages}
        self._by_id: dict[int, MessageSpec] = {}
        for spec in self.messages:
            key = frame_key(spec.frame_id, spec.is_extended)
            if key in self._by_id:
                other = self._by_id[key].name
                raise NetworkDefinitionError(
                    f"messages {other} and {spec.name} share frame ID "
                    f"{id_text(spec.frame_id, spec.is_extended)}"
                )
            self._by_id[key] = spec

    @property
    def bitrate(self) -> int | None:
        """Nominal bitrate in bit/s from the DBC's ``Baudrate`` attribute."""
        for bus in self.database.buses:
            if bus.baudrate:
                return int(bus.baudrate)
        return None

    def message(self, name: str) -> MessageSpec:
        """The message called ``name``."""
        try:
            return self._by_name[name]
        except KeyError:
            raise UnknownMessageError(
                f"unknown message {name!r}; the network has {', '.join(self._by_name)}"
            ) from None

    def by_frame_id(self, frame_id: int, extended: bool = False) -> MessageSpec | None:
        """The message with identifier ``frame_id`` (11-bit; 29-bit with ``extended``), or
        None."""
        return self._by_id.get(frame_key(frame_id, extended))

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.messages)

    def __len__(self) -> int:
        return len(self.messages)


def _message_spec(db: Database, msg: Message) -> MessageSpec:
    extended = bool(msg.is_extended_frame)
    if msg.frame_id > (MAX_EXTENDED_ID if extended else MAX_STANDARD_ID):
        kind = "a 29-bit" if extended else "an 11-bit (and not marked extended)"
        raise NetworkDefinitionError(f"{msg.name}: 0x{msg.frame_id:X} is not {kind} identifier")
    profile = _attribute(db, msg, E2E_PROFILE_ATTRIBUTE, "None")
    e2e: Profile2 | None = None
    sm: SmConfig | None = None
    counter = crc = None
    if profile == "P02":
        e2e, counter, crc = _profile2(db, msg)
        try:
            sm = SmConfig(**_int_attributes(db, msg, E2E_SM_ATTRIBUTES))
        except ValueError as exc:
            raise _refused(msg, E2E_SM_ATTRIBUTES, exc) from None
    elif profile != "None":
        raise NetworkDefinitionError(f"{msg.name}: E2E profile {profile!r} is not supported")
    e2e_names = {counter, crc}
    signals = tuple(_signal_spec(s) for s in msg.signals if s.name not in e2e_names)
    cycle = msg.cycle_time
    return MessageSpec(
        name=msg.name,
        frame_id=msg.frame_id,
        length=msg.length,
        senders=tuple(msg.senders),
        receivers=tuple(sorted(msg.receivers)),
        cycle_time_s=cycle / 1000.0 if cycle else None,
        comment=msg.comment or "",
        e2e=e2e,
        counter_signal=counter,
        crc_signal=crc,
        signals=signals,
        cantools_message=msg,
        is_extended=extended,
        e2e_sm=sm,
    )


def _attribute(db: Database, msg: Message, name: str, default: str) -> str:
    """A message attribute as text; enum attributes are given by their value name."""
    definitions = db.dbc.attribute_definitions if db.dbc else {}
    definition = definitions.get(name)
    attributes = msg.dbc.attributes if msg.dbc else {}
    if name in attributes:
        value = attributes[name].value
    elif definition is not None and definition.default_value is not None:
        value = definition.default_value
    else:
        return default
    if definition is not None and definition.type_name == "ENUM" and isinstance(value, int):
        return str(definition.choices[value])
    return str(value)


def _profile2(db: Database, msg: Message) -> tuple[Profile2, str, str]:
    text = _attribute(db, msg, E2E_DATA_IDS_ATTRIBUTE, "")
    try:
        data_ids = parse_data_id_list(text)
        Profile2(data_ids)
    except ValueError as exc:
        raise NetworkDefinitionError(
            f"{msg.name}: attribute {E2E_DATA_IDS_ATTRIBUTE} = {text!r} is not a list of "
            f"{COUNTER_MODULO} data IDs: {exc}"
        ) from None
    try:
        profile = Profile2(data_ids, **_int_attributes(db, msg, E2E_CHECK_ATTRIBUTES))
    except ValueError as exc:
        raise _refused(msg, E2E_CHECK_ATTRIBUTES, exc) from None
    crc = _signal_at(msg, start=0, length=8, role="CRC")
    counter = _signal_at(msg, start=8, length=4, role="alive counter")
    return profile, counter.name, crc.name


def _int_attributes(db: Database, msg: Message, attributes: Mapping[str, str]) -> dict[str, int]:
    """Each field from its integer message attribute (left out where the DBC defines no such
    attribute, so the class default applies)."""
    fields: dict[str, int] = {}
    for attribute, name in attributes.items():
        text = _attribute(db, msg, attribute, "")
        if text == "":
            continue
        try:
            fields[name] = int(text, 0)
        except ValueError:
            raise NetworkDefinitionError(
                f"{msg.name}: attribute {attribute} = {text!r} is not an integer"
            ) from None
    return fields


def _refused(
    msg: Message, attributes: Mapping[str, str], exc: ValueError
) -> NetworkDefinitionError:
    """The configuration error ``exc`` (it starts with the field name) blamed on the attribute."""
    field_name = str(exc).split()[0]
    names = {v: k for k, v in attributes.items()}
    return NetworkDefinitionError(
        f"{msg.name}: attribute {names.get(field_name, field_name)}: {exc}"
    )


def _signal_at(msg: Message, start: int, length: int, role: str) -> Signal:
    for sig in msg.signals:
        if sig.start == start and sig.length == length and sig.byte_order == "little_endian":
            if sig.is_signed or sig.scale != 1 or sig.offset != 0:
                break
            return sig
    raise NetworkDefinitionError(
        f"{msg.name}: E2E profile 2 needs an unsigned, unscaled {length}-bit {role} signal "
        f"at bit {start} (Intel byte order)"
    )


def _signal_spec(sig: Signal) -> SignalSpec:
    if sig.is_float:
        raise NetworkDefinitionError(f"{sig.name}: float signals are not supported")
    scale, offset = float(sig.scale), float(sig.offset)
    raw_lo, raw_hi = raw_bounds(sig.length, sig.is_signed)
    ends = (raw_lo * scale + offset, raw_hi * scale + offset)
    minimum = float(sig.minimum) if sig.minimum is not None else min(ends)
    maximum = float(sig.maximum) if sig.maximum is not None else max(ends)
    if not (math.isfinite(minimum) and math.isfinite(maximum) and minimum <= maximum):
        raise NetworkDefinitionError(f"{sig.name}: bad range [{minimum}, {maximum}]")
    margin = abs(scale) * 1e-6
    if minimum < min(ends) - margin or maximum > max(ends) + margin:
        raise NetworkDefinitionError(
            f"{sig.name}: range [{minimum:g}, {maximum:g}] does not fit in its {sig.length} bits "
            f"([{min(ends):g}, {max(ends):g}] at factor {scale:g}, offset {offset:g})"
        )
    choices = {str(name): int(raw) for raw, name in (sig.choices or {}).items()}
    named_physical = frozenset(
        raw * scale + offset
        for raw in choices.values()
        if not minimum <= raw * scale + offset <= maximum
    )
    return SignalSpec(
        name=sig.name,
        minimum=minimum,
        maximum=maximum,
        scale=scale,
        offset=offset,
        length=sig.length,
        is_signed=sig.is_signed,
        unit=sig.unit or "",
        comment=sig.comment or "",
        choices=choices,
        named_physical=named_physical,
        integer=isinstance(sig.conversion.raw_to_scaled(1, False), int),
    )
