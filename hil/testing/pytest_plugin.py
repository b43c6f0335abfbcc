"""pytest plugin: ``sil``, ``can_bus``, ``frames`` and ``faults`` fixtures.

Registered through the ``pytest11`` entry point, so any project with espsim installed has them::

    @pytest.mark.sil(scenario="sine-with-dwell", vehicle="article", calibration="article")
    def test_sas_timeout(sil, faults):
        faults.drop("SAS_SteeringAngle", start=1.0)
        sil.expect_dtc("U0126", within=1.1)
        sil.expect_state("Degraded", within=0.1)

``@pytest.mark.sil(...)`` takes the fields of :class:`espsim.hil.testing.sil.SilConfig`. Every
``sil`` gets its own bus channels and is torn down afterwards; the fixture fails the test when
threads, child processes or virtual bus channels are left behind.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, Any

import pytest

from espsim.dbc.e2e import COUNTER_MODULO
from espsim.hil.loop.procfs import child_processes
from espsim.hil.testing.fault_schedule import Faults

if TYPE_CHECKING:  # the plugin loads with every pytest run: the SIL only when a test asks
    import can

    from espsim.hil.testing.sil import Sil

__all__ = ["Faults", "Frames"]


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("espsim")
    group.addoption(
        "--sil-processes",
        action="store_true",
        help="run every sil fixture with real plant and ECU processes",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "sil(**config): configure the sil fixture (espsim.hil.testing.sil.SilConfig fields; "
        "mode='processes' for real plant and ECU processes)",
    )


def _children() -> set[int]:
    """This process's living (not zombie) children."""
    return {pid for pid, state in child_processes(os.getpid()).items() if state != "Z"}


def _virtual_channels() -> set[str]:
    from can.interfaces import virtual

    return {str(c) for c in virtual.channels}


@pytest.fixture
def sil(request: pytest.FixtureRequest) -> Iterator[Sil]:
    """A plant + ECU pair in lockstep, started on first use; leaks fail the test."""
    from espsim.hil.testing.sil import Sil, SilConfig

    marker = request.node.get_closest_marker("sil")
    config = SilConfig(**(marker.kwargs if marker else {}))
    if request.config.getoption("--sil-processes", default=False):
        config.mode = "processes"
    if config.mode not in ("lockstep", "processes"):
        raise pytest.UsageError(f"sil mode must be lockstep or processes, not {config.mode!r}")
    threads_before = set(threading.enumerate())
    children_before = _children() if os.path.isdir("/proc") else set()
    if config.mode == "processes":
        from espsim.hil.testing.sil_processes import ProcessSil

        rig: Sil = ProcessSil(config)
    else:
        rig = Sil(config)
    try:
        yield rig
    finally:
        rig.stop()
    leaks = []
    deadline = time.monotonic() + 1.0
    while True:
        threads = [t for t in threading.enumerate() if t not in threads_before and t.is_alive()]
        children = (_children() - children_before) if os.path.isdir("/proc") else set()
        if not (threads or children) or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    if threads:
        leaks.append("threads " + ", ".join(t.name for t in threads))
    if children:
        leaks.append("child processes " + ", ".join(map(str, sorted(children))))
    channels = sorted(c for c in _virtual_channels() if c.startswith(rig.channel))
    server = getattr(rig, "_server", None)
    if server is not None:
        leaks.append("the bus server (still running)")
    if channels:
        leaks.append("virtual bus channels " + ", ".join(channels))
    if leaks:
        pytest.fail(f"the test left behind: {'; '.join(leaks)}", pytrace=False)


@pytest.fixture
def can_bus(sil: Sil) -> can.BusABC:
    """A python-can bus on the ECU's side of the SIL: what you send, the ECU receives."""
    sil.start()
    assert sil.can_bus is not None
    return sil.can_bus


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
        return self._send(self.tx.encode(message, self._values(message, values, signals)))

    def raw(self, arbitration_id: int, data: bytes) -> can.Message:
        """Any identifier, any bytes."""
        from espsim.dbc.raw import frame

        return self._send(frame(arbitration_id, data))

    def wrong_crc(
        self, message: str, values: Mapping[str, Any] | None = None, **signals: Any
    ) -> can.Message:
        from espsim.dbc.raw import with_crc_corrupted

        msg = self.tx.encode(message, self._values(message, values, signals))
        return self._send(with_crc_corrupted(msg))

    def repeated_counter(
        self, message: str, values: Mapping[str, Any] | None = None, **signals: Any
    ) -> can.Message:
        msg = self.tx.encode_raw(
            message, self._values(message, values, signals), counter=self.tx.last_counter(message)
        )
        return self._send(msg)

    def skipped_counter(
        self, message: str, values: Mapping[str, Any] | None = None, skip: int = 1, **signals: Any
    ) -> can.Message:
        payload = self._values(message, values, signals)
        self.tx.skip_counter(message, skip)
        return self._send(self.tx.encode(message, payload))

    def wrong_dlc(
        self, message: str, dlc: int, values: Mapping[str, Any] | None = None, **signals: Any
    ) -> can.Message:
        from espsim.dbc.raw import with_dlc

        msg = self.tx.encode(message, self._values(message, values, signals))
        return self._send(with_dlc(msg, dlc))

    def out_of_range(
        self, message: str, signal: str, raw: int, values: Mapping[str, Any] | None = None
    ) -> can.Message:
        """A frame whose ``signal`` carries raw value ``raw``, with a valid counter and CRC."""
        physical = self._values(message, values, {})
        physical.pop(signal)
        return self._send(self.tx.encode_raw(message, physical, raw={signal: raw}))

    def unknown_id(self, arbitration_id: int = 0x7AB, data: bytes = bytes(8)) -> can.Message:
        if self.sil.codec.network.by_frame_id(arbitration_id) is not None:
            raise ValueError(f"0x{arbitration_id:03X} is in the DBC")
        return self.raw(arbitration_id, data)


@pytest.fixture
def frames(sil: Sil) -> Frames:
    """Send frames on the SIL bus by name, correct or deliberately broken."""
    return Frames(sil)


@pytest.fixture
def faults(sil: Sil) -> Faults:
    """Schedule faults on the SIL bus."""
    return Faults(sil)
