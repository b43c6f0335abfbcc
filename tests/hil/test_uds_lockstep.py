"""UDS in lockstep: udsoncan's client on the SIL's test bus (ECU side), stepping the rig while it
waits, against the ECU's real server through the ISO-TP link (issue 18)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import can
import pytest
from udsoncan.exceptions import NegativeResponseException

from espsim.ecu.task import CycleTimes
from espsim.ecu.uds.dids import EMULATOR_VIN, software_version
from espsim.hil.commands.diag import actuator_test, read_dids, read_dtcs, security_key
from espsim.hil.testing.fault_schedule import Faults
from espsim.hil.testing.sil import Sil
from espsim.hil.testing.uds_client import stepped_client
from espsim.plant.driver import DriverInput

STANDSTILL = DriverInput(name="standstill", initial_speed_mps=0.0, duration_s=60.0)


@pytest.fixture
def client(sil: Sil) -> Iterator[Any]:
    sil.start()
    bus = sil.can_bus
    assert bus is not None
    c = stepped_client(bus, sil.codec.network, lambda: sil.run(0.001), lambda: sil.now)
    c.config["security_algo"] = security_key
    with c:
        yield c


def nrc(exc: pytest.ExceptionInfo[NegativeResponseException]) -> int:
    code: int = exc.value.response.code
    return code


def test_session_tester_present_and_identification(sil: Sil, client: Any) -> None:
    sil.run(1.0)
    resp = client.change_session(3)
    assert resp.service_data.p2_server_max == pytest.approx(0.050)
    assert resp.service_data.p2_star_server_max == pytest.approx(5.0)
    assert client.tester_present().positive
    with client.suppress_positive_response:
        assert client.tester_present() is None  # 0x3E 0x80: no response
    values = read_dids(client, [0xF190, 0xF195, 0x0100, 0x0104, 0x0105])
    assert values["F190"]["value"] == EMULATOR_VIN
    assert values["F195"]["value"] == software_version()
    last = sil.last("ESP_Status", "ESP_VehicleSpeed")
    assert last is not None
    assert values["0100"]["value"] == pytest.approx(last[1], abs=0.5)  # km/h
    assert values["0104"]["value"] in ("Ready", "Intervening")
    assert len(values["0105"]["value"]) == 4


def test_negative_responses(sil: Sil, client: Any) -> None:
    sil.run(0.5)
    with pytest.raises(NegativeResponseException) as exc:
        client.read_data_by_identifier([0xBEEF])
    assert nrc(exc) == 0x31  # requestOutOfRange
    with pytest.raises(NegativeResponseException) as exc:
        client.write_data_by_identifier(0xF190, "WVWZZZ1KZAW000001")
    assert nrc(exc) == 0x7F  # not in the default session
    with pytest.raises(NegativeResponseException) as exc:
        client.change_session(2)
    assert nrc(exc) in (0x12, 0x22, 0x7E)  # programming: not this ECU's
    client.change_session(3)
    with pytest.raises(NegativeResponseException) as exc:
        client.start_routine(0x0200, data=b"\x00\x01\x2c\x00\x64")
    assert nrc(exc) == 0x33  # locked


def test_write_vin_in_the_extended_session(sil: Sil, client: Any) -> None:
    client.change_session(3)
    client.write_data_by_identifier(0xF190, "WVWZZZ1KZAW000001")  # multi-frame request
    assert read_dids(client, [0xF190])["F190"]["value"] == "WVWZZZ1KZAW000001"


def test_functional_tester_present_is_answered_on_the_response_id(sil: Sil) -> None:
    sil.start()
    bus = sil.can_bus
    assert bus is not None
    bus.send(
        can.Message(arbitration_id=0x7DF, data=b"\x02\x3e\x00" + b"\xcc" * 5, is_extended_id=False)
    )
    answer = None
    for _ in range(20):
        sil.run(0.001)
        while (msg := bus.recv(0.0)) is not None:
            if msg.arbitration_id == 0x77D:
                answer = bytes(msg.data)
    assert answer == b"\x02\x7e\x00" + b"\xcc" * 5  # padded per the DBC (DiagPadding 0xCC)


def test_a_lost_message_shows_in_read_dtc_with_its_snapshot_and_clears(
    sil: Sil, faults: Faults, client: Any
) -> None:
    sil.run(1.0)
    assert read_dtcs(client) == []
    faults.drop("SAS_SteeringAngle", start=sil.now, duration=0.5)
    sil.expect_dtc("U0126", within=0.5)
    dtcs = read_dtcs(client, snapshot=True)
    sas = next(d for d in dtcs if d["code"] == "U0126")
    assert sas["test_failed"] and sas["text"].startswith("Lost communication with steering")
    snaps = {s["did"]: s["value"] for s in sas["snapshots"]}
    assert set(snaps) == {"0100", "0101", "0107", "0104"}
    assert snaps["0100"] > 10.0  # km/h: the car was moving at the first failure
    sil.run(1.0)  # the fault is over
    client.clear_dtc(0xFFFFFF)  # 0x78 first (the NVM write), then positive
    assert read_dtcs(client) == []


@pytest.mark.sil(scenario="launch", driver=STANDSTILL)
def test_actuator_test_builds_pressure_on_one_wheel_and_releases(sil: Sil, client: Any) -> None:
    sil.run(1.0)
    start = sil.now
    result = actuator_test(client, "FL", 30.0, 1.0, wait=lambda s: sil.run(s))
    sil.run(0.3)
    t, fl = sil.signal("HCU_BrakePressure", "HCU_PressureFL")
    _, fr = sil.signal("HCU_BrakePressure", "HCU_PressureFR")
    during = fl[(t > start + 0.5) & (t < start + 1.0)]
    print(f"actuator test: FL max {fl.max():.1f} bar, FR max {fr.max():.1f} bar, {result}")
    assert result["state"] == "completed"
    assert during.min() > 25.0  # bar: the pressure was built
    assert fr.max() < 3.0  # only on that wheel (the others: sensor noise, 0.25 bar steps)
    assert fl[-20:].max() < 3.0  # released


def test_a_request_flood_does_not_make_the_ecu_miss_its_deadline(sil: Sil, client: Any) -> None:
    sil.run(0.5)
    ecu = sil.ecu
    link = ecu.uds
    poll_times: list[float] = []
    inner = link.poll

    def timed(now: float) -> None:
        t0 = time.perf_counter()
        inner(now)
        poll_times.append(time.perf_counter() - t0)

    link.poll = timed  # type: ignore[method-assign]
    # lockstep: deadline overruns are virtual (none, whatever the machine's load); the measured
    # cost (wall_overruns, cycle_times) is printed, not asserted (a loaded machine stretches it)
    before = ecu.wall_overruns, ecu.cycles, ecu.overruns
    ecu.cycle_times = CycleTimes()  # the flood's cycles only
    end = sil.now + 5.0
    requests = 0
    while sil.now < end:
        client.read_data_by_identifier([0x0100, 0x0101, 0x0104, 0x0105])
        client.tester_present()
        requests += 2
    cycles = ecu.cycles - before[1]
    times = ecu.cycle_times.summary_ms()
    polls = sorted(poll_times)
    print(
        f"lockstep flood: {requests} requests in 5 s simulated, {cycles} cycles, "
        f"{ecu.wall_overruns - before[0]} over 10 ms on the wall clock; cycle median "
        f"{times['median']:.3f} p99 {times['p99']:.3f} max {times['max']:.3f} ms; "
        f"link poll p99 {polls[int(0.99 * len(polls))] * 1e3:.3f} max {polls[-1] * 1e3:.3f} ms"
    )
    assert requests > 1000  # about one request per 2 ms step pair
    assert cycles >= 450
    assert ecu.cycle_times.count == cycles
    assert ecu.overruns == before[2]


def test_espsim_dump_decodes_diagnostic_frames_without_e2e(sil: Sil) -> None:
    from espsim.hil.commands.dump import format_frame

    codec = sil.codec
    frame = can.Message(
        arbitration_id=0x713, data=b"\x03\x22\xf1\x90" + b"\xcc" * 4, is_extended_id=False
    )
    line = format_frame(frame, codec, codec.receiver())
    assert " DIAG_Request DiagReq_Byte0=3 DiagReq_Byte1=34 " in line
    assert line.endswith("[ok]")  # no E2E to check: taken as it is
