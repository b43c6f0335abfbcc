"""The ``faults`` fixture's helper: one method per fault kind, on the SIL's fault injector.

Imported by the pytest plugin at start-up, so it imports nothing heavy: the fault classes
(:mod:`espsim.hil.testing.faults`) are plain dataclasses.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from espsim.hil.testing.faults import (
    Babble,
    BitFlip,
    BusOff,
    CorruptCrc,
    CounterPolicy,
    Delay,
    Drop,
    Fault,
    Freeze,
    FreezeCounter,
    Gain,
    Noise,
    Offset,
    StuckAt,
)

if TYPE_CHECKING:
    from espsim.hil.testing.injector import ScheduledFault
    from espsim.hil.testing.sil import Sil

__all__ = ["Faults"]


class Faults:
    """Time-scheduled faults on the way from the plant to the ECU (and back).

    Every fault starts at ``start`` (s of simulated time) and lasts ``duration`` seconds or
    ``count`` frames (neither: until the end of the test), then is undone. Each method returns
    the scheduled fault (``.fault``, and ``.hits``: the frames it has acted on so far).
    """

    def __init__(self, sil: Sil) -> None:
        self.sil = sil

    def add(self, fault: Fault) -> ScheduledFault:
        """Schedule any fault of :mod:`espsim.hil.testing.faults`."""
        __tracebackhide__ = True
        return self.sil.injector.add(fault)

    def drop(
        self, message: str, start: float, duration: float | None = None, count: int | None = None
    ) -> ScheduledFault:
        """The message stops arriving (a timeout)."""
        __tracebackhide__ = True
        return self.add(Drop(message=message, start_s=start, duration_s=duration, count=count))

    def delay(
        self,
        message: str,
        delay_s: float,
        start: float,
        duration: float | None = None,
        count: int | None = None,
    ) -> ScheduledFault:
        """Every frame arrives ``delay_s`` (s) later."""
        __tracebackhide__ = True
        return self.add(
            Delay(message=message, delay_s=delay_s, start_s=start, duration_s=duration, count=count)
        )

    def freeze_counter(
        self, message: str, start: float, duration: float | None = None, count: int | None = None
    ) -> ScheduledFault:
        """The alive counter stays at its value at the start (CANoe: last valid counter)."""
        __tracebackhide__ = True
        return self.add(
            FreezeCounter(message=message, start_s=start, duration_s=duration, count=count)
        )

    def corrupt_crc(
        self, message: str, start: float, duration: float | None = None, count: int | None = None
    ) -> ScheduledFault:
        """The CRC byte inverted."""
        __tracebackhide__ = True
        return self.add(
            CorruptCrc(message=message, start_s=start, duration_s=duration, count=count)
        )

    def bit_flip(
        self,
        message: str,
        bit: int,
        start: float,
        duration: float | None = None,
        count: int | None = None,
    ) -> ScheduledFault:
        """Payload bit ``bit`` inverted on the wire (the CRC no longer matches)."""
        __tracebackhide__ = True
        return self.add(
            BitFlip(message=message, bit=bit, start_s=start, duration_s=duration, count=count)
        )

    def value(
        self,
        message: str,
        signal: str,
        value: float,
        start: float,
        duration: float | None = None,
        count: int | None = None,
        counter: CounterPolicy = "continue",
    ) -> ScheduledFault:
        """The signal stuck at ``value`` (correct CRC; counter ``continue`` or ``freeze``)."""
        __tracebackhide__ = True
        return self.add(
            StuckAt(
                message=message,
                signal=signal,
                value=value,
                counter=counter,
                start_s=start,
                duration_s=duration,
                count=count,
            )
        )

    def freeze(
        self,
        message: str,
        signal: str,
        start: float,
        duration: float | None = None,
        count: int | None = None,
        counter: CounterPolicy = "continue",
    ) -> ScheduledFault:
        """The signal stuck at its value at the start."""
        __tracebackhide__ = True
        return self.add(
            Freeze(
                message=message,
                signal=signal,
                counter=counter,
                start_s=start,
                duration_s=duration,
                count=count,
            )
        )

    def offset(
        self,
        message: str,
        signal: str,
        offset: float,
        start: float,
        duration: float | None = None,
        count: int | None = None,
    ) -> ScheduledFault:
        """``offset`` (the signal's unit) added."""
        __tracebackhide__ = True
        return self.add(
            Offset(
                message=message,
                signal=signal,
                offset=offset,
                start_s=start,
                duration_s=duration,
                count=count,
            )
        )

    def gain(
        self,
        message: str,
        signal: str,
        gain: float,
        start: float,
        duration: float | None = None,
        count: int | None = None,
    ) -> ScheduledFault:
        """The signal multiplied by ``gain``."""
        __tracebackhide__ = True
        return self.add(
            Gain(
                message=message,
                signal=signal,
                gain=gain,
                start_s=start,
                duration_s=duration,
                count=count,
            )
        )

    def random(
        self,
        message: str,
        signal: str,
        std: float,
        start: float,
        duration: float | None = None,
        count: int | None = None,
    ) -> ScheduledFault:
        """Seeded Gaussian noise of ``std`` (signal unit) added."""
        __tracebackhide__ = True
        return self.add(
            Noise(
                message=message,
                signal=signal,
                std=std,
                start_s=start,
                duration_s=duration,
                count=count,
            )
        )

    def babble(
        self,
        start: float,
        duration: float | None = None,
        frame_id: int = 0x000,
        rate_hz: float = 4500.0,
        data: bytes = bytes(8),
    ) -> ScheduledFault:
        """A babbling node floods ``frame_id`` at full bus rate: every frame with a higher
        identifier loses arbitration for as long as it lasts."""
        __tracebackhide__ = True
        return self.add(
            Babble(
                frame_id=frame_id, rate_hz=rate_hz, data=data, start_s=start, duration_s=duration
            )
        )

    def kill(self, process: str, start: float, duration: float | None = None) -> None:
        """Kill the ``plant`` or ``ecu`` process at ``start``; restart it after ``duration``
        (process mode only)."""
        __tracebackhide__ = True
        kill = getattr(self.sil, "kill", None)
        if kill is None:
            raise pytest.UsageError(
                "faults.kill needs real processes: "
                "@pytest.mark.sil(mode='processes') or --sil-processes"
            )
        kill(process, start, duration)

    def bus_off(self, node: str, start: float, duration: float | None = None) -> ScheduledFault:
        """A node (SAS, IMU, WSS, HCU, ESP) goes bus-off: none of its frames arrive."""
        __tracebackhide__ = True
        return self.add(BusOff(node=node, start_s=start, duration_s=duration))
