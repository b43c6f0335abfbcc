"""The HCU, the engine ECU and the ESP ECU use a message only while its E2E state machine is
VALID and the frame itself is OK or OKSOMELOST: not the first (INITIAL) frame, not the
SyncCounterInit SYNC frames after a counter jump, not while INVALID."""

from __future__ import annotations

from collections.abc import Iterator

import can
import pytest

from espsim.dbc import Codec, MessageStatus
from espsim.dbc.raw import with_crc_corrupted
from espsim.ecu.calibration import load_calibration
from espsim.ecu.node import EcuNode
from espsim.hil.loop.lockstep import virtual_buses
from espsim.plant.driver import DriverInput
from espsim.plant.node import PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle

BRAKE = {
    "BrkReq_ControlFL": 1,
    "BrkReq_ControlFR": 0,
    "BrkReq_ControlRL": 0,
    "BrkReq_ControlRR": 0,
    "BrkReq_PressureFL": 40.0,
    "BrkReq_PressureFR": 0.0,
    "BrkReq_PressureRL": 0.0,
    "BrkReq_PressureRR": 0.0,
}
ENGINE = {"EngReq_Active": 1, "EngReq_TorqueReduction": 30.0}
WHEELS = {f"WSS_Speed{w}": 50.0 for w in ("FL", "FR", "RL", "RR")}


@pytest.fixture
def plant(codec: Codec) -> Iterator[PlantNode]:
    with virtual_buses(1) as (bus,):
        vehicle = load_vehicle("sedan")
        yield PlantNode(bus, codec, PlantSimulation(vehicle, DriverInput("coast", 20.0, 1.0)))


def _obeyed(plant: PlantNode, name: str) -> float | None:
    sim = plant.sim
    return (
        sim.watchdog.last_valid_s if name == "ESP_BrakeRequest" else sim.torque_request.last_valid_s
    )


@pytest.mark.parametrize(
    ("name", "values"), [("ESP_BrakeRequest", BRAKE), ("ESP_EngineRequest", ENGINE)]
)
def test_the_hcu_and_ems_obey_a_request_only_once_its_state_machine_is_valid(
    codec: Codec, plant: PlantNode, name: str, values: dict[str, float]
) -> None:
    tx = codec.transmitter()
    plant.on_frame(tx.encode(name, values), 0.000)
    assert plant.rx[name].status is MessageStatus.INITIAL
    assert _obeyed(plant, name) is None  # INIT: not used
    plant.on_frame(tx.encode(name, values), 0.010)
    assert _obeyed(plant, name) == 0.010  # VALID, OK


@pytest.mark.parametrize(
    ("name", "values"), [("ESP_BrakeRequest", BRAKE), ("ESP_EngineRequest", ENGINE)]
)
def test_a_spliced_request_with_a_jumped_counter_is_not_obeyed_nor_its_followers(
    codec: Codec, plant: PlantNode, name: str, values: dict[str, float]
) -> None:
    genuine, forger = codec.transmitter(), codec.transmitter()
    for k in range(3):
        plant.on_frame(genuine.encode(name, values), k * 0.01)
    assert _obeyed(plant, name) == pytest.approx(0.02)
    forger.set_next_counter(name, (genuine.last_counter(name) + 8) % 16)
    times = [0.03 + 0.01 * k for k in range(4)]
    for t in times:  # the forger's frames: WRONGSEQUENCE, SYNC, SYNC, then OK
        plant.on_frame(forger.encode(name, values), t)
        if t < times[-1]:
            assert _obeyed(plant, name) == pytest.approx(0.02), t
    assert _obeyed(plant, name) == pytest.approx(times[-1])
    assert plant.rx[name].counts[MessageStatus.SYNC] == 2


def test_the_hcu_ignores_requests_while_the_state_machine_is_invalid(
    codec: Codec, plant: PlantNode
) -> None:
    tx = codec.transmitter()
    for k in range(3):
        plant.on_frame(tx.encode("ESP_BrakeRequest", BRAKE), k * 0.01)
    for k in range(2):  # two CRC errors in the window of 3: INVALID
        plant.on_frame(with_crc_corrupted(tx.encode("ESP_BrakeRequest", BRAKE)), 0.03 + k * 0.01)
    state = plant.rx["ESP_BrakeRequest"]
    assert state.e2e_state is not None and state.e2e_state.value == "invalid"
    plant.on_frame(tx.encode("ESP_BrakeRequest", BRAKE), 0.05)  # valid frame, still INVALID
    assert state.status is MessageStatus.LOST_FRAMES
    assert plant.sim.watchdog.last_valid_s == pytest.approx(0.02)
    for k in range(3):  # no error left in the window and 2 OK: VALID again
        plant.on_frame(tx.encode("ESP_BrakeRequest", BRAKE), 0.06 + k * 0.01)
    assert plant.sim.watchdog.last_valid_s == pytest.approx(0.08)


def test_the_ecu_takes_wheel_speeds_only_in_valid_and_not_from_sync_frames(codec: Codec) -> None:
    with virtual_buses(1) as (bus,):
        ecu = EcuNode(bus, codec, load_calibration("sedan"))
        genuine = codec.transmitter()

        def wheels_after(msg: can.Message, now: float) -> bool:
            ecu.on_frame(msg, now)
            return ecu.inputs(now).wheel_speeds_mps is not None

        assert not wheels_after(genuine.encode("WSS_WheelSpeeds", WHEELS), 0.00)  # INITIAL
        assert wheels_after(genuine.encode("WSS_WheelSpeeds", WHEELS), 0.01)
        forger = codec.transmitter()
        forger.set_next_counter(
            "WSS_WheelSpeeds", (genuine.last_counter("WSS_WheelSpeeds") + 8) % 16
        )
        assert not wheels_after(forger.encode("WSS_WheelSpeeds", WHEELS), 0.02)  # WRONGSEQUENCE
        # the genuine sender again: WRONGSEQUENCE (resynchronise), SYNC, SYNC, then OK
        used = [
            wheels_after(genuine.encode("WSS_WheelSpeeds", WHEELS), 0.03 + k * 0.01)
            for k in range(5)
        ]
        assert used == [False, False, False, True, True]
