"""AUTOSAR E2E profile 2: CRC-8H2F over bytes 1..n-1 plus a counter-selected data ID.

Layout (AUTOSAR_SWS_E2ELibrary, profile 2): CRC in byte 0, 4-bit alive counter 0..15 in
the low nibble of byte 1. The data ID appended to the CRC input is ``data_ids[counter]``
from a 16-entry list per message, so a frame replayed on another ID or with a counter that
does not belong to its payload fails the check.

The CRC itself comes from :mod:`fastcrc` (CRC-8/AUTOSAR: poly 0x2F, init 0xFF, xorout 0xFF),
which the tests check against cantools' ``cantools.autosar.end_to_end.compute_profile2_crc``.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

from fastcrc import crc8

_crc8h2f = crc8.autosar

COUNTER_MODULO = 16
"""The profile 2 alive counter runs 0..15 and wraps."""

CRC_BYTE = 0
COUNTER_BYTE = 1
COUNTER_MASK = 0x0F


class CounterCheck(enum.Enum):
    """How a received counter relates to the last accepted one."""

    OK = "ok"  # advanced by exactly one
    REPEATED = "repeated"  # same counter again: stale data
    LOST = "lost"  # advanced by 2..max_delta: some frames lost, data still usable
    WRONG_SEQUENCE = "wrong sequence"  # jumped further: data not usable, resynchronise


@dataclass(frozen=True, slots=True)
class Profile2:
    """E2E profile 2 configuration of one message.

    ``max_delta_counter`` is AUTOSAR's MaxDeltaCounter: the largest counter step still
    accepted (1 means no frame may be lost).
    """

    data_ids: tuple[int, ...]
    max_delta_counter: int = 3

    def __post_init__(self) -> None:
        if len(self.data_ids) != COUNTER_MODULO:
            raise ValueError(f"profile 2 needs {COUNTER_MODULO} data IDs, got {len(self.data_ids)}")
        bad = [d for d in self.data_ids if not 0 <= d <= 0xFF]
        if bad:
            raise ValueError(f"profile 2 data IDs must be 0..255, got {bad}")
        if not 1 <= self.max_delta_counter < COUNTER_MODULO:
            raise ValueError(f"max_delta_counter must be 1..15, got {self.max_delta_counter}")

    def crc(self, payload: bytes | bytearray) -> int:
        """CRC-8H2F of ``payload[1:]`` followed by the data ID its counter selects."""
        return profile2_crc(payload, self.data_ids[payload[COUNTER_BYTE] & COUNTER_MASK])

    def check_counter(self, received: int, last: int) -> tuple[CounterCheck, int]:
        """Classify ``received`` against the last accepted counter; returns (check, delta)."""
        delta = (received - last) % COUNTER_MODULO
        if delta == 1:
            return CounterCheck.OK, delta
        if delta == 0:
            return CounterCheck.REPEATED, delta
        if delta <= self.max_delta_counter:
            return CounterCheck.LOST, delta
        return CounterCheck.WRONG_SEQUENCE, delta


def profile2_crc(payload: bytes | bytearray, data_id: int) -> int:
    """CRC-8H2F over ``payload[1:]`` and then ``data_id`` (profile 2's CRC input)."""
    return _crc8h2f(payload[1:] + bytes((data_id,)))


def parse_data_id_list(text: str) -> tuple[int, ...]:
    """Parse a DBC ``E2E_DataIDList`` attribute: 16 comma- or space-separated integers."""
    items: Sequence[str] = text.replace(",", " ").split()
    return tuple(int(item, 0) for item in items)
