"""The UDS server on espsim's real ECU node in lockstep (the adapter of ecu/uds/adapter.py):
a dropped sensor's DTC with its snapshot, the actuator test moving the plant's wheel pressure
and returning it to zero, and the hard reset restarting the ESP function."""

from __future__ import annotations

import math

import numpy as np
import pytest
from uds_fake import SNAPSHOT_CODECS, positive
from udsoncan import Dtc, services

from espsim.dbc.units import KPH_PER_MPS
from espsim.ecu.esp import EspState
from espsim.ecu.uds import UdsConfig, UdsServer
from espsim.ecu.uds.adapter import ecu_diagnostics
from espsim.ecu.uds.security import emulator_key
from espsim.hil.testing.fault_schedule import Faults
from espsim.hil.testing.sil import Sil
from espsim.plant.driver import DriverInput

Sub = services.ReadDTCInformation.Subfunction
U0126 = 0xC12600


def _server(sil: Sil) -> UdsServer:
    sil.start()
    return UdsServer(ecu_diagnostics(sil.ecu), UdsConfig(security_seed=5))


def _run(sil: Sil, srv: UdsServer, seconds: float) -> None:
    """Lockstep time with the server polled every 10 ms (the ECU node polls it every 1 ms)."""
    for _ in range(round(seconds / 0.01)):
        sil.run(0.01)
        srv.poll(sil.now)


def _unlock(srv: UdsServer, now: float) -> None:
    assert srv.handle(b"\x10\x03", now) is not None
    seed = srv.handle(b"\x27\x01", now)
    assert seed is not None
    key = emulator_key(int.from_bytes(seed[2:6], "big")).to_bytes(4, "big")
    assert srv.handle(b"\x27\x02" + key, now) == b"\x67\x02"


@pytest.mark.sil(scenario="step-steer", vehicle="sedan")
def test_a_dropped_sensor_shows_in_read_dtc_with_its_snapshot(sil: Sil, faults: Faults) -> None:
    srv = _server(sil)
    faults.drop("SAS_SteeringAngle", start=2.0)
    sil.run(2.0)
    sil.expect_dtc("U0126", within=0.5)
    response = positive(srv.handle(b"\x19\x02\x09", sil.now))  # testFailed | confirmed
    listed = services.ReadDTCInformation.interpret_response(response, Sub.reportDTCByStatusMask)
    assert [d.id for d in listed.service_data.dtcs] == [U0126]
    record = sil.ecu.esp.dtcs.records["sas_lost"]
    first = record.first_failed_s
    assert first is not None and 2.0 < first < 2.2
    snap = positive(srv.handle(b"\x19\x04\xc1\x26\x00\x01", sil.now))
    dtc = services.ReadDTCInformation.interpret_response(
        snap, Sub.reportDTCSnapshotRecordByDTCNumber, didconfig=SNAPSHOT_CODECS
    ).service_data.dtcs[0]
    values = {s.did: s.data for s in dtc.snapshots}
    # against what the ECU sent and received around its first failure
    t, speed = sil.signal("ESP_Status", "ESP_VehicleSpeed")
    assert values[0x0100] == pytest.approx(float(np.interp(first, t, speed)), abs=0.5)
    t, yaw = sil.signal("IMU_YawRateAccel", "IMU_YawRate")
    assert abs(values[0x0101]) > 3.0  # turning (deg/s)
    assert values[0x0101] == pytest.approx(float(np.interp(first, t, yaw)), abs=0.5)
    t, ay = sil.signal("IMU_YawRateAccel", "IMU_LatAccel")
    assert values[0x0107] == pytest.approx(float(np.interp(first, t, ay)), abs=0.3)
    assert values[0x0104] in (EspState.READY, EspState.INTERVENING)
    assert Dtc.Status.from_byte(record.uds_status).test_failed
    live = srv.handle(b"\x22\x01\x04\x01\x00", sil.now)
    assert live is not None and live[3] == EspState.DEGRADED
    kph = int.from_bytes(live[6:8], "big") / 100
    assert kph == pytest.approx(sil.ecu.last_output.speed_mps * KPH_PER_MPS, abs=0.01)


@pytest.mark.sil(driver=DriverInput("standstill", 0.0, 10.0), vehicle="sedan")
def test_the_actuator_test_moves_the_wheel_pressure_and_releases_it(sil: Sil) -> None:
    srv = _server(sil)
    _run(sil, srv, 0.5)
    assert srv.ecu.standstill()
    _unlock(srv, sil.now)
    start = sil.now
    # FR (1), 40.0 bar, 1.00 s
    assert srv.handle(bytes.fromhex("310102000101900064"), start) == b"\x71\x01\x02\x00\x01"
    _run(sil, srv, 0.8)
    assert sil.last("HCU_BrakePressure", "HCU_PressureFR")[1] == pytest.approx(40.0, abs=3.0)
    assert sil.last("HCU_BrakePressure", "HCU_PressureFL")[1] < 2.0  # only its wheel
    _run(sil, srv, 0.5)
    assert sil.last("HCU_BrakePressure", "HCU_PressureFR")[1] < 2.0  # released
    result = srv.handle(b"\x31\x03\x02\x00", sil.now)
    assert result is not None and result[4] == 2  # completed
    t, fr = sil.signal("HCU_BrakePressure", "HCU_PressureFR")
    during = fr[(t > start + 0.3) & (t < start + 0.95)]
    assert during.min() > 30.0
    # stopped early: released at once
    stop_at = sil.now
    srv.handle(bytes.fromhex("310102000301900bb8"), stop_at)  # RR, 40 bar, 30 s
    _run(sil, srv, 0.5)
    assert sil.last("HCU_BrakePressure", "HCU_PressureRR")[1] > 30.0
    assert srv.handle(b"\x31\x02\x02\x00", sil.now) == b"\x71\x02\x02\x00\x03"
    stopped = sil.now
    _run(sil, srv, 0.3)
    t, rr = sil.signal("HCU_BrakePressure", "HCU_PressureRR")
    assert rr[t > stopped + 0.15].max() < 2.0


@pytest.mark.sil(scenario="step-steer", vehicle="sedan")
def test_no_actuator_test_while_driving(sil: Sil) -> None:
    srv = _server(sil)
    _run(sil, srv, 0.5)
    assert not srv.ecu.standstill()
    _unlock(srv, sil.now)
    assert srv.handle(bytes.fromhex("310102000101900064"), sil.now) == b"\x7f\x31\x22"
    sil.ecu.esp.actuator_test = None
    # set behind the server's back while moving: the ESP's cycle drops it at once
    diag = ecu_diagnostics(sil.ecu)
    assert diag.start_actuator_test(0, 50.0, sil.now + 5.0)
    sil.run(0.02)
    assert not diag.actuator_test_running()
    assert not any(sil.ecu.last_output.controlled)


@pytest.mark.sil(scenario="step-steer", vehicle="sedan")
def test_hard_reset_restarts_the_esp_function_and_keeps_the_dtcs(sil: Sil, faults: Faults) -> None:
    srv = _server(sil)
    faults.drop("SAS_SteeringAngle", start=0.5, duration=0.3)
    _run(sil, srv, 1.0)
    old = sil.ecu.esp
    memory = old.dtcs
    assert memory.records["sas_lost"].occurrences == 1
    assert srv.handle(b"\x11\x01", sil.now) == b"\x51\x01"
    srv.poll(sil.now)
    assert sil.ecu.esp is not old and sil.ecu.esp.dtcs is memory
    assert sil.ecu.esp.state is EspState.INIT
    assert memory.records["sas_lost"].uds_status & 0x40  # a new operation cycle
    _run(sil, srv, 0.1)
    assert sil.ecu.last_output.state in (EspState.READY, EspState.INTERVENING, EspState.DEGRADED)
    assert not memory.records["sas_lost"].uds_status & 0x40  # tested again
    assert math.isfinite(sil.ecu.last_output.speed_mps) and sil.ecu.last_output.speed_mps > 10


@pytest.mark.sil(scenario="step-steer", vehicle="sedan")
def test_dtc_setting_off_stores_nothing_but_the_esp_still_degrades(
    sil: Sil, faults: Faults
) -> None:
    srv = _server(sil)
    _run(sil, srv, 0.5)
    assert srv.handle(b"\x10\x03", sil.now) is not None
    assert srv.handle(b"\x85\x02", sil.now) == b"\xc5\x02"
    faults.drop("SAS_SteeringAngle", start=1.0)
    for _ in range(10):  # TesterPresent keeps the extended session (S3 = 5 s)
        _run(sil, srv, 0.1)
        assert srv.handle(b"\x3e\x80", sil.now) is None
    assert sil.ecu.last_output.state is EspState.DEGRADED  # the fault reaction goes on
    assert sil.ecu.esp.dtcs.stored() == []
    assert srv.handle(b"\x19\x02\x29", sil.now) == b"\x59\x02\xff"
    assert srv.handle(b"\x85\x01", sil.now) == b"\xc5\x01"
    _run(sil, srv, 0.05)
    assert [r.definition.code for r in sil.ecu.esp.dtcs.active()] == ["U0126"]
