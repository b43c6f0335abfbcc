"""The tester's side of UDS: udsoncan's client set up for espsim's ECU, its DID codecs, the DTC
names, and a connection for an in-process tester on a lockstep bus.

:class:`SteppedConnection` runs can-isotp's transport without threads on a python-can bus; while
it waits for a response it calls ``step`` (advance a lockstep rig by one poll, or sleep a little
on a real bus) and reads the rig's clock, so udsoncan's P2 timeouts are in simulated time.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from typing import Any

import can
import isotp
import udsoncan
from udsoncan.client import Client
from udsoncan.connections import BaseConnection
from udsoncan.exceptions import TimeoutException

from espsim.dbc.spec import Network
from espsim.ecu.diagnostics import DTCS
from espsim.ecu.uds import dids
from espsim.ecu.uds.link import FUNCTIONAL, REQUEST, RESPONSE, ClockedTransport, isotp_params
from espsim.ecu.uds.link import padding as dbc_padding

DID_NAMES = {
    dids.PART_NUMBER: "part_number",
    dids.SERIAL_NUMBER: "serial_number",
    dids.VIN: "vin",
    dids.SOFTWARE_VERSION: "software_version",
    dids.SPEED: "vehicle_speed_kph",
    dids.YAW_RATE: "yaw_rate_deg_s",
    dids.SIDE_SLIP: "side_slip_deg",
    dids.YAW_RATE_REF: "yaw_rate_ref_deg_s",
    dids.ESP_STATE: "esp_state",
    dids.WHEEL_SPEEDS: "wheel_speeds_kph",
    dids.MASTER_CYLINDER: "master_cylinder_bar",
    dids.LAT_ACCEL: "lat_accel_mps2",
    dids.WHEEL_PRESSURES: "wheel_pressures_bar",
}
"""Every DID of espsim's ECU by the name ``espsim diag read`` prints."""
ESP_STATES = ("Init", "Ready", "Intervening", "Degraded", "Fault", "Off")
_SIGNED = {dids.YAW_RATE, dids.SIDE_SLIP, dids.YAW_RATE_REF, dids.LAT_ACCEL}


def decode_did(did: int, data: bytes) -> object:
    """A DID's data in physical units (None where the ECU sent its invalid value)."""
    if did in dids.ASCII_LENGTHS:
        return data.decode("ascii", "replace").rstrip()
    if did == dids.ESP_STATE:
        return ESP_STATES[data[0]] if data[0] < len(ESP_STATES) else data[0]
    if did in _SIGNED:
        raw = struct.unpack(">h", data)[0]
        return None if raw == -0x8000 else raw / 100
    values = [None if r == 0xFFFF else r / 100 for r in struct.unpack(f">{len(data) // 2}H", data)]
    return values[0] if len(values) == 1 else values


class EspDidCodec(udsoncan.DidCodec):
    """One DID of espsim's ECU for udsoncan: decodes as :func:`decode_did`; encodes text."""

    def __init__(self, did: int) -> None:
        self.did = did

    def encode(self, *args: Any, **kwargs: Any) -> bytes:
        text = str(args[0])
        return text.encode("ascii").ljust(dids.DID_LENGTHS[self.did], b" ")

    def decode(self, payload: bytes) -> Any:
        return decode_did(self.did, payload)

    def __len__(self) -> int:
        return dids.DID_LENGTHS[self.did]


class RawDidCodec(udsoncan.DidCodec):
    """A DID this tool does not know: its data as hex (reads the rest of the response)."""

    def encode(self, *args: Any, **kwargs: Any) -> bytes:
        return bytes.fromhex(str(args[0]))

    def decode(self, payload: bytes) -> Any:
        return payload.hex()

    def __len__(self) -> int:
        raise udsoncan.DidCodec.ReadAllRemainingData


def client_config(p2_s: float = 1.0) -> dict[str, Any]:
    """udsoncan's client configuration for espsim's ECU (P2 client timeout ``p2_s``)."""
    config = dict(udsoncan.configs.default_client_config)
    codecs: dict[int | str, udsoncan.DidCodec] = {did: EspDidCodec(did) for did in dids.DID_LENGTHS}
    codecs["default"] = RawDidCodec()
    config["data_identifiers"] = codecs
    config["p2_timeout"] = p2_s
    config["request_timeout"] = None  # udsoncan's overall timeout is wall time: P2/P2* only
    config["exception_on_negative_response"] = True
    config["dtc_snapshot_did_size"] = 2
    return config


def dtc_code(number: int) -> str:
    """The SAE J2012 text of a 3-byte UDS DTC number (failure type byte ignored): U0126."""
    value = number >> 8
    return f"{'PCBU'[value >> 14]}{(value >> 12) & 0x3}{value & 0xFFF:03X}"


DTC_TEXT = {d.code: d.text for d in DTCS.values()}
"""The ECU's DTCs: J2012 code → text."""


def tester_address(network: Network) -> tuple[isotp.Address, int, int]:
    """The tester's ISO-TP address (tx 0x713, rx 0x77D), the functional ID and the padding."""
    address = isotp.Address(
        isotp.AddressingMode.Normal_11bits,
        txid=network.message(REQUEST).frame_id,
        rxid=network.message(RESPONSE).frame_id,
    )
    return address, network.message(FUNCTIONAL).frame_id, dbc_padding(network)


class SteppedConnection(BaseConnection):
    """udsoncan's connection on ``bus`` through can-isotp's transport, no threads: waiting
    calls ``step()`` and reads ``clock()`` (s) until the response or the timeout."""

    def __init__(
        self,
        bus: can.BusABC,
        network: Network,
        step: Callable[[], None],
        clock: Callable[[], float],
    ) -> None:
        super().__init__("espsim-tester")
        self.bus = bus
        self._step = step
        self._clock = clock
        address, _, pad = tester_address(network)
        self.stack = ClockedTransport(clock, self._rxfn, self._txfn, address, isotp_params(pad))
        self._open = False

    def _rxfn(self, timeout: float) -> isotp.CanMessage | None:
        msg = self.bus.recv(0.0)
        if msg is None:
            return None
        return isotp.CanMessage(
            arbitration_id=msg.arbitration_id,
            data=bytes(msg.data),
            dlc=msg.dlc,
            extended_id=msg.is_extended_id,
        )

    def _txfn(self, msg: isotp.CanMessage) -> None:
        self.bus.send(
            can.Message(
                arbitration_id=msg.arbitration_id, data=bytes(msg.data), is_extended_id=False
            )
        )

    def open(self) -> SteppedConnection:
        self._open = True
        return self

    def close(self) -> None:
        self._open = False

    def is_open(self) -> bool:
        return self._open

    def __exit__(self, *exc: object) -> None:
        self.close()

    def specific_send(self, payload: bytes, timeout: float | None = None) -> None:
        self.stack.send(payload)
        self.stack.process()

    def specific_wait_frame(self, timeout: float | None = None) -> bytes | None:
        deadline = self._clock() + (1.0 if timeout is None else timeout)
        while True:
            self.stack.process()
            if self.stack.available():
                data = self.stack.recv()
                return None if data is None else bytes(data)
            if self._clock() >= deadline:
                raise TimeoutException(f"no response within {timeout} s")  # type: ignore[no-untyped-call]
            self._step()

    def empty_rxqueue(self) -> None:
        """Before a request: drop every response already on the bus, not only those already
        assembled (another tester's responses on 0x77D reach this one too, and would otherwise
        be read as the answer to the next request)."""
        self.stack.process()
        while self.stack.available():
            self.stack.recv()


def stepped_client(
    bus: can.BusABC,
    network: Network,
    step: Callable[[], None],
    clock: Callable[[], float],
    p2_s: float = 1.0,
) -> Client:
    """udsoncan's client over a :class:`SteppedConnection` (open it with ``with``)."""
    config: Any = client_config(p2_s)  # udsoncan's ClientConfig is a TypedDict of its own
    return Client(SteppedConnection(bus, network, step, clock), config=config)


def sleeping_step(seconds: float = 0.0005) -> Callable[[], None]:
    """A ``step`` for a real bus: sleep a little."""
    return lambda: time.sleep(seconds)
