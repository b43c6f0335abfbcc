"""udsoncan's Client against the UDS server directly (no transport): the tester's view of
every service, 0x78 response-pending included (the transport is udsnet's: tests elsewhere)."""

from __future__ import annotations

from collections import deque

import pytest
from uds_fake import SNAPSHOT_CODECS, FakeEcu, Scaled, server
from udsoncan import AsciiCodec, Dtc, services
from udsoncan.client import Client
from udsoncan.connections import BaseConnection
from udsoncan.exceptions import NegativeResponseException

from espsim.ecu.diagnostics import DTCS, Snapshot
from espsim.ecu.uds import UdsServer
from espsim.ecu.uds.dids import DID_LENGTHS
from espsim.ecu.uds.security import emulator_key


class DirectConnection(BaseConnection):
    """Hands each request to the server at a simulated clock that advances 10 ms per wait."""

    def __init__(self, srv: UdsServer) -> None:
        super().__init__("direct")
        self.srv = srv
        self.now = 0.0
        self.rx: deque[bytes] = deque()
        self.opened = False

    def open(self) -> DirectConnection:
        self.opened = True
        return self

    def close(self) -> None:
        self.opened = False

    def is_open(self) -> bool:
        return self.opened

    def empty_rxqueue(self) -> None:
        self.rx.clear()

    def specific_send(self, payload: bytes, timeout: float | None = None) -> None:
        out = self.srv.handle(payload, self.now)
        if out is not None:
            self.rx.append(out)

    def specific_wait_frame(self, timeout: float | None = None) -> bytes | None:
        for _ in range(1000):
            if self.rx:
                return self.rx.popleft()
            self.now += 0.01
            self.rx.extend(self.srv.poll(self.now))
        return None


CONFIG = {
    "data_identifiers": {
        **{did: AsciiCodec(n) for did, n in DID_LENGTHS.items() if did >= 0xF000},
        **SNAPSHOT_CODECS,
        0x0102: Scaled(">h", 0.01),
    },
    "security_algo": lambda level, seed, params: emulator_key(int.from_bytes(seed, "big")).to_bytes(
        4, "big"
    ),
    "extended_data_size": 1,
    "standard_version": 2013,
}


@pytest.fixture
def client() -> tuple[Client, FakeEcu]:
    srv, ecu = server()
    conn = DirectConnection(srv)
    with Client(conn, config=dict(CONFIG), request_timeout=2.0) as c:  # type: ignore[arg-type]
        yield c, ecu  # type: ignore[misc]


def test_a_tester_session(client: tuple[Client, FakeEcu]) -> None:
    c, ecu = client
    session = c.change_session(3)
    assert session.service_data.p2_server_max == pytest.approx(0.05)
    assert c.config["p2_timeout"] >= 0  # udsoncan took the timing
    assert c.tester_present().positive
    values = c.read_data_by_identifier([0xF190, 0x0100, 0x0102]).service_data.values
    assert values[0xF190] == "ESPSIM0EMULATOR01"
    assert values[0x0100] == pytest.approx(90.0)
    assert values[0x0102] == pytest.approx(-0.57)
    c.write_data_by_identifier(0xF190, "WVWZZZ1JZXW000001")
    assert c.read_data_by_identifier_first(0xF190) == "WVWZZZ1JZXW000001"
    c.unlock_security_access(1)
    started = c.start_routine(0x0200, data=bytes.fromhex("0201900064"))
    assert started.service_data.routine_status_record == b"\x01"
    assert ecu.test is not None and ecu.test[:2] == (2, 40.0)
    c.stop_routine(0x0200)
    assert ecu.test is None
    c.control_dtc_setting(services.ControlDTCSetting.SettingType.off)
    c.control_dtc_setting(services.ControlDTCSetting.SettingType.on)
    c.ecu_reset(services.ECUReset.ResetType.hardReset)


def test_dtcs_and_a_clear_through_response_pending(client: tuple[Client, FakeEcu]) -> None:
    c, ecu = client
    memory = ecu.dtcs
    assert memory is not None
    memory.environment = Snapshot(10.0, 0.1, 1.0, 1)
    memory.report("imu_lost", True, 0.0)
    mask = Dtc.Status(test_failed=True)
    found = c.get_dtc_by_status_mask(mask).service_data.dtcs
    assert [d.id for d in found] == [DTCS["imu_lost"].number]
    snap = c.get_dtc_snapshot_by_dtc_number(DTCS["imu_lost"].number, record_number=1)
    values = {s.did: s.data for s in snap.service_data.dtcs[0].snapshots}
    assert values[0x0100] == pytest.approx(36.0)
    ext = c.get_dtc_extended_data_by_dtc_number(DTCS["imu_lost"].number, record_number=1)
    assert ext.service_data.dtcs[0].extended_data[0].raw_data == b"\x01"
    assert c.get_number_of_dtc_by_status_mask(mask).service_data.dtc_count == 1
    assert len(c.get_supported_dtc().service_data.dtcs) == len(DTCS)
    before = c.conn.now  # type: ignore[attr-defined]
    assert c.clear_dtc(0xFFFFFF).positive  # answered 0x78 first: udsoncan waits for the 0x54
    assert c.conn.now - before == pytest.approx(0.1, abs=0.011)  # type: ignore[attr-defined]
    assert memory.stored() == []


def test_negative_responses_reach_the_tester(client: tuple[Client, FakeEcu]) -> None:
    c, _ = client
    with pytest.raises(NegativeResponseException) as err:
        c.change_session(2)
    assert err.value.response.code == 0x12
    with pytest.raises(NegativeResponseException) as err:
        c.write_data_by_identifier(0xF190, "WVWZZZ1JZXW000001")
    assert err.value.response.code == 0x7F
    with pytest.raises(NegativeResponseException) as err:
        c.start_routine(0x0200, data=bytes.fromhex("0201900064"))
    assert err.value.response.code == 0x7E
