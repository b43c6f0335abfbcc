"""UDS DTC services (0x19, 0x14, 0x85) over the DTC memory, and its non-volatile file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from uds_fake import SNAPSHOT_CODECS, FakeEcu, ask, nrc, positive, server
from udsoncan import Dtc, services

from espsim.dbc.errors import EspsimError
from espsim.ecu.diagnostics import DTCS, DtcMemory, Snapshot
from espsim.ecu.uds.nvm import DtcStore

Sub = services.ReadDTCInformation.Subfunction
U0126 = DTCS["sas_lost"].number  # 0xC12600


def _failed_memory(ecu: FakeEcu) -> DtcMemory:
    memory = ecu.dtcs
    assert memory is not None
    memory.environment = Snapshot(20.0, math.radians(-5.0), 3.25, 1)
    for k in range(60):  # U0126 fails for 0.6 s (confirmed after 0.5 s); the rest pass
        for key in DTCS:
            memory.report(key, key == "sas_lost", 1.0 + k * 0.01)
        memory.environment = Snapshot(0.0, 0.0, 0.0, 3)  # later values: not the snapshot
    return memory


def test_status_bits_by_mask_and_count() -> None:
    srv, ecu = server()
    # nothing tested yet: every DTC "test not completed since clear / this cycle"
    count = positive(srv.handle(b"\x19\x01\xff", 0.0))
    data = services.ReadDTCInformation.interpret_response(count, Sub.reportNumberOfDTCByStatusMask)
    assert data.service_data.dtc_count == len(DTCS)
    assert data.service_data.status_availability.get_byte_as_int() == 0xFF
    assert ask(srv, "190109") == "5901ff010000"  # testFailed | confirmed: none
    _failed_memory(ecu)
    response = positive(srv.handle(b"\x19\x02\x09", 0.0))
    dtcs = services.ReadDTCInformation.interpret_response(
        response, Sub.reportDTCByStatusMask
    ).service_data.dtcs
    assert [d.id for d in dtcs] == [U0126]
    status = dtcs[0].status
    assert status.test_failed and status.confirmed and status.pending
    assert status.test_failed_this_operation_cycle and status.test_failed_since_last_clear
    assert status.warning_indicator_requested
    assert not status.test_not_completed_since_last_clear
    assert not status.test_not_completed_this_operation_cycle
    passed = ask(srv, "190240")  # testNotCompletedThisOperationCycle: every DTC was tested
    assert passed == "5902ff"


def test_snapshot_record_holds_the_values_at_the_first_failure() -> None:
    srv, ecu = server()
    _failed_memory(ecu)
    for record in ("01", "ff"):
        payload = srv.handle(bytes.fromhex(f"1904{U0126:06x}{record}"), 0.0)
        response = positive(payload)
        dtc = services.ReadDTCInformation.interpret_response(
            response, Sub.reportDTCSnapshotRecordByDTCNumber, didconfig=SNAPSHOT_CODECS
        ).service_data.dtcs[0]
        assert dtc.id == U0126
        values = {s.did: s.data for s in dtc.snapshots}
        assert all(s.record_number == 1 for s in dtc.snapshots)
        assert values[0x0100] == pytest.approx(72.0)  # 20 m/s in km/h
        assert values[0x0101] == pytest.approx(-5.0)
        assert values[0x0107] == pytest.approx(3.25)
        assert values[0x0104] == 1  # Ready when it first failed
    never = DTCS["ems_lost"].number
    assert ask(srv, f"1904{never:06x}01") == f"5904{never:06x}00"  # passed: no record
    assert nrc(srv, f"1904{U0126:06x}02") == 0x31
    assert nrc(srv, "1904123456 01".replace(" ", "")) == 0x31
    assert nrc(srv, f"1904{U0126:06x}") == 0x13


def test_extended_data_occurrences_and_supported_dtcs() -> None:
    srv, ecu = server()
    memory = _failed_memory(ecu)
    memory.report("sas_lost", False, 2.0)
    memory.report("sas_lost", True, 2.1)  # a second occurrence
    response = positive(srv.handle(bytes.fromhex(f"1906{U0126:06x}01"), 0.0))
    dtc = services.ReadDTCInformation.interpret_response(
        response, Sub.reportDTCExtendedDataRecordByDTCNumber, extended_data_size=1
    ).service_data.dtcs[0]
    assert dtc.extended_data[0].record_number == 1
    assert dtc.extended_data[0].raw_data == b"\x02"
    assert nrc(srv, f"1906{U0126:06x}10") == 0x31
    supported = positive(srv.handle(b"\x19\x0a", 0.0))
    listed = services.ReadDTCInformation.interpret_response(
        supported, Sub.reportSupportedDTCs
    ).service_data.dtcs
    assert sorted(d.id for d in listed) == sorted(d.number for d in DTCS.values())
    assert nrc(srv, "1903") == 0x12
    assert nrc(srv, "19") == 0x13
    assert nrc(srv, "1902") == 0x13


def test_clear_answers_response_pending_then_clears_from_poll() -> None:
    srv, ecu = server()
    memory = _failed_memory(ecu)
    assert ask(srv, "14ffffff", 3.0) == "7f1478"  # the NVM write takes 0.1 s > P2
    assert memory.stored()  # not yet
    assert ask(srv, "3e00", 3.01) == "7f3e21"  # busy meanwhile
    assert srv.poll(3.05) == []
    final = srv.poll(3.1)
    assert final == [b"\x54"]
    services.ClearDiagnosticInformation.interpret_response(positive(final[0]))
    assert memory.stored() == []
    assert nrc(srv, "14000100") == 0x31  # a group: espsim clears only all
    assert nrc(srv, "14ffff") == 0x13
    fast, fast_ecu = server(nvm_write_s=0.0)
    _failed_memory(fast_ecu)
    assert ask(fast, "14ffffff") == "54"


def test_control_dtc_setting_off_freezes_the_memory() -> None:
    srv, ecu = server()
    memory = ecu.dtcs
    assert memory is not None
    assert nrc(srv, "8502") == 0x7F  # default session
    ask(srv, "1003")
    response = positive(srv.handle(b"\x85\x02", 0.0))
    assert (
        services.ControlDTCSetting.interpret_response(response).service_data.setting_type_echo == 2
    )
    memory.report("sas_lost", True, 1.0)
    assert memory.stored() == []  # not recorded while off
    assert ask(srv, "8501") == "c501"
    memory.report("sas_lost", True, 1.1)
    assert [r.definition.code for r in memory.stored()] == ["U0126"]
    assert ask(srv, "8582") is None
    assert not memory.recording
    ask(srv, "1001")  # the default session switches DTC setting back on
    assert memory.recording
    ask(srv, "1003")
    assert ask(srv, "8502ffffff") == "c502"
    assert nrc(srv, "8502000001") == 0x31
    assert nrc(srv, "850200") == 0x13
    assert nrc(srv, "8503") == 0x12


def test_the_memory_survives_a_restart_through_its_file(tmp_path: Path) -> None:
    path = tmp_path / "nvm" / "dtcs.json"
    srv, ecu = server(dtc_file=path, nvm_save_interval_s=0.5)
    _failed_memory(ecu)
    srv.poll(2.0)
    assert path.exists()
    ask(srv, "1003")
    vin = b"WVWZZZ1JZXW000001"
    assert srv.handle(b"\x2e\xf1\x90" + vin, 2.0) == b"\x6e\xf1\x90"
    # a new ECU process: the same file
    again, ecu2 = server(dtc_file=path)
    memory = ecu2.dtcs
    assert memory is not None
    rec = memory.records["sas_lost"]
    assert rec.confirmed and rec.occurrences == 1
    assert rec.snapshot == Snapshot(20.0, math.radians(-5.0), 3.25, 1)
    assert rec.uds_status & 0x40  # a new operation cycle: not yet tested in it
    assert not rec.uds_status & 0x02
    assert again.handle(b"\x22\xf1\x90", 0.0) == b"\x62\xf1\x90" + vin
    # a clear reaches the file too
    ask(again, "14ffffff", 1.0)
    again.poll(1.2)
    _, ecu3 = server(dtc_file=path)
    assert ecu3.dtcs is not None and ecu3.dtcs.stored() == []
    assert not list(tmp_path.glob("nvm/.dtcs.json.*"))  # no temporary files left


def test_flush_saves_what_the_interval_held_back(tmp_path: Path) -> None:
    path = tmp_path / "dtcs.json"
    srv, ecu = server(dtc_file=path)
    memory = _failed_memory(ecu)
    srv.poll(0.0)  # the first change: saved at once
    memory.report("sas_lost", False, 2.0)
    memory.report("sas_lost", True, 2.1)  # a second occurrence
    srv.poll(0.5)  # within a second of the last save: not yet
    _, before = server(dtc_file=path)
    assert before.dtcs is not None and before.dtcs.records["sas_lost"].occurrences == 1
    srv.flush(0.6)
    _, after = server(dtc_file=path)
    assert after.dtcs is not None and after.dtcs.records["sas_lost"].occurrences == 2


def test_without_a_file_the_memory_starts_empty(tmp_path: Path) -> None:
    srv, ecu = server()
    assert srv.store is None
    assert ecu.dtcs is not None and ecu.dtcs.stored() == []
    _, ecu2 = server(dtc_file=tmp_path / "none.json")
    assert ecu2.dtcs is not None and ecu2.dtcs.stored() == []


@pytest.mark.parametrize(
    "text",
    [
        "{not json",
        "[]",
        json.dumps({"format": "other", "version": 1, "dtcs": {}}),
        json.dumps({"format": "espsim-dtc-memory", "version": 9, "dtcs": {}}),
        json.dumps({"format": "espsim-dtc-memory", "version": 1, "dtcs": {"sas_lost": {}}}),
    ],
)
def test_a_corrupt_file_is_an_error_naming_it(tmp_path: Path, text: str) -> None:
    path = tmp_path / "dtcs.json"
    path.write_text(text)
    with pytest.raises(EspsimError, match=r"dtcs\.json"):
        server(dtc_file=path)


def test_the_store_round_trips_every_field(tmp_path: Path) -> None:
    ecu = FakeEcu()
    memory = _failed_memory(ecu)
    store = DtcStore(tmp_path / "m.json")
    store.save(memory, "X")
    loaded = DtcMemory(0.5)
    assert store.load(loaded) is not None
    for key, rec in memory.records.items():
        got = loaded.records[key]
        assert (got.status, got.occurrences, got.first_failed_s, got.last_failed_s) == (
            rec.status & ~0x02,
            rec.occurrences,
            rec.first_failed_s,
            rec.last_failed_s,
        )
        assert got.snapshot == rec.snapshot
    assert Dtc.Status.from_byte(loaded.records["sas_lost"].uds_status).confirmed
