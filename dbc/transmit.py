"""Transmit side of the codec: physical values in, E2E-protected ``can.Message`` out."""

from __future__ import annotations

from collections.abc import Mapping

import can

from espsim.dbc.e2e import COUNTER_MODULO
from espsim.dbc.errors import SignalError, SignalRangeError
from espsim.dbc.spec import MessageSpec, Network, SignalSpec
from espsim.dbc.units import round_half_even

Value = float | int | str
"""A physical signal value, or the name of one of its value-table entries."""


class Transmitter:
    """Encodes messages by name; keeps one alive counter per message.

    ``encode`` is the normal path: every payload signal must be given, each is range-checked
    against the DBC (no clipping), the counter advances and the CRC is filled in.
    ``encode_raw`` is the deliberate fault-injection path (no range check, any counter, any
    CRC byte); :mod:`dbc.raw` adds wrong DLCs, bit flips and arbitrary bytes.
    """

    def __init__(self, network: Network) -> None:
        self.network = network
        self._counters: dict[str, int] = {spec.name: 0 for spec in network.messages}

    # -- counters ---------------------------------------------------------------------------
    def next_counter(self, name: str) -> int:
        """The alive counter the next ``encode(name, ...)`` will send."""
        self.network.message(name)
        return self._counters[name]

    def last_counter(self, name: str) -> int:
        """The alive counter most recently sent (15 before the first frame)."""
        return (self.next_counter(name) - 1) % COUNTER_MODULO

    def set_next_counter(self, name: str, counter: int) -> None:
        """Make the next frame of ``name`` carry ``counter`` (e.g. to join another sender's
        sequence)."""
        self.network.message(name)
        if not 0 <= counter < COUNTER_MODULO:
            raise SignalError(f"{name}: counter {counter} is not 0..15")
        self._counters[name] = counter

    def skip_counter(self, name: str, frames: int = 1) -> None:
        """Advance the counter as if ``frames`` frames had been sent (and lost)."""
        self.network.message(name)
        self._counters[name] = (self._counters[name] + frames) % COUNTER_MODULO

    # -- normal path ------------------------------------------------------------------------
    def encode(self, name: str, values: Mapping[str, Value], timestamp: float = 0.0) -> can.Message:
        """Encode message ``name`` from physical ``values`` (all payload signals, no E2E ones).

        Raises :class:`SignalRangeError` naming message, signal, value and range for a value
        outside the DBC limits, :class:`SignalError` for missing or unknown signals.
        """
        spec = self.network.message(name)
        if values.keys() != spec.payload_names:
            raise _mismatch(spec, values)
        # range checks and cantools' scaling in one pass: cantools then only packs the raw
        # values (scaling=False), which cost a third of its encode here
        raw: dict[str, int] = {}
        for signal, low, high, scale, offset in spec.encode_plan:
            value = values[signal]
            if isinstance(value, float) and low <= value <= high:  # compared and scaled unboxed
                raw[signal] = round_half_even((value - offset) / scale)
                continue
            try:
                if low <= value <= high:  # type: ignore[operator]  # also rejects NaN
                    raw[signal] = round((value - offset) / scale)  # type: ignore[operator]
                    continue
            except TypeError:  # a value-table name
                sig = spec.signal(signal)
                if isinstance(value, str) and value in sig.choices:
                    raw[signal] = sig.choices[value]
                    continue
                raise _bad_choice(spec, sig, str(value)) from None
            sig = spec.signal(signal)
            raise SignalRangeError(spec.name, sig.name, value, sig.minimum, sig.maximum, sig.unit)
        message = spec.cantools_message
        if spec.e2e is not None:
            counter = self._counters[name]
            self._counters[name] = (counter + 1) % COUNTER_MODULO
            raw[spec.counter_signal] = counter  # type: ignore[index]
            raw[spec.crc_signal] = 0  # type: ignore[index]
            payload = bytearray(message.encode(raw, scaling=False, strict=False))
            payload[0] = spec.e2e.crc(payload)
        else:
            payload = bytearray(message.encode(raw, scaling=False, strict=False))
        return can.Message(
            arbitration_id=spec.frame_id,
            data=payload,
            is_extended_id=spec.is_extended,
            timestamp=timestamp,
        )

    # -- fault-injection path ---------------------------------------------------------------
    def encode_raw(
        self,
        name: str,
        values: Mapping[str, Value] | None = None,
        *,
        raw: Mapping[str, int] | None = None,
        counter: int | None = None,
        crc: int | None = None,
        timestamp: float = 0.0,
    ) -> can.Message:
        """Encode on purpose what ``encode`` refuses.

        ``values`` are physical values, scaled but not range-checked; ``raw`` gives raw integers
        (e.g. an out-of-range raw value); signals given in neither are raw 0. ``counter``
        chooses the alive counter (the sequence does not advance); without it the sequence is
        used and advanced. ``crc`` forces the CRC byte; without it the correct CRC is filled in.
        A raw value must still fit in its signal's bits.
        """
        spec = self.network.message(name)
        given = dict(values or {})
        given.update(raw or {})
        unknown = set(given) - spec.payload_names
        if unknown:
            raise SignalError(
                f"{spec.name} has no payload signal(s) {', '.join(sorted(unknown))}; "
                f"it has {', '.join(sorted(spec.payload_names))}"
            )
        raw_values: dict[str, int] = {}
        for sig in spec.signals:
            if raw is not None and sig.name in raw:
                raw_value = int(raw[sig.name])
            elif values is not None and sig.name in values:
                raw_value = _to_raw(spec, sig, values[sig.name])
            else:
                raw_value = 0
            if not sig.raw_min <= raw_value <= sig.raw_max:
                raise SignalError(
                    f"{spec.name}.{sig.name}: raw value {raw_value} does not fit in "
                    f"{sig.length} {'signed' if sig.is_signed else 'unsigned'} bits "
                    f"[{sig.raw_min}, {sig.raw_max}]"
                )
            raw_values[sig.name] = raw_value
        if spec.e2e is not None:
            if counter is None:
                counter = self._counters[name]
                self._counters[name] = (counter + 1) % COUNTER_MODULO
            elif not 0 <= counter < COUNTER_MODULO:
                raise SignalError(f"{spec.name}: counter {counter} is not 0..15")
            raw_values[spec.counter_signal] = counter  # type: ignore[index]
            raw_values[spec.crc_signal] = 0  # type: ignore[index]
        payload = bytearray(spec.cantools_message.encode(raw_values, scaling=False, strict=False))
        if spec.e2e is not None:
            payload[0] = spec.e2e.crc(payload) if crc is None else crc & 0xFF
        return can.Message(
            arbitration_id=spec.frame_id,
            data=payload,
            is_extended_id=spec.is_extended,
            timestamp=timestamp,
        )


def _to_raw(spec: MessageSpec, sig: SignalSpec, value: Value) -> int:
    if isinstance(value, str):
        if value not in sig.choices:
            raise _bad_choice(spec, sig, value)
        return sig.choices[value]
    return round((value - sig.offset) / sig.scale)


def _mismatch(spec: MessageSpec, values: Mapping[str, Value]) -> SignalError:
    given = set(values)
    parts = []
    missing = spec.payload_names - given
    if missing:
        parts.append(f"missing {', '.join(sorted(missing))}")
    e2e = given & {spec.counter_signal, spec.crc_signal}
    if e2e:
        parts.append(f"{', '.join(sorted(e2e))} filled in by the codec (use encode_raw)")
    unknown = given - spec.payload_names - e2e
    if unknown:
        parts.append(f"unknown {', '.join(sorted(unknown))}")
    return SignalError(f"{spec.name}: {'; '.join(parts)}")


def _bad_choice(spec: MessageSpec, sig: SignalSpec, value: str) -> SignalError:
    named = ", ".join(sig.choices) or "none"
    return SignalError(f"{spec.name}.{sig.name} = {value!r} is not a named value (named: {named})")
