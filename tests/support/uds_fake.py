"""A stand-in ECU for the UDS server's tests (:class:`~espsim.ecu.uds.view.EcuDiagnostics`)
and udsoncan decoding helpers."""

from __future__ import annotations

import struct
from typing import Any

import udsoncan
from udsoncan import Response
from udsoncan.common.DidCodec import DidCodec

from espsim.ecu.diagnostics import DtcMemory
from espsim.ecu.uds import UdsConfig, UdsServer
from espsim.ecu.uds.view import LiveValues

LIVE = LiveValues(
    speed_mps=25.0,
    yaw_rate_rad_s=0.2,
    side_slip_rad=-0.01,
    yaw_rate_ref_rad_s=0.25,
    lat_accel_mps2=-4.5,
    esp_state=2,
    wheel_speeds_mps=(24.9, 25.1, None, 25.0),
    master_cylinder_bar=12.5,
    wheel_pressures_bar=(12.5, 40.0, 0.0, 3.25),
)


class FakeEcu:
    """An ECU whose values the test sets; records resets and the actuator test."""

    def __init__(self) -> None:
        self.dtcs: DtcMemory | None = DtcMemory(0.5)
        self.values = LIVE
        self.stands = True
        self.resets = 0
        self.test: tuple[int, float, float] | None = None
        self.refuse = False

    def live(self) -> LiveValues:
        return self.values

    def standstill(self) -> bool:
        return self.stands

    def reset(self) -> None:
        self.resets += 1

    def start_actuator_test(self, wheel: int, pressure_bar: float, end_s: float) -> bool:
        if self.refuse:
            return False
        self.test = (wheel, pressure_bar, end_s)
        return True

    def stop_actuator_test(self) -> None:
        self.test = None

    def actuator_test_running(self) -> bool:
        return self.test is not None


def server(ecu: FakeEcu | None = None, **config: Any) -> tuple[UdsServer, FakeEcu]:
    ecu = ecu if ecu is not None else FakeEcu()
    config.setdefault("security_seed", 1234)
    return UdsServer(ecu, UdsConfig(**config)), ecu


def ask(srv: UdsServer, hexreq: str, now: float = 0.0, functional: bool = False) -> str | None:
    """The response to a hex request as hex (None: no response)."""
    out = srv.handle(bytes.fromhex(hexreq), now, functional=functional)
    return None if out is None else out.hex()


def nrc(srv: UdsServer, hexreq: str, now: float = 0.0) -> int:
    """The NRC a request is refused with (fails if it is accepted)."""
    out = srv.handle(bytes.fromhex(hexreq), now)
    assert out is not None and len(out) == 3 and out[0] == 0x7F, out
    assert out[1] == int(hexreq[:2], 16)
    return out[2]


def positive(payload: bytes | None) -> Response:
    """udsoncan's view of a positive response."""
    assert payload is not None
    response = Response.from_payload(payload)
    assert response.valid and response.positive, payload.hex()
    return response


def unlock(srv: UdsServer, now: float = 0.0) -> None:
    """Extended session and SecurityAccess level 1 (the emulator's key)."""
    from espsim.ecu.uds.security import emulator_key

    assert ask(srv, "1003", now) is not None
    seed = srv.handle(bytes.fromhex("2701"), now)
    assert seed is not None and seed[:2] == b"\x67\x01"
    key = emulator_key(int.from_bytes(seed[2:6], "big")).to_bytes(4, "big")
    assert srv.handle(b"\x27\x02" + key, now) == b"\x67\x02"


class Scaled(DidCodec):
    """A udsoncan codec of one scaled integer (``fmt``: a struct format of one value)."""

    def __init__(self, fmt: str, scale: float) -> None:
        self.fmt, self.scale = fmt, scale

    def decode(self, string_bin: bytes) -> Any:
        return float(struct.unpack(self.fmt, string_bin)[0]) * self.scale

    def __len__(self) -> int:
        return struct.calcsize(self.fmt)


SNAPSHOT_CODECS = {
    0x0100: Scaled(">H", 0.01),
    0x0101: Scaled(">h", 0.01),
    0x0107: Scaled(">h", 0.01),
    0x0104: Scaled(">B", 1.0),
}
"""DTC snapshot record 0x01's DIDs: km/h, deg/s, m/s², ESP state."""

__all__ = [
    "SNAPSHOT_CODECS",
    "FakeEcu",
    "Scaled",
    "ask",
    "nrc",
    "positive",
    "server",
    "udsoncan",
    "unlock",
]
