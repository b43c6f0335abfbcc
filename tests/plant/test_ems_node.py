"""The engine ECU (EMS) the plant node emulates, on a python-can virtual bus: it reports the
engine's torque every 10 ms and obeys the ESP's torque-reduction request while it is valid."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import can
import pytest

from espsim.dbc import Codec, MessageStatus
from espsim.dbc.raw import with_crc_corrupted
from espsim.hil.loop.lockstep import LockstepRunner, virtual_buses
from espsim.plant.driver import DriverInput
from espsim.plant.node import PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle

REDUCTION = 40.0


class Esp:
    """A test-side ESP: records EMS_EngineTorque, sends torque requests every 10 ms."""

    def __init__(self, bus: can.BusABC, codec: Codec) -> None:
        self.bus = bus
        self.rx = codec.receiver()
        self.tx = codec.transmitter()
        self.heard: list[tuple[float, dict[str, float]]] = []
        self.reduction: float | None = None
        self.until = math.inf
        self.corrupt = False

    def poll(self, now: float) -> None:
        while (msg := self.bus.recv(0.0)) is not None:
            status = self.rx.receive(msg, now)
            if status is not None and status.usable and msg.arbitration_id == 0x0A8:
                self.heard.append((now, dict(self.rx["EMS_EngineTorque"].values)))
        if self.reduction is not None and now <= self.until and round(now * 1000) % 10 == 5:
            values = {"EngReq_Active": 1, "EngReq_TorqueReduction": self.reduction}
            msg = self.tx.encode("ESP_EngineRequest", values, timestamp=now)
            self.bus.send(with_crc_corrupted(msg) if self.corrupt else msg)


@pytest.fixture
def rig(codec: Codec) -> Iterator[tuple[PlantNode, Esp, LockstepRunner]]:
    """The sedan at 10 km/h, full throttle from 0.1 s, on a dry road."""
    with virtual_buses(2) as (plant_bus, test_bus):
        vehicle = load_vehicle("sedan").with_mu(0.9)
        driver = DriverInput("pull", 10 / 3.6, 5.0, throttle_pct=lambda t: 30.0)
        node = PlantNode(plant_bus, codec, PlantSimulation(vehicle, driver), seed=3)
        esp = Esp(test_bus, codec)
        yield node, esp, LockstepRunner([node, esp])


def test_the_ems_reports_its_torque_every_10_ms(rig: tuple[PlantNode, Esp, LockstepRunner]) -> None:
    node, esp, runner = rig
    runner.run(1.0)
    times = [t for t, _ in esp.heard]
    assert 100 <= len(times) <= 101
    assert {round(b - a, 6) for a, b in itertools.pairwise(times)} == {0.01}
    _, last = esp.heard[-1]
    engine = node.sim.engine
    assert last["EMS_Engaged"] == 1 and last["EMS_TorqueReductionActive"] == 0
    assert last["EMS_PedalPosition"] == pytest.approx(30.0, abs=0.4)
    assert last["EMS_ActualTorque"] == pytest.approx(engine.torque_nm, abs=0.5)
    assert last["EMS_DriverTorque"] == pytest.approx(engine.driver_nm, abs=0.5)
    assert last["EMS_ActualTorque"] > 20.0  # the pedal drives the car


def test_a_valid_request_reduces_the_torque_until_it_times_out(
    rig: tuple[PlantNode, Esp, LockstepRunner],
) -> None:
    node, esp, runner = rig
    runner.run(0.5)
    esp.reduction, esp.until = REDUCTION, 1.5
    runner.run(1.0)  # to 1.5 s: 1 s of requests, ten lags long
    engine = node.sim.engine
    assert engine.torque_nm == pytest.approx((1 - REDUCTION / 100) * engine.driver_nm, rel=0.02)
    _, frame = esp.heard[-1]
    assert frame["EMS_TorqueReductionActive"] == 1
    assert frame["EMS_ActualTorque"] < 0.7 * frame["EMS_DriverTorque"]
    last = node.sim.torque_request.last_valid_s
    assert last is not None
    runner.run(1.0)  # requests stopped: after 50 ms the driver's torque returns
    assert node.sim.torque_request.events == [pytest.approx(last + 0.051, abs=1e-9)]
    assert engine.torque_nm == pytest.approx(engine.driver_nm, rel=0.01)
    late = [v for t, v in esp.heard if t > last + 0.06]
    assert late and all(v["EMS_TorqueReductionActive"] == 0 for v in late)
    assert node.summary()["ems_request_timeouts"] == node.sim.torque_request.events


def test_requests_failing_the_e2e_check_are_counted_and_dropped(
    rig: tuple[PlantNode, Esp, LockstepRunner],
) -> None:
    node, esp, runner = rig
    esp.reduction, esp.corrupt = REDUCTION, True
    runner.run(1.0)
    counts = node.rx["ESP_EngineRequest"].counts
    assert counts[MessageStatus.WRONG_CRC] == 100
    assert counts[MessageStatus.OK] == 0
    engine = node.sim.engine
    assert engine.torque_nm == pytest.approx(engine.driver_nm, rel=0.01)  # not reduced
    assert node.sim.torque_request.last_valid_s is None


def test_without_a_throttle_the_ems_idles_in_neutral(codec: Codec) -> None:
    with virtual_buses(2) as (plant_bus, test_bus):
        driver = DriverInput("coast", 20.0, 1.0)
        node = PlantNode(plant_bus, codec, PlantSimulation(load_vehicle("sedan"), driver))
        esp = Esp(test_bus, codec)
        esp.reduction = REDUCTION
        LockstepRunner([node, esp]).run(0.5)
    _, frame = esp.heard[-1]
    assert frame["EMS_Engaged"] == 0 and frame["EMS_TorqueReductionActive"] == 0
    assert frame["EMS_ActualTorque"] == 0.0
    assert frame["EMS_EngineSpeed"] == pytest.approx(800.0, abs=0.25)  # idle
    assert node.sim.inputs.drive_nm == (0.0, 0.0, 0.0, 0.0)
