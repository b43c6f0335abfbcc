"""The ECU's reaction to every sensor message × fault kind, written with espsim's fixtures.

Communication faults hit while the ESP brakes (article car, μ 0.35, sine with dwell, fault from
2.3 s on): the message's lost-communication DTC and the degraded state within 3 cycles after
its timeout, every brake request at zero within 100 ms. A 5 ms delay is harmless.
Value faults hit in a steady left turn (sedan, 80 km/h, 30°, fault from 2.0 s on): a value the
sensor could not report gives its plausibility DTC; small gains, noise and frozen values in a
steady turn are harmless (no DTC, no intervention).
"""

from __future__ import annotations

from typing import Any

import pytest

from espsim.ecu.esp import EspState
from espsim.hil.testing.fault_schedule import Faults
from espsim.hil.testing.sil import Sil, SilConfig
from espsim.plant.driver import DriverInput, StepSteer

T_FAIL = 2.0
"""s: when the faults start: the article ESC brakes hard then in the sine with dwell (2800 N·m,
21 bar on the front left since the limit-model ESC of issue 14 §3; at 2.3 s it had released)."""
INPUTS = {
    "SAS_SteeringAngle": ("U0126", "SAS"),
    "IMU_YawRateAccel": ("U0123", "IMU"),
    "WSS_WheelSpeeds": ("U0121", "WSS"),
    "HCU_BrakePressure": ("U0129", "HCU"),
    "EMS_EngineTorque": ("U0100", "EMS"),
}
COMM_FAULTS = ["drop", "corrupt_crc", "freeze_counter", "bit_flip", "bus_off", "delay"]
ARTICLE_SWD: dict[str, Any] = {
    "scenario": "sine-with-dwell",
    "vehicle": "article",
    "calibration": "article",
}
STEADY_TURN = DriverInput("steady left turn", 80 / 3.6, 4.0, StepSteer(30.0, 0.5, 200.0))

# (message, fault, signal, parameter) -> expected DTC code or None (harmless)
VALUE_CASES: list[tuple[str, str, str, float | None, str | None]] = [
    ("SAS_SteeringAngle", "value", "SAS_SteeringWheelAngle", -40.0, "C0455"),
    ("SAS_SteeringAngle", "offset", "SAS_SteeringWheelAngle", 90.0, "C0455"),
    ("SAS_SteeringAngle", "gain", "SAS_SteeringWheelAngle", 1.02, None),
    ("SAS_SteeringAngle", "random", "SAS_SteeringWheelAngle", 0.5, None),
    ("SAS_SteeringAngle", "freeze", "SAS_SteeringWheelAngle", None, None),
    ("IMU_YawRateAccel", "value", "IMU_YawRate", 0.0, "C0196"),
    ("IMU_YawRateAccel", "offset", "IMU_YawRate", 20.0, "C0196"),
    ("IMU_YawRateAccel", "gain", "IMU_YawRate", 1.02, None),
    ("IMU_YawRateAccel", "random", "IMU_YawRate", 0.3, None),
    ("IMU_YawRateAccel", "freeze", "IMU_YawRate", None, None),
    ("WSS_WheelSpeeds", "value", "WSS_SpeedFL", 0.0, None),
    ("WSS_WheelSpeeds", "offset", "WSS_SpeedRR", 10.0, None),
    ("WSS_WheelSpeeds", "gain", "WSS_SpeedRL", 1.02, None),
    ("WSS_WheelSpeeds", "random", "WSS_SpeedFR", 0.2, None),
    ("WSS_WheelSpeeds", "freeze", "WSS_SpeedRR", None, None),
    ("HCU_BrakePressure", "value", "HCU_PressureFL", 5.0, None),
    ("HCU_BrakePressure", "offset", "HCU_PressureRR", 2.0, None),
    ("HCU_BrakePressure", "gain", "HCU_PressureFL", 1.1, None),
    ("HCU_BrakePressure", "random", "HCU_PressureRL", 0.5, None),
    ("HCU_BrakePressure", "freeze", "HCU_PressureFR", None, None),
    ("HCU_BrakePressure", "value", "HCU_MasterCylinderPressure", 80.0, "C0131"),
    ("HCU_BrakePressure", "offset", "HCU_MasterCylinderPressure", 3.0, None),
    ("HCU_BrakePressure", "random", "HCU_MasterCylinderPressure", 0.5, None),
    ("EMS_EngineTorque", "value", "EMS_ActualTorque", 100.0, None),
]


def _inject_comm(faults: Faults, kind: str, message: str, node: str) -> None:
    if kind == "bus_off":
        faults.bus_off(node, start=T_FAIL)
    elif kind == "delay":
        faults.delay(message, 0.005, start=T_FAIL)
    elif kind == "bit_flip":
        faults.bit_flip(message, bit=37, start=T_FAIL)
    else:
        getattr(faults, kind)(message, start=T_FAIL)


@pytest.mark.sil(**ARTICLE_SWD)
@pytest.mark.parametrize("kind", COMM_FAULTS)
@pytest.mark.parametrize("message", list(INPUTS))
def test_communication_faults(sil: Sil, faults: Faults, message: str, kind: str) -> None:
    code, node = INPUTS[message]
    sil.run(T_FAIL - 0.001)
    assert sil.ecu is not None
    assert sil.ecu.last_output is not None
    assert sil.ecu.last_output.state is EspState.INTERVENING, "the fault must hit a braking ESP"
    assert max(sil.ecu.last_output.pressures_bar) > 1.0
    _inject_comm(faults, kind, message, node)
    outputs: list[tuple[float, Any]] = []
    sil.ecu.on_cycle = lambda now, out: outputs.append((now, out))
    sil.run(0.4)
    dtcs = [r.definition.code for r in sil.ecu.esp.dtcs.stored()]
    if kind == "delay":  # harmless
        assert dtcs == []
        assert all(o.state is not EspState.DEGRADED for _, o in outputs)
        return
    last_good = sil.ecu.rx[message].timestamp
    assert last_good is not None
    timeout = sil.ecu.rx[message].timeout_s
    assert timeout is not None
    assert code in dtcs
    degraded_at = next(t for t, o in outputs if o.state is EspState.DEGRADED)
    assert last_good + timeout < degraded_at <= last_good + timeout + 3 * 0.010 + 1e-9
    released_at = next(
        t for t, o in outputs if o.pressures_bar == (0.0, 0.0, 0.0, 0.0) and not o.request_active
    )
    assert released_at - last_good <= 0.100
    sil.expect_state("Degraded", within=0.0)


@pytest.mark.sil(**ARTICLE_SWD)
def test_a_babbling_node_takes_every_input_away(sil: Sil, faults: Faults) -> None:
    sil.run(T_FAIL)
    faults.babble(start=T_FAIL, frame_id=0x001)
    sil.run(0.3)
    active = {r.definition.code for r in sil.ecu.esp.dtcs.active()}  # type: ignore[union-attr]
    assert {"U0126", "U0123", "U0121", "U0129"} <= active
    assert sil.ecu.last_output.pressures_bar == (0.0, 0.0, 0.0, 0.0)  # type: ignore[union-attr]


@pytest.mark.parametrize(("message", "kind", "signal", "param", "code"), VALUE_CASES)
def test_value_faults(
    message: str, kind: str, signal: str, param: float | None, code: str | None
) -> None:
    config = SilConfig(vehicle="sedan", calibration="sedan", driver=STEADY_TURN)
    with Sil(config) as sil:
        faults = Faults(sil)
        sil.run(2.0)
        assert sil.ecu is not None and sil.ecu.esp.dtcs.stored() == []
        method = getattr(faults, kind)
        if param is None:
            method(message, signal, start=2.0)
        else:
            method(message, signal, param, start=2.0)
        states = []
        sil.ecu.on_cycle = lambda now, out: states.append(out.state)
        sil.run(STEADY_TURN.duration_s - 2.0)
        dtcs = [r.definition.code for r in sil.ecu.esp.dtcs.stored()]
        if code is None:
            assert dtcs == [], f"{kind} on {signal} should be harmless"
            assert EspState.DEGRADED not in states
            assert EspState.INTERVENING not in states
        else:
            assert dtcs == [code]
            assert states[-1] is EspState.DEGRADED


def test_recovery_after_the_debounce_and_memory_persists(sil: Sil, faults: Faults) -> None:
    faults.drop("SAS_SteeringAngle", start=1.0, duration=0.5)
    sil.run(1.2)
    sil.expect_state("Degraded", within=0.0)
    sil.run(0.7)  # inputs back at 1.5 s; debounce 0.5 s
    sil.expect_state("Degraded", within=0.0)
    sil.expect_state("Ready", within=0.3)
    memory = sil.ecu.esp.dtcs  # type: ignore[union-attr]
    [record] = memory.stored()
    assert record.definition.code == "U0126"
    assert not record.active
    assert record.confirmed  # stored until cleared
    memory.clear()
    assert memory.stored() == []
