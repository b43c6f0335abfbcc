"""The UDS server's sessions, TesterPresent, ECUReset, Read/WriteDataByIdentifier, functional
addressing and robustness: raw requests, responses decoded with udsoncan where it can."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st
from uds_fake import FakeEcu, ask, nrc, positive, server
from udsoncan import AsciiCodec, services

from espsim.ecu.uds.dids import DID_LENGTHS, EMULATOR_VIN, software_version

DIDS = {did: AsciiCodec(n) for did, n in DID_LENGTHS.items() if did >= 0xF000}


def test_session_control_reports_p2_and_p2_star_as_udsoncan_reads_them() -> None:
    srv, _ = server()
    response = positive(srv.handle(b"\x10\x03", 0.0))
    data = services.DiagnosticSessionControl.interpret_response(response).service_data
    assert data.session_echo == 0x03
    assert data.p2_server_max == pytest.approx(0.050)
    assert data.p2_star_server_max == pytest.approx(5.0)
    assert srv.session == 0x03
    assert ask(srv, "1001") == "5001003201f4"
    assert srv.session == 0x01


def test_session_control_refuses_programming_and_bad_lengths() -> None:
    srv, _ = server()
    assert nrc(srv, "1002") == 0x12  # no boot loader
    assert nrc(srv, "1004") == 0x12
    assert nrc(srv, "10") == 0x13
    assert nrc(srv, "100300") == 0x13
    assert ask(srv, "1083") is None  # suppress-positive-response bit
    assert srv.session == 0x03


def test_s3_timeout_returns_to_default_and_tester_present_holds_the_session() -> None:
    srv, _ = server()
    ask(srv, "1003", 0.0)
    for t in (4.0, 8.0, 12.0):  # TesterPresent every 4 s (< S3 = 5 s)
        srv.poll(t - 0.001)
        assert srv.session == 0x03
        assert ask(srv, "3e80", t) is None  # suppressed, yet it resets S3
    srv.poll(16.9)
    assert srv.session == 0x03
    srv.poll(17.01)
    assert srv.session == 0x01


def test_tester_present() -> None:
    srv, _ = server()
    assert ask(srv, "3e00") == "7e00"
    assert ask(srv, "3e80") is None
    assert nrc(srv, "3e01") == 0x12
    assert nrc(srv, "3e0000") == 0x13
    assert nrc(srv, "3e") == 0x13


def test_ecu_reset_answers_first_then_restarts_the_esp_function() -> None:
    srv, ecu = server()
    ask(srv, "1003")
    response = positive(srv.handle(b"\x11\x01", 1.0))
    assert services.ECUReset.interpret_response(response).service_data.reset_type_echo == 1
    assert ecu.resets == 0  # not before the response is out
    assert srv.poll(1.001) == []
    assert ecu.resets == 1
    assert srv.session == 0x01  # the restart ends the extended session
    assert ask(srv, "1103") == "5103"  # soft reset: the same restart
    srv.poll(1.002)
    assert ecu.resets == 2
    assert nrc(srv, "1102") == 0x12
    assert nrc(srv, "11") == 0x13
    assert ask(srv, "1181") is None
    srv.poll(1.003)
    assert ecu.resets == 3


def test_read_identification_several_dids_in_one_request() -> None:
    srv, _ = server()
    payload = srv.handle(bytes.fromhex("22f190f195f187f18c"), 0.0)
    response = positive(payload)
    values = services.ReadDataByIdentifier.interpret_response(
        response, [0xF190, 0xF195, 0xF187, 0xF18C], DIDS
    ).service_data.values
    assert values[0xF190] == EMULATOR_VIN
    assert values[0xF195].strip() == software_version() != ""
    assert values[0xF187].strip() == "ESPSIM-ESP-0001"
    assert values[0xF18C].strip() == "0000000001"


def test_read_live_data_with_the_documented_scaling() -> None:
    srv, ecu = server()
    out = srv.handle(bytes.fromhex("2201000101010201030104010501060107 0108".replace(" ", "")), 0.0)
    assert out is not None and out[0] == 0x62
    body = out[1:]
    fields = {}
    i = 0
    while i < len(body):
        did = int.from_bytes(body[i : i + 2], "big")
        n = DID_LENGTHS[did]
        fields[did] = body[i + 2 : i + 2 + n]
        i += 2 + n
    assert struct.unpack(">H", fields[0x0100])[0] == 9000  # 25 m/s = 90.00 km/h
    assert struct.unpack(">h", fields[0x0101])[0] == 1146  # 0.2 rad/s = 11.46 deg/s
    assert struct.unpack(">h", fields[0x0102])[0] == -57  # -0.01 rad = -0.57 deg
    assert struct.unpack(">h", fields[0x0103])[0] == 1432
    assert fields[0x0104] == b"\x02"
    assert struct.unpack(">4H", fields[0x0105]) == (8964, 9036, 0xFFFF, 9000)  # RL invalid
    assert struct.unpack(">H", fields[0x0106])[0] == 1250
    assert struct.unpack(">h", fields[0x0107])[0] == -450
    assert struct.unpack(">4H", fields[0x0108]) == (1250, 4000, 0, 325)
    ecu.values = ecu.values._replace(speed_mps=None, yaw_rate_rad_s=1e9)
    assert ask(srv, "2201000101") == "620100ffff01017fff"  # invalid; saturated


def test_read_data_negative_responses() -> None:
    srv, _ = server()
    assert nrc(srv, "221234") == 0x31  # unknown DID
    assert ask(srv, "221234f190")[:6] == "62f190"  # type: ignore[index]  # unknown left out
    assert nrc(srv, "22") == 0x13
    assert nrc(srv, "22f1") == 0x13
    assert nrc(srv, "22f190f1") == 0x13
    too_long = "22" + "f190" * 250  # 250 × 19 bytes > 4095
    assert nrc(srv, too_long) == 0x14


def test_write_vin_only_in_the_extended_session() -> None:
    srv, _ = server()
    vin = b"WVWZZZ1JZXW000001"
    assert nrc(srv, "2ef190" + vin.hex()) == 0x7F  # default session
    ask(srv, "1003")
    response = positive(srv.handle(b"\x2e\xf1\x90" + vin, 0.0))
    assert services.WriteDataByIdentifier.interpret_response(response).service_data.did_echo == (
        0xF190
    )
    assert srv.handle(b"\x22\xf1\x90", 0.0) == b"\x62\xf1\x90" + vin
    assert nrc(srv, "2ef190" + vin[:16].hex()) == 0x13  # 16 characters
    assert nrc(srv, "2ef190" + (vin + b"1").hex()) == 0x13
    assert nrc(srv, "2ef190" + b"wvwzzz1jzxw000001".hex()) == 0x31  # not digits/capitals
    assert nrc(srv, "2ef187" + b"ESPSIM-ESP-0002 ".hex()) == 0x31  # read-only
    assert nrc(srv, "2e1234" + vin.hex()) == 0x31
    assert nrc(srv, "2ef1") == 0x13


def test_unknown_services_and_functional_addressing() -> None:
    srv, _ = server()
    assert nrc(srv, "28") == 0x11  # CommunicationControl: not supported
    assert nrc(srv, "ff00") == 0x11
    assert ask(srv, "") is None
    # functionally addressed: no 0x11 0x12 0x31 0x7E 0x7F, the rest as physically
    assert ask(srv, "2803", functional=True) is None
    assert ask(srv, "1002", functional=True) is None
    assert ask(srv, "221234", functional=True) is None
    assert ask(srv, "2701", functional=True) is None  # 0x7F in the default session
    assert ask(srv, "3e00", functional=True) == "7e00"
    assert ask(srv, "3e80", functional=True) is None
    assert ask(srv, "3e", functional=True) == "7f3e13"  # 0x13 is sent
    assert ask(srv, "22f190", functional=True) == "62f190" + EMULATOR_VIN.encode().hex()


@given(st.binary(max_size=64), st.booleans())
def test_no_request_makes_the_server_raise(request: bytes, functional: bool) -> None:
    srv, ecu = server()
    ecu.values = ecu.values._replace(wheel_speeds_mps=None, wheel_pressures_bar=None)
    for now in (0.0, 0.5):
        out = srv.handle(request, now, functional=functional)
        assert out is None or (len(out) >= 1 and (out[0] == 0x7F or out[0] == request[0] + 0x40))
        srv.poll(now + 0.2)


def test_a_bug_in_a_service_is_answered_general_reject() -> None:
    ecu = FakeEcu()

    def broken() -> None:
        raise RuntimeError("boom")

    ecu.live = broken  # type: ignore[method-assign,assignment]
    srv, _ = server(ecu)
    assert ask(srv, "220100") == "7f2210"
