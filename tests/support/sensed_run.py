"""A plant run sampled the way the ECU sees it: every 10 ms the sedan's (or any vehicle's)
sensor values in SI units, with the plant's truth alongside. For estimator tests only.

Sensors are :class:`espsim.plant.sensors.Sensor` with the vehicle's own errors, seeded, scaled
to their DBC signals as the plant node does; delayed sensors observe every 1 ms step.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from espsim.dbc.network import load_network
from espsim.dbc.units import KPH_PER_MPS
from espsim.plant.driver import DriverInput
from espsim.plant.models.state import WHEEL_NAMES, VehicleState
from espsim.plant.sensors import Sensor
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import SensorError, Vehicle

CYCLE_S = 0.01
"""s: the ECU's task period."""
DUMP_SLIP = 0.2
BUILD_SLIP = 0.08


@dataclass(frozen=True)
class Sample:
    """What the ECU measures in one cycle (SI) and what is true."""

    t: float
    """s"""
    wheel_mps: tuple[float, float, float, float]
    pressures_bar: tuple[float, float, float, float]
    yaw_rate: float
    """rad/s"""
    ay: float
    """m/s²"""
    ax: float
    """m/s²"""
    delta: float
    """road-wheel angle from the steering sensor, rad"""
    truth: VehicleState


def sensed_run(
    vehicle: Vehicle,
    driver: DriverInput,
    seed: int = 0,
    noisy: bool = True,
    cycling: bool = False,
) -> Iterator[Sample]:
    """Run ``driver`` on ``vehicle`` (ESP off: plant only) and yield one sample per cycle.

    ``cycling``: a crude slip-threshold ABS made of the plant's truth (dump a wheel above
    ``DUMP_SLIP``, rebuild to the master cylinder below ``BUILD_SLIP``, hold between), so the
    wheels lock and spin up as under a real ABS: a stimulus, not a controller under test.
    """
    sim = PlantSimulation(vehicle, driver)
    net = load_network()
    errors = vehicle.sensors
    quiet = SensorError(0.0, 0.0, 0.0)

    def sensor(message: str, signal: str, error: SensorError) -> Sensor:
        sig = net.message(message).signal(signal)
        err = error if noisy else quiet
        return Sensor(err, sig.scale, sig.minimum, sig.maximum, f"{seed}:{signal}")

    swa = sensor("SAS_SteeringAngle", "SAS_SteeringWheelAngle", errors.steering_angle)
    yaw = sensor("IMU_YawRateAccel", "IMU_YawRate", errors.yaw_rate)
    lat = sensor("IMU_YawRateAccel", "IMU_LatAccel", errors.lat_accel)
    lon = sensor("IMU_YawRateAccel", "IMU_LongAccel", errors.long_accel)
    wheel = [sensor("WSS_WheelSpeeds", f"WSS_Speed{w}", errors.wheel_speed) for w in WHEEL_NAMES]
    press = [
        sensor("HCU_BrakePressure", f"HCU_Pressure{w}", errors.brake_pressure) for w in WHEEL_NAMES
    ]
    radius = vehicle.body.wheel_radius_m
    ratio = vehicle.body.steering_ratio
    per_cycle = round(CYCLE_S / sim.dt)
    while sim.t < driver.duration_s - 0.5 * sim.dt:
        for _ in range(per_cycle):
            sim.step()
            s, now = sim.state, sim.t
            yaw.observe(now, math.degrees(s.r))
            lat.observe(now, s.ay)
            lon.observe(now, s.ax)
        s, now = sim.state, sim.t
        if cycling:
            _cycle_abs(sim, radius)
        w = [wheel[i].measure(now, abs(s.omega[i]) * radius * KPH_PER_MPS) for i in range(4)]
        p = [press[i].measure(now, sim.pressures[i]) for i in range(4)]
        yield Sample(
            t=now,
            wheel_mps=(
                w[0] / KPH_PER_MPS,
                w[1] / KPH_PER_MPS,
                w[2] / KPH_PER_MPS,
                w[3] / KPH_PER_MPS,
            ),
            pressures_bar=(p[0], p[1], p[2], p[3]),
            yaw_rate=math.radians(yaw.measure(now, math.degrees(s.r))),
            ay=lat.measure(now, s.ay),
            ax=lon.measure(now, s.ax),
            delta=math.radians(swa.measure(now, sim.steering_wheel_deg())) / ratio,
            truth=s,
        )


def _cycle_abs(sim: PlantSimulation, radius: float) -> None:
    s = sim.state
    speed = math.hypot(s.vx, s.vy)
    master = sim.master_cylinder_bar()
    if master < 1.0 or speed < 1.0:
        sim.request(sim.t, (False,) * 4, (0.0,) * 4)  # type: ignore[arg-type]
        return
    targets = []
    for i in range(4):
        slip = 1.0 - abs(s.omega[i]) * radius / speed
        now_bar = sim.pressures[i]
        if slip > DUMP_SLIP:
            targets.append(0.0)
        elif slip < BUILD_SLIP:
            targets.append(master)
        else:
            targets.append(now_bar)
    sim.request(sim.t, (True, True, True, True), (targets[0], targets[1], targets[2], targets[3]))
