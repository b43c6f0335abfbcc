"""The UDS server's configuration (timing, identification, security, non-volatile memory)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from espsim.ecu.uds.dids import Identification


@dataclass
class UdsConfig:
    """Everything the UDS server is set up with; the defaults are espsim's ECU's."""

    identification: Identification = field(default_factory=Identification)
    p2_s: float = 0.050
    """P2server_max: the server answers within this (or sends 0x78), s"""
    p2_star_s: float = 5.0
    """P2*server_max: after a 0x78 the final response comes within this, s"""
    s3_s: float = 5.0
    """S3server: a non-default session without a request for this long ends, s"""
    security_seed: int | None = None
    """Seeds the SecurityAccess seed generator (tests); None: from the OS."""
    security_delay_s: float = 10.0
    """After three wrong keys, seed requests get 0x37 for this long, s"""
    dtc_file: Path | str | None = None
    """Non-volatile DTC memory (JSON): loaded at start, saved on change; None: none."""
    nvm_write_s: float = 0.1
    """The emulated time of a DTC clear's NVM write (longer than P2: 0x78 first), s"""
    nvm_save_interval_s: float = 1.0
    """Changes of the DTC memory are saved at most this often, s"""
    max_response_bytes: int = 4095
    """Longer responses are refused with 0x14 (the ISO-TP limit of classic CAN)."""
    actuator_max_bar: float = 100.0
    actuator_max_s: float = 60.0
