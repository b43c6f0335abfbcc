"""Data identifiers (DIDs) of espsim's UDS server: identification and live data. Pure.

Identification (ASCII, fixed length, padded with spaces): F187 part number (16), F18C serial
number (16), F190 VIN (17, the only writable DID), F195 software version (16, espsim's
package version). Live data, big-endian, scaled integers (saturated at the range; the
"invalid" value where the ECU has no usable value):

======  ===============================  ======================  =========  =======
DID     value                            type, scaling           range      invalid
======  ===============================  ======================  =========  =======
0x0100  vehicle speed (ESP estimate)     uint16, 0.01 km/h       0–655.34   0xFFFF
0x0101  yaw rate (IMU)                   int16, 0.01 deg/s       ±327.67    0x8000
0x0102  side-slip angle (ESP estimate)   int16, 0.01 deg         ±327.67    0x8000
0x0103  yaw-rate reference (ESP)         int16, 0.01 deg/s       ±327.67    0x8000
0x0104  ESP state (ESP_State)            uint8                   0–5        —
0x0105  wheel speeds FL FR RL RR         4 × uint16, 0.01 km/h   0–655.34   0xFFFF
0x0106  master-cylinder pressure         uint16, 0.01 bar        0–655.34   0xFFFF
0x0107  lateral acceleration (IMU)       int16, 0.01 m/s²        ±327.67    0x8000
0x0108  wheel pressures FL FR RL RR      4 × uint16, 0.01 bar    0–655.34   0xFFFF
======  ===============================  ======================  =========  =======

ESP state: 0 Init, 1 Ready, 2 Intervening, 3 Degraded, 4 Fault, 5 Off. The DTC snapshot
record 0x01 holds 0x0100, 0x0101, 0x0107 and 0x0104 in these encodings.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from espsim.dbc.units import KPH_PER_MPS
from espsim.ecu.diagnostics import Snapshot
from espsim.ecu.uds.view import LiveValues

PART_NUMBER = 0xF187
SERIAL_NUMBER = 0xF18C
VIN = 0xF190
SOFTWARE_VERSION = 0xF195
SPEED = 0x0100
YAW_RATE = 0x0101
SIDE_SLIP = 0x0102
YAW_RATE_REF = 0x0103
ESP_STATE = 0x0104
WHEEL_SPEEDS = 0x0105
MASTER_CYLINDER = 0x0106
LAT_ACCEL = 0x0107
WHEEL_PRESSURES = 0x0108

ASCII_LENGTHS = {PART_NUMBER: 16, SERIAL_NUMBER: 16, VIN: 17, SOFTWARE_VERSION: 16}
LIVE_LENGTHS = {
    SPEED: 2,
    YAW_RATE: 2,
    SIDE_SLIP: 2,
    YAW_RATE_REF: 2,
    ESP_STATE: 1,
    WHEEL_SPEEDS: 8,
    MASTER_CYLINDER: 2,
    LAT_ACCEL: 2,
    WHEEL_PRESSURES: 8,
}
DID_LENGTHS: dict[int, int] = {**ASCII_LENGTHS, **LIVE_LENGTHS}
"""Every DID's data length in bytes (a tester's codecs)."""
SNAPSHOT_DIDS = (SPEED, YAW_RATE, LAT_ACCEL, ESP_STATE)
"""The DIDs of DTC snapshot record 0x01, in order."""

EMULATOR_VIN = "ESPSIM0EMULATOR01"
"""The default VIN (17 characters; not a valid production VIN: no check digit)."""

_U16_INVALID = 0xFFFF
_S16_INVALID = -0x8000


@dataclass
class Identification:
    """The ECU's identification strings (ASCII; padded with spaces to their DID lengths)."""

    vin: str = EMULATOR_VIN
    part_number: str = "ESPSIM-ESP-0001"
    serial_number: str = "0000000001"
    software_version: str = ""
    """'' = espsim's installed package version."""


def software_version() -> str:
    """espsim's version as installed (importlib.metadata); '0+unknown' if not installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("espsim")
    except PackageNotFoundError:
        return "0+unknown"


def valid_vin(data: bytes) -> bool:
    """17 characters, each a digit or a capital letter (no ISO 3779 check digit test)."""
    return len(data) == 17 and all(0x30 <= b <= 0x39 or 0x41 <= b <= 0x5A for b in data)


def ascii_field(text: str, length: int) -> bytes:
    """``text`` as ASCII (non-ASCII as '?'), cut or padded with spaces to ``length``."""
    return text.encode("ascii", "replace")[:length].ljust(length, b" ")


def _u16(value: float | None, scale: float) -> int:
    if value is None or not math.isfinite(value):
        return _U16_INVALID
    return min(0xFFFE, max(0, round(value / scale)))


def _s16(value: float | None, scale: float) -> int:
    if value is None or not math.isfinite(value):
        return _S16_INVALID
    return min(0x7FFF, max(-0x7FFF, round(value / scale)))


def speed_bytes(speed_mps: float | None) -> bytes:
    kph = None if speed_mps is None else abs(speed_mps) * KPH_PER_MPS
    return struct.pack(">H", _u16(kph, 0.01))


def deg_bytes(rad: float | None) -> bytes:
    """int16 in 0.01 deg (or deg/s) from rad (rad/s)."""
    return struct.pack(">h", _s16(None if rad is None else math.degrees(rad), 0.01))


def accel_bytes(mps2: float | None) -> bytes:
    return struct.pack(">h", _s16(mps2, 0.01))


def state_bytes(state: int) -> bytes:
    return bytes((min(255, max(0, state)),))


def live_data(did: int, v: LiveValues) -> bytes:
    """The data of live DID ``did`` (one of :data:`LIVE_LENGTHS`)."""
    if did == SPEED:
        return speed_bytes(v.speed_mps)
    if did == YAW_RATE:
        return deg_bytes(v.yaw_rate_rad_s)
    if did == SIDE_SLIP:
        return deg_bytes(v.side_slip_rad)
    if did == YAW_RATE_REF:
        return deg_bytes(v.yaw_rate_ref_rad_s)
    if did == ESP_STATE:
        return state_bytes(v.esp_state)
    if did == WHEEL_SPEEDS:
        wheels = v.wheel_speeds_mps or (None, None, None, None)
        return b"".join(speed_bytes(w) for w in wheels)
    if did == MASTER_CYLINDER:
        return struct.pack(">H", _u16(v.master_cylinder_bar, 0.01))
    if did == LAT_ACCEL:
        return accel_bytes(v.lat_accel_mps2)
    if did == WHEEL_PRESSURES:
        pressures: tuple[float | None, ...] = v.wheel_pressures_bar or (None,) * 4
        return b"".join(struct.pack(">H", _u16(p, 0.01)) for p in pressures)
    raise KeyError(did)


def snapshot_record(snap: Snapshot) -> bytes:
    """DTC snapshot record 0x01's identifiers and data (without record number and count)."""
    return b"".join(
        (
            struct.pack(">H", SPEED),
            speed_bytes(snap.speed_mps),
            struct.pack(">H", YAW_RATE),
            deg_bytes(snap.yaw_rate_rad_s),
            struct.pack(">H", LAT_ACCEL),
            accel_bytes(snap.lat_accel_mps2),
            struct.pack(">H", ESP_STATE),
            state_bytes(snap.esp_state),
        )
    )
