"""The plant node on a python-can virtual bus, stepped by the lockstep runner."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from espsim.dbc import Codec, MessageStatus
from espsim.dbc.raw import frame, with_crc_corrupted
from espsim.hil.loop.lockstep import LockstepRunner, virtual_buses
from espsim.plant.driver import Constant, DriverInput
from espsim.plant.node import PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle


class Listener:
    """A test-side node: decodes everything it hears, optionally sends brake requests."""

    def __init__(self, bus: can.BusABC, codec: Codec) -> None:
        self.bus = bus
        self.rx = codec.receiver()
        self.tx = codec.transmitter()
        self.heard: dict[str, list[tuple[float, dict[str, float]]]] = {}
        self.request: dict[str, float] | None = None
        self.request_until = math.inf
        self.corrupt = False

    def poll(self, now: float) -> None:
        while (msg := self.bus.recv(0.0)) is not None:
            if self.rx.receive(msg, now) is MessageStatus.OK:
                spec = self.rx.network.by_frame_id(msg.arbitration_id)
                assert spec is not None
                self.heard.setdefault(spec.name, []).append((now, dict(self.rx[spec.name].values)))
        if self.request is not None and now <= self.request_until and round(now * 1000) % 10 == 5:
            msg = self.tx.encode("ESP_BrakeRequest", self.request, timestamp=now)
            self.bus.send(with_crc_corrupted(msg) if self.corrupt else msg)


@pytest.fixture
def rig(codec: Codec) -> Iterator[tuple[PlantNode, Listener, LockstepRunner]]:
    with virtual_buses(2) as (plant_bus, test_bus):
        vehicle = load_vehicle("article").with_mu(0.9)
        driver = DriverInput("left turn", 20.0, 10.0, Constant(30.0, start_s=0.2))
        node = PlantNode(plant_bus, codec, PlantSimulation(vehicle, driver), seed=7)
        listener = Listener(test_bus, codec)
        yield node, listener, LockstepRunner([node, listener])


def _request(fl: float) -> dict[str, float]:
    """The ESP controls FL only, with target ``fl`` bar."""
    return {
        "BrkReq_ControlFL": 1,
        "BrkReq_ControlFR": 0,
        "BrkReq_ControlRL": 0,
        "BrkReq_ControlRR": 0,
        "BrkReq_PressureFL": fl,
        "BrkReq_PressureFR": 0.0,
        "BrkReq_PressureRL": 0.0,
        "BrkReq_PressureRR": 0.0,
    }


def test_frames_at_their_cycle_times(rig: tuple[PlantNode, Listener, LockstepRunner]) -> None:
    node, listener, runner = rig
    runner.run(1.0)
    for name in ("SAS_SteeringAngle", "IMU_YawRateAccel", "WSS_WheelSpeeds", "HCU_BrakePressure"):
        times = [t for t, _ in listener.heard[name]]
        assert 100 <= len(times) <= 101, name
        gaps = {round(b - a, 6) for a, b in itertools.pairwise(times)}
        assert gaps == {0.01}, name
        assert listener.rx[name].lost_frames == 0
    assert node.summary()["sent"]["IMU_YawRateAccel"] == len(listener.heard["IMU_YawRateAccel"])


def test_sensor_frames_show_a_left_turn(rig: tuple[PlantNode, Listener, LockstepRunner]) -> None:
    node, listener, runner = rig
    runner.run(2.0)
    sas = listener.heard["SAS_SteeringAngle"][-1][1]
    imu = listener.heard["IMU_YawRateAccel"][-1][1]
    wss = listener.heard["WSS_WheelSpeeds"][-1][1]
    assert sas["SAS_SteeringWheelAngle"] == pytest.approx(30.0)
    assert imu["IMU_YawRate"] > 5.0
    assert imu["IMU_LatAccel"] > 1.0
    assert wss["WSS_SpeedFR"] > wss["WSS_SpeedFL"]  # outer wheels turn faster
    assert wss["WSS_SpeedRR"] > wss["WSS_SpeedRL"]
    expected = node.sim.state.r * 180 / math.pi
    assert imu["IMU_YawRate"] == pytest.approx(expected, abs=3 * 0.573 + 0.2)


def test_brake_request_builds_pressure_and_is_released_50ms_after_the_last(
    rig: tuple[PlantNode, Listener, LockstepRunner],
) -> None:
    node, listener, runner = rig
    listener.request = _request(60.0)
    listener.request_until = 0.5
    runner.run(0.5)
    assert node.sim.pressures[0] > 50.0
    assert node.sim.pressures[1:] == (0.0, 0.0, 0.0)
    runner.run(0.3)
    last_request = max(t for t in (k * 0.001 for k in range(501)) if round(t * 1000) % 10 == 5)
    received = node.sim.watchdog.last_valid_s
    assert received == pytest.approx(last_request + 0.001)  # heard on the plant's next tick
    # released on the first 1 ms step more than 50 ms after the last valid request
    assert node.sim.watchdog.events == [pytest.approx(received + 0.051, abs=1e-9)]
    assert node.sim.pressures == (0.0, 0.0, 0.0, 0.0)
    hcu = [(t, v) for t, v in listener.heard["HCU_BrakePressure"] if t > last_request + 0.06]
    assert all(v["HCU_FailSafe"] == 1 for _, v in hcu)
    wss = listener.heard["WSS_WheelSpeeds"]
    braked = [v for t, v in wss if 0.3 < t < 0.5]
    assert all(v["WSS_SpeedFL"] < v["WSS_SpeedRL"] for v in braked)  # brake slip on FL


def test_requests_failing_the_e2e_check_are_ignored_and_counted(
    rig: tuple[PlantNode, Listener, LockstepRunner],
) -> None:
    node, listener, runner = rig
    listener.request = _request(60.0)
    listener.corrupt = True
    runner.run(0.5)
    assert node.sim.pressures == (0.0, 0.0, 0.0, 0.0)
    counts = node.rx["ESP_BrakeRequest"].counts
    assert counts[MessageStatus.WRONG_CRC] == 50
    assert counts[MessageStatus.OK] == 0


@given(
    frames=st.lists(
        st.tuples(
            st.sampled_from([0x090, 0x0A0, 0x0B0, 0x123, 0x7FF]), st.binary(min_size=0, max_size=8)
        ),
        max_size=30,
    )
)
def test_garbage_frames_never_crash_the_node(codec: Codec, frames: list[tuple[int, bytes]]) -> None:
    with virtual_buses(2) as (plant_bus, test_bus):
        driver = DriverInput("straight", 20.0, 1.0)
        node = PlantNode(plant_bus, codec, PlantSimulation(load_vehicle("article"), driver))
        for i, (arbitration_id, data) in enumerate(frames):
            test_bus.send(frame(arbitration_id, data))
            node.poll(0.001 * i)
        assert node.sim.pressures == (0.0, 0.0, 0.0, 0.0)
        assert node.sim.t == pytest.approx(0.001 * max(len(frames) - 1, 0))
