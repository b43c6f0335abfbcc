"""The plant node on a python-can virtual bus, stepped by the lockstep runner; the valve-level
HCU through it (the driver's master-cylinder pressure on the bus, a controlled wheel below and
above it, the fail-safe) and the new brake-request and HCU signals through cantools."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import can
import cantools
import pytest
from hypothesis import given
from hypothesis import strategies as st

from espsim.dbc import DBC_PATH, Codec, MessageStatus
from espsim.dbc.raw import frame, with_crc_corrupted
from espsim.ecu.calibration import load_calibration
from espsim.ecu.node import EcuNode
from espsim.hil.loop.lockstep import LockstepRunner, virtual_buses
from espsim.plant.driver import Constant, DriverInput
from espsim.plant.hydraulics import BUILD, DUMP, PUMP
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
            status = self.rx.receive(msg, now)
            if status is not None and status.usable:  # accepted (the first: INITIAL)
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


def test_brake_request_builds_pressure_and_is_released_30ms_after_the_last(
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
    # released on the first 1 ms step more than the timeout (30 ms) after the last valid request
    timeout = node.sim.vehicle.hydraulics.request_timeout_s
    assert timeout == 0.03
    assert node.sim.watchdog.events == [pytest.approx(received + timeout + 0.001, abs=1e-9)]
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


DRIVER_BAR = 60.0
WHEELS = ("FL", "FR", "RL", "RR")


def _controlling(controlled: dict[str, float]) -> dict[str, float]:
    """The ESP controls the named wheels with those targets (bar); the others are the driver's."""
    values: dict[str, float] = {}
    for w in WHEELS:
        values[f"BrkReq_Control{w}"] = int(w in controlled)
        values[f"BrkReq_Pressure{w}"] = controlled.get(w, 0.0)
    return values


@pytest.fixture
def braking(codec: Codec) -> Iterator[tuple[PlantNode, Listener, LockstepRunner]]:
    """The driver holds 60 bar in the master cylinder from 0.1 s on, straight ahead."""
    with virtual_buses(2) as (plant_bus, test_bus):
        vehicle = load_vehicle("sedan")
        driver = DriverInput(
            "braking", 25.0, 5.0, brake_bar=lambda t: DRIVER_BAR if t >= 0.1 else 0.0
        )
        node = PlantNode(plant_bus, codec, PlantSimulation(vehicle, driver), seed=5)
        listener = Listener(test_bus, codec)
        yield node, listener, LockstepRunner([node, listener])


def test_the_hcu_frame_reports_the_drivers_master_cylinder_pressure(
    braking: tuple[PlantNode, Listener, LockstepRunner],
) -> None:
    node, listener, runner = braking
    runner.run(0.6)
    noise = node.sim.vehicle.sensors.brake_pressure.noise_std
    heard = listener.heard["HCU_BrakePressure"]
    before = [v["HCU_MasterCylinderPressure"] for t, v in heard if t < 0.1]
    after = [v for t, v in heard if t > 0.4]
    assert before and max(before) <= 4 * noise  # only sensor noise before the pedal
    assert len(after) >= 15
    for v in after:
        assert v["HCU_MasterCylinderPressure"] == pytest.approx(DRIVER_BAR, abs=4 * noise)
        for w in WHEELS:  # nothing controlled: every wheel at the driver's pressure
            assert v[f"HCU_Pressure{w}"] == pytest.approx(DRIVER_BAR, abs=4 * noise)


def test_a_controlled_wheel_goes_below_and_above_the_driver_and_failsafe_returns_it(
    braking: tuple[PlantNode, Listener, LockstepRunner],
) -> None:
    """FL dumped to 10 bar and FR pumped to 100 bar while the driver holds 60 bar; RL and RR
    stay with the driver. 30 ms after the last valid request every wheel is back with the
    driver (nothing the ESP built stays) and the HCU frame says FailSafe."""
    node, listener, runner = braking
    runner.run(0.5)
    sim = node.sim
    assert sim.pressures == (DRIVER_BAR,) * 4
    listener.request = _controlling({"FL": 10.0, "FR": 100.0})
    listener.request_until = 1.0
    runner.run(0.02)
    assert sim.valve_phases()[:2] == (DUMP, PUMP)
    assert sim.valve_phases()[2:] == (BUILD, BUILD)
    runner.run(0.48)
    assert sim.pressures == (10.0, 100.0, DRIVER_BAR, DRIVER_BAR)
    wss = listener.heard["WSS_WheelSpeeds"][-1][1]
    assert wss["WSS_SpeedFR"] < wss["WSS_SpeedFL"]  # more brake slip on the pumped wheel
    runner.run(0.3)
    received = sim.watchdog.last_valid_s
    assert received is not None and received < 1.0
    timeout = sim.vehicle.hydraulics.request_timeout_s
    assert sim.watchdog.events == [pytest.approx(received + timeout + 0.001, abs=1e-9)]
    assert sim.pressures == (DRIVER_BAR,) * 4
    late = [v for t, v in listener.heard["HCU_BrakePressure"] if t > received + 0.06]
    assert late and all(v["HCU_FailSafe"] == 1 for v in late)
    assert node.summary()["hcu_releases"] == sim.watchdog.events


def test_the_new_signals_round_trip_through_cantools(codec: Codec) -> None:
    """The codec's frames decode with cantools to the values sent, and cantools' frames (CRC and
    counter by the codec's E2E) decode through the codec."""
    db = cantools.database.load_file(str(DBC_PATH), strict=True)
    tx, rx = codec.transmitter(), codec.receiver()
    request = _controlling({"FL": 12.3, "RR": 204.7})
    hcu = {
        "HCU_Valid": 1,
        "HCU_FailSafe": 0,
        "HCU_MasterCylinderPressure": 87.25,
        **{f"HCU_Pressure{w}": p for w, p in zip(WHEELS, (1.5, 250.0, 0.0, 87.0), strict=True)},
    }
    for k, (name, values) in enumerate((("ESP_BrakeRequest", request), ("HCU_BrakePressure", hcu))):
        msg = tx.encode(name, values, timestamp=0.01 * k)
        decoded = db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
        for signal, value in values.items():
            assert decoded[signal] == pytest.approx(value, abs=1e-9), signal
        # cantools encodes the same payload bits; the codec accepts it as the next frame
        again = db.encode_message(name, {**decoded}, strict=True)
        assert bytes(again) == bytes(msg.data)
        assert rx.receive(
            can.Message(arbitration_id=msg.arbitration_id, data=again, is_extended_id=False), 0.0
        ).usable  # INITIAL for the first
        assert rx[name].values == pytest.approx({**decoded})


def test_the_ecu_takes_the_master_cylinder_pressure_and_controls_only_what_it_brakes(
    codec: Codec,
) -> None:
    """An HCU frame on the bus reaches the ECU's inputs; an ESP that brakes nothing controls no
    wheel (every wheel left to the driver)."""
    with virtual_buses(2) as (ecu_bus, test_bus):
        ecu = EcuNode(ecu_bus, codec, load_calibration("sedan"))
        tx = codec.transmitter()
        values = {
            "HCU_Valid": 1,
            "HCU_FailSafe": 0,
            "HCU_MasterCylinderPressure": 42.5,
            **{f"HCU_Pressure{w}": 42.5 for w in WHEELS},
        }
        test_bus.send(tx.encode("HCU_BrakePressure", values, timestamp=0.0))
        ecu.poll(0.001)
        assert ecu.inputs(0.001).master_cylinder_bar is None  # INITIAL: E2E state INIT
        test_bus.send(tx.encode("HCU_BrakePressure", values, timestamp=0.01))
        ecu.poll(0.011)
        assert ecu.inputs(0.011).master_cylinder_bar == 42.5  # OK: VALID
        out = ecu.last_output
        assert out is not None and out.controlled == (False,) * 4
        assert out.targets_bar == (0.0,) * 4


def test_the_lockstep_loop_collects_between_ticks_and_restores_the_threshold() -> None:
    """The runner's own young+middle pass every GC_EVERY_TICKS, between two ticks (so the
    interpreter's passes stay short: the t = 75.7 s cycle, issue 20); the threshold restored."""
    import gc

    from espsim.hil.loop.lockstep import GC_EVERY_TICKS, YOUNG_COLLECTION_THRESHOLD

    seen: list[int] = []
    passes: list[tuple[int, int]] = []
    polling = False

    class Probe:
        def poll(self, now: float) -> None:
            nonlocal polling
            polling = True
            seen.append(gc.get_threshold()[0])
            polling = False

    def on_gc(phase: str, info: dict[str, int]) -> None:
        if phase == "start" and not polling and info["generation"] == 1:
            passes.append((info["generation"], len(seen)))

    before = gc.get_threshold()
    runner = LockstepRunner([Probe()])
    runner.run(0.001)  # the first call's full collection, before the clock starts
    gc.callbacks.append(on_gc)
    try:
        runner.run(GC_EVERY_TICKS * 0.001)
    finally:
        gc.callbacks.remove(on_gc)
    assert gc.get_threshold() == before
    assert seen and all(t == max(before[0], YOUNG_COLLECTION_THRESHOLD) for t in seen)
    # ticks 2..1001: the runner's pass after tick 1000, with 1 + 1 + 1 + 999 polls seen
    assert (1, 1002) in passes
