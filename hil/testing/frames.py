"""The ``frames`` fixture's helper: send frames on the SIL bus by name, correct or broken.

Imported by the pytest plugin at start-up, so it imports nothing heavy until a frame is sent.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import can

    from espsim.hil.testing.sil import Sil

__all__ = ["Frames"]


class Frames:
    """Send frames by message name (counter and CRC filled in), or deliberately broken.

    A message that is on the bus already (the plant's sensors, say) continues its sender's
    alive counter, so the frame is judged on its content, not as a counter jump; signals not
    given keep their last value on the bus.
    """

    def __init__(self, sil: Sil) -> None:
        self.sil = sil
        self.tx = sil.codec.transmitter()

    def _values(
        self, message: str, values: Mapping[str, Any] | None, signals: dict[str, Any]
    ) -> dict[str, Any]:
        from espsim.dbc.e2e import COUNTER_MODULO

        state = self.sil.trace.rx[message]
        if state.counter is not None:  # continue the sender's sequence
            self.tx.set_next_counter(message, (state.counter + 1) % COUNTER_MODULO)
        spec = self.sil.codec.network.message(message)
        last = state.values
        out: dict[str, Any] = {}
        for sig in spec.signals:  # unspecified signals: last value seen, else 0 within range
            default = last.get(sig.name, min(max(0.0, sig.minimum), sig.maximum))
            out[sig.name] = default
        out.update(values or {})
        out.update(signals)
        return out

    def _send(self, msg: can.Message) -> can.Message:
        self.sil.start()
        assert self.sil.can_bus is not None
        msg.timestamp = self.sil.now
        self.sil.can_bus.send(msg)
        return msg

    def send(
        self, message: str, values: Mapping[str, Any] | None = None, **signals: Any
    ) -> can.Message:
        """A correct frame: physical values (range-checked), next counter, right CRC."""
        __tracebackhide__ = True
        return self._send(self.tx.encode(message, self._values(message, values, signals)))

    def raw(self, arbitration_id: int, data: bytes) -> can.Message:
        """Any identifier, any bytes."""
        __tracebackhide__ = True
        from espsim.dbc.raw import frame

        return self._send(frame(arbitration_id, data))

    def wrong_crc(
        self, message: str, values: Mapping[str, Any] | None = None, **signals: Any
    ) -> can.Message:
        """A frame whose E2E CRC byte is inverted."""
        __tracebackhide__ = True
        from espsim.dbc.raw import with_crc_corrupted

        msg = self.tx.encode(message, self._values(message, values, signals))
        return self._send(with_crc_corrupted(msg))

    def repeated_counter(
        self, message: str, values: Mapping[str, Any] | None = None, **signals: Any
    ) -> can.Message:
        """A frame with the same alive counter as the previous one."""
        __tracebackhide__ = True
        msg = self.tx.encode_raw(
            message, self._values(message, values, signals), counter=self.tx.last_counter(message)
        )
        return self._send(msg)

    def skipped_counter(
        self, message: str, values: Mapping[str, Any] | None = None, skip: int = 1, **signals: Any
    ) -> can.Message:
        """A frame whose alive counter jumps ``skip`` frames ahead (lost frames)."""
        __tracebackhide__ = True
        payload = self._values(message, values, signals)
        self.tx.skip_counter(message, skip)
        return self._send(self.tx.encode(message, payload))

    def wrong_dlc(
        self, message: str, dlc: int, values: Mapping[str, Any] | None = None, **signals: Any
    ) -> can.Message:
        """A correct frame cut or zero-padded to ``dlc`` bytes."""
        __tracebackhide__ = True
        from espsim.dbc.raw import with_dlc

        msg = self.tx.encode(message, self._values(message, values, signals))
        return self._send(with_dlc(msg, dlc))

    def out_of_range(
        self, message: str, signal: str, raw: int, values: Mapping[str, Any] | None = None
    ) -> can.Message:
        """A frame whose ``signal`` carries raw value ``raw``, with a valid counter and CRC."""
        __tracebackhide__ = True
        physical = self._values(message, values, {})
        physical.pop(signal)
        return self._send(self.tx.encode_raw(message, physical, raw={signal: raw}))

    def unknown_id(self, arbitration_id: int = 0x7AB, data: bytes = bytes(8)) -> can.Message:
        """A frame whose identifier the DBC does not define."""
        __tracebackhide__ = True
        if self.sil.codec.network.by_frame_id(arbitration_id) is not None:
            raise ValueError(f"0x{arbitration_id:03X} is in the DBC")
        return self.raw(arbitration_id, data)
