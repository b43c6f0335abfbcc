"""ReadDTCInformation (0x19) and ControlDTCSetting (0x85) on the DTC memory. Pure.

0x19 sub-functions: 0x01 number of DTCs by status mask, 0x02 DTCs by status mask, 0x04
snapshot record by DTC number (record 0x01: speed, yaw rate, lateral acceleration and ESP state
at the first failure since the last clear, DIDs 0x0100 0x0101 0x0107 0x0104; 0xFF = all
records), 0x06 extended data by DTC number (record 0x01: occurrence counter, 1 byte, saturated
at 255; 0xFF = all), 0x0A supported DTCs. The status availability mask is 0xFF, the DTC format
ISO 14229-1 (0x01). A DTC matches a mask when ``status & mask`` is not 0.
"""

from __future__ import annotations

import struct

from espsim.ecu.diagnostics import STATUS_AVAILABILITY, DtcMemory, DtcRecord
from espsim.ecu.uds.codes import (
    CONTROL_DTC_SETTING,
    INCORRECT_LENGTH,
    READ_DTC_INFORMATION,
    REQUEST_OUT_OF_RANGE,
    SUBFUNCTION_NOT_SUPPORTED,
    NrcError,
    check_length,
    positive,
)
from espsim.ecu.uds.dids import SNAPSHOT_DIDS, snapshot_record

NUMBER_BY_MASK = 0x01
BY_MASK = 0x02
SNAPSHOT_BY_DTC = 0x04
EXTENDED_DATA_BY_DTC = 0x06
SUPPORTED_DTCS = 0x0A
ISO_14229_1_FORMAT = 0x01
SNAPSHOT_RECORD = 0x01
OCCURRENCE_RECORD = 0x01
ALL_RECORDS = 0xFF
DTC_SETTING_ON = 0x01
DTC_SETTING_OFF = 0x02


def _records(dtcs: DtcMemory | None) -> list[DtcRecord]:
    return [] if dtcs is None else list(dtcs.records.values())


def _dtc_status(rec: DtcRecord) -> bytes:
    return rec.definition.number.to_bytes(3, "big") + bytes((rec.uds_status & STATUS_AVAILABILITY,))


def _by_number(dtcs: DtcMemory | None, raw: bytes) -> DtcRecord:
    number = int.from_bytes(raw, "big")
    for rec in _records(dtcs):
        if rec.definition.number == number:
            return rec
    raise NrcError(REQUEST_OUT_OF_RANGE)


def read_dtc_information(dtcs: DtcMemory | None, req: bytes) -> bytes:
    """The response to 0x19 request ``req`` (or raise its NRC)."""
    if len(req) < 2:
        raise NrcError(INCORRECT_LENGTH)
    sub = req[1]
    if sub in (NUMBER_BY_MASK, BY_MASK):
        check_length(req, 3)
        mask = req[2] & STATUS_AVAILABILITY
        matching = [r for r in _records(dtcs) if r.uds_status & mask]
        if sub == NUMBER_BY_MASK:
            count = struct.pack(">H", len(matching))
            return positive(
                READ_DTC_INFORMATION, sub, STATUS_AVAILABILITY, ISO_14229_1_FORMAT, count
            )
        return positive(
            READ_DTC_INFORMATION, sub, STATUS_AVAILABILITY, b"".join(map(_dtc_status, matching))
        )
    if sub == SUPPORTED_DTCS:
        check_length(req, 2)
        listed = b"".join(map(_dtc_status, _records(dtcs)))
        return positive(READ_DTC_INFORMATION, sub, STATUS_AVAILABILITY, listed)
    if sub in (SNAPSHOT_BY_DTC, EXTENDED_DATA_BY_DTC):
        check_length(req, 6)
        rec = _by_number(dtcs, req[2:5])
        number = req[5]
        wanted = SNAPSHOT_RECORD if sub == SNAPSHOT_BY_DTC else OCCURRENCE_RECORD
        if number not in (wanted, ALL_RECORDS):
            raise NrcError(REQUEST_OUT_OF_RANGE)
        out = positive(READ_DTC_INFORMATION, sub, _dtc_status(rec))
        if sub == EXTENDED_DATA_BY_DTC:
            return out + bytes((OCCURRENCE_RECORD, min(255, rec.occurrences)))
        if rec.snapshot is None:  # never failed since the last clear: no record stored
            return out
        return out + bytes((SNAPSHOT_RECORD, len(SNAPSHOT_DIDS))) + snapshot_record(rec.snapshot)
    raise NrcError(SUBFUNCTION_NOT_SUPPORTED)


def control_dtc_setting(dtcs: DtcMemory | None, req: bytes) -> bytes:
    """0x85: on (0x01) or off (0x02; the memory keeps its statuses, records nothing new). An
    option record, if sent, must be 0xFFFFFF (all groups)."""
    if len(req) not in (2, 5):
        raise NrcError(INCORRECT_LENGTH)
    setting = req[1]
    if setting not in (DTC_SETTING_ON, DTC_SETTING_OFF):
        raise NrcError(SUBFUNCTION_NOT_SUPPORTED)
    if len(req) == 5 and req[2:5] != b"\xff\xff\xff":
        raise NrcError(REQUEST_OUT_OF_RANGE)
    if dtcs is not None:
        dtcs.recording = setting == DTC_SETTING_ON
    return positive(CONTROL_DTC_SETTING, setting)
