"""AUTOSAR E2E profile 2: CRC-8H2F over bytes 1..n-1 plus a counter-selected data ID, and the
receiver's check (``E2E_P02Check``).

Layout (AUTOSAR_SWS_E2ELibrary, profile 2): CRC in byte 0, 4-bit alive counter 0..15 in
the low nibble of byte 1. The data ID appended to the CRC input is ``data_ids[counter]``
from a 16-entry list per message, so a frame replayed on another ID or with a counter that
does not belong to its payload fails the check.

The CRC itself comes from :mod:`fastcrc` (CRC-8/AUTOSAR: poly 0x2F, init 0xFF, xorout 0xFF),
which the tests check against cantools' ``cantools.autosar.end_to_end.compute_profile2_crc``.

:meth:`P02CheckState.check` is ``E2E_P02Check`` as AUTOSAR_SWS_E2ELibrary (R4.2 to R19-11)
specifies it, followed here step by step as Elektrobit's and Arctic Core's open
implementations of ``E2E_P02Check`` do (read for this, not copied):

* every call first widens ``MaxDeltaCounter`` by one (up to 15): a check per receive cycle
  without a valid frame tolerates one more lost frame;
* no new data: ``NONEWDATA``, ``NoNewOrRepeatedDataCounter`` + 1;
* wrong CRC: ``WRONGCRC`` (nothing else changes);
* first valid frame: ``INITIAL`` (``LastValidCounter`` taken, ``MaxDeltaCounter`` reset);
* delta 0: ``REPEATED``, ``NoNewOrRepeatedDataCounter`` + 1;
* delta 1, or 2..``MaxDeltaCounter`` (``LostData`` = delta − 1): ``OK`` or ``OKSOMELOST``, but
  ``SYNC`` while ``SyncCounter`` > 0 (it counts down), and ``SYNC`` with ``SyncCounter`` set
  to ``SyncCounterInit`` when more than ``MaxNoNewOrRepeatedData`` checks in a row had no new
  or repeated data; ``NoNewOrRepeatedDataCounter`` is then reset;
* delta above ``MaxDeltaCounter``: ``WRONGSEQUENCE``, ``SyncCounter`` = ``SyncCounterInit``;
  with ``SyncCounterInit`` > 0 the receiver resynchronises on this frame (so the next
  ``SyncCounterInit`` frames in sequence are ``SYNC``, not ``OK``), with 0 it keeps its last
  valid counter (the ASR 4.0 Rev 3 behaviour).

``MaxDeltaCounterInit`` is AUTOSAR's: after a valid frame with counter 1 and an init of 1, the
next check accepts counters 2 and 3 (one widening step), not 4.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

from fastcrc import crc8

_crc8h2f = crc8.autosar

COUNTER_MODULO = 16
"""The profile 2 alive counter runs 0..15 and wraps."""
COUNTER_MAX = COUNTER_MODULO - 1
"""Largest counter value; also where ``MaxDeltaCounter`` and the no-new-data count saturate."""

CRC_BYTE = 0
COUNTER_BYTE = 1
COUNTER_MASK = 0x0F

DEFAULT_MAX_DELTA_COUNTER_INIT = 2
"""A jump of up to 3 (2 frames lost) is accepted when the check runs once per frame."""
DEFAULT_MAX_NO_NEW_OR_REPEATED_DATA = 2
"""Two checks in a row without new data (or with a repeated counter) are tolerated."""
DEFAULT_SYNC_COUNTER_INIT = 2
"""After a wrong sequence, two frames in sequence before the data is trusted again."""


class P02Status(enum.Enum):
    """``E2E_P02CheckStatusType``: the result of one profile 2 check."""

    OK = "OK"
    NONEWDATA = "NONEWDATA"
    WRONGCRC = "WRONGCRC"
    SYNC = "SYNC"
    INITIAL = "INITIAL"
    REPEATED = "REPEATED"
    OKSOMELOST = "OKSOMELOST"
    WRONGSEQUENCE = "WRONGSEQUENCE"

    __hash__ = object.__hash__  # members are singletons; Enum's own hash is Python code


@dataclass(frozen=True, slots=True)
class Profile2:
    """E2E profile 2 configuration of one message (``E2E_P02ConfigType``).

    ``max_delta_counter_init`` (0..15), ``max_no_new_or_repeated_data`` (0..14) and
    ``sync_counter_init`` (0..15) are the check's AUTOSAR parameters of the same names.
    """

    data_ids: tuple[int, ...]
    max_delta_counter_init: int = DEFAULT_MAX_DELTA_COUNTER_INIT
    max_no_new_or_repeated_data: int = DEFAULT_MAX_NO_NEW_OR_REPEATED_DATA
    sync_counter_init: int = DEFAULT_SYNC_COUNTER_INIT

    def __post_init__(self) -> None:
        if len(self.data_ids) != COUNTER_MODULO:
            raise ValueError(f"profile 2 needs {COUNTER_MODULO} data IDs, got {len(self.data_ids)}")
        bad = [d for d in self.data_ids if not 0 <= d <= 0xFF]
        if bad:
            raise ValueError(f"profile 2 data IDs must be 0..255, got {bad}")
        for name, value, high in (
            ("max_delta_counter_init", self.max_delta_counter_init, COUNTER_MAX),
            ("max_no_new_or_repeated_data", self.max_no_new_or_repeated_data, COUNTER_MAX - 1),
            ("sync_counter_init", self.sync_counter_init, COUNTER_MAX),
        ):
            if not 0 <= value <= high:
                raise ValueError(f"{name} must be 0..{high}, got {value}")

    def crc(self, payload: bytes | bytearray) -> int:
        """CRC-8H2F of ``payload[1:]`` followed by the data ID its counter selects."""
        return profile2_crc(payload, self.data_ids[payload[COUNTER_BYTE] & COUNTER_MASK])


class P02CheckState:
    """``E2E_P02CheckStateType`` of one message at one receiver, as ``E2E_P02CheckInit``
    leaves it; :meth:`check` is ``E2E_P02Check``."""

    __slots__ = (
        "last_valid_counter",
        "lost_data",
        "max_delta_counter",
        "new_data_available",
        "no_new_or_repeated_data_counter",
        "status",
        "sync_counter",
        "wait_for_first_data",
    )

    def __init__(self) -> None:
        self.last_valid_counter = 0
        self.max_delta_counter = 0
        self.wait_for_first_data = True
        self.new_data_available = True
        """Set by the caller before each :meth:`check`: a frame arrived since the last one."""
        self.lost_data = 0
        self.status = P02Status.NONEWDATA
        self.sync_counter = 0
        self.no_new_or_repeated_data_counter = 0

    def check(self, config: Profile2, crc_ok: bool, counter: int) -> P02Status:
        """One check: of a frame (``new_data_available``) whose CRC matched (``crc_ok``) and
        whose alive counter is ``counter``; or, without new data, of nothing."""
        if self.new_data_available:
            return self.check_frame(config, crc_ok, counter)
        if self.max_delta_counter < COUNTER_MAX:
            self.max_delta_counter += 1
        self._no_new_or_repeated()
        self.status = P02Status.NONEWDATA
        return P02Status.NONEWDATA

    def check_frame(self, config: Profile2, crc_ok: bool, counter: int) -> P02Status:
        """:meth:`check` with new data (the per-frame path, in one function)."""
        if self.max_delta_counter < COUNTER_MAX:
            self.max_delta_counter += 1
        if not crc_ok:
            status = P02Status.WRONGCRC
        elif self.wait_for_first_data:
            self.wait_for_first_data = False
            self.max_delta_counter = config.max_delta_counter_init
            self.last_valid_counter = counter
            status = P02Status.INITIAL
        else:
            delta = (counter - self.last_valid_counter) % COUNTER_MODULO
            if delta > self.max_delta_counter:
                self.no_new_or_repeated_data_counter = 0
                self.sync_counter = config.sync_counter_init
                if config.sync_counter_init > 0:
                    self.max_delta_counter = config.max_delta_counter_init
                    self.last_valid_counter = counter
                status = P02Status.WRONGSEQUENCE
            elif delta == 0:
                self._no_new_or_repeated()
                status = P02Status.REPEATED
            else:
                self.max_delta_counter = config.max_delta_counter_init
                self.last_valid_counter = counter
                self.lost_data = delta - 1
                if self.no_new_or_repeated_data_counter > config.max_no_new_or_repeated_data:
                    self.sync_counter = config.sync_counter_init
                    status = P02Status.SYNC
                elif self.sync_counter > 0:
                    self.sync_counter -= 1
                    status = P02Status.SYNC
                else:
                    status = P02Status.OK if delta == 1 else P02Status.OKSOMELOST
                self.no_new_or_repeated_data_counter = 0
        self.status = status
        return status

    def _no_new_or_repeated(self) -> None:
        if self.no_new_or_repeated_data_counter < COUNTER_MAX:
            self.no_new_or_repeated_data_counter += 1


def profile2_crc(payload: bytes | bytearray, data_id: int) -> int:
    """CRC-8H2F over ``payload[1:]`` and then ``data_id`` (profile 2's CRC input)."""
    return _crc8h2f(payload[1:] + bytes((data_id,)))


def parse_data_id_list(text: str) -> tuple[int, ...]:
    """Parse a DBC ``E2E_DataIDList`` attribute: 16 comma- or space-separated integers."""
    items: Sequence[str] = text.replace(",", " ").split()
    return tuple(int(item, 0) for item in items)
