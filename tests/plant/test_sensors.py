"""Sensor models: quantisation, saturation, bias, latency, seeded noise."""

from __future__ import annotations

import random
import statistics

import pytest

from espsim.plant.sensors import Sensor
from espsim.plant.vehicle import SensorError


def test_quantises_to_the_resolution_and_saturates() -> None:
    s = Sensor(SensorError(0.0, 0.0, 0.0), 0.1, -780.0, 780.0, "q")
    assert s.measure(0.0, 12.34) == pytest.approx(12.3)
    assert s.measure(0.0, 12.36) == pytest.approx(12.4)
    assert s.measure(0.0, 1000.0) == pytest.approx(780.0)
    assert s.measure(0.0, -1000.0) == pytest.approx(-780.0)


def test_bias() -> None:
    s = Sensor(SensorError(0.0, 0.5, 0.0), 0.01, -300.0, 300.0, "b")
    assert s.measure(0.0, 10.0) == pytest.approx(10.5)


def test_latency_delays_by_exactly_the_configured_time() -> None:
    s = Sensor(SensorError(0.0, 0.0, 0.005), 0.01, -300.0, 300.0, "l")
    out = [s.measure(k * 0.001, float(k)) for k in range(20)]
    assert out[:5] == [0.0] * 5  # nothing older than 5 ms yet: the first sample
    assert out[10] == pytest.approx(5.0)
    assert out[19] == pytest.approx(14.0)


def test_noise_is_seeded_and_has_the_configured_spread() -> None:
    err = SensorError(0.2, 0.0, 0.0)
    a = [Sensor(err, 0.01, -20.0, 20.0, "1:ay").measure(0.0, 0.0) for _ in range(1)]
    s1 = Sensor(err, 0.01, -20.0, 20.0, "1:ay")
    s2 = Sensor(err, 0.01, -20.0, 20.0, "1:ay")
    s3 = Sensor(err, 0.01, -20.0, 20.0, "2:ay")
    x1 = [s1.measure(0.0, 0.0) for _ in range(4000)]
    x2 = [s2.measure(0.0, 0.0) for _ in range(4000)]
    x3 = [s3.measure(0.0, 0.0) for _ in range(4000)]
    assert x1 == x2
    assert x1[0] == a[0]
    assert x1 != x3
    assert statistics.pstdev(x1) == pytest.approx(0.2, rel=0.05)
    assert abs(statistics.fmean(x1)) < 0.02


def test_the_plant_node_delays_its_sensors_by_the_configured_time_not_a_frame() -> None:
    """A 5 ms latency arrives as 5 ms on a 10 ms message (issue 13, §5): the node samples
    what delayed sensors see at every 1 ms step, not only when it sends."""
    import dataclasses
    import math

    from espsim.dbc import Codec
    from espsim.hil.loop.lockstep import LockstepRunner, virtual_buses
    from espsim.hil.loop.rig import build_plant
    from espsim.plant.driver import DriverInput, SineWithDwell
    from espsim.plant.vehicle import load_vehicle

    sedan = load_vehicle("sedan")
    exact = SensorError(0.0, 0.0, 0.005)  # no noise: the value shows the delay alone
    sensors = dataclasses.replace(sedan.sensors, yaw_rate=exact)
    vehicle = dataclasses.replace(sedan, sensors=sensors)
    codec = Codec()
    driver = DriverInput("swd", 22.0, 2.0, SineWithDwell(90.0))
    yaw_deg: dict[int, float] = {}  # the true yaw rate after each 1 ms step, by step

    with virtual_buses(2) as (bus, probe):
        plant = build_plant(vehicle, driver, bus, codec, seed=0, truth=False)
        plant.sim.on_step = lambda t, s, u: yaw_deg.update({round(t * 1000): math.degrees(s.r)})
        LockstepRunner([plant.node]).run(2.0)
        frames = []
        while (msg := probe.recv(0.0)) is not None:
            if msg.arbitration_id == codec.network.message("IMU_YawRateAccel").frame_id:
                frames.append(msg)
    resolution = codec.network.message("IMU_YawRateAccel").signal("IMU_YawRate").scale
    errors: dict[int, list[float]] = {5: [], 10: []}  # against the truth this many ms before
    rx = codec.receiver()
    for msg in frames[5:]:
        rx.receive(msg, msg.timestamp)
        reported = rx.value("IMU_YawRateAccel", "IMU_YawRate")
        for delay_ms, seen in errors.items():
            seen.append(abs(reported - yaw_deg[round(msg.timestamp * 1000) - delay_ms]))
    assert len(frames) > 150
    assert max(errors[5]) <= resolution / 2 + 1e-9  # exactly 5 ms old, to the resolution
    assert max(errors[10]) > 10 * resolution  # and not the previous frame's value


def test_below_its_minimum_reading_a_sensor_reads_zero_without_noise() -> None:
    from espsim.plant.vehicle import load_vehicle

    s = Sensor(SensorError(0.1, 0.0, 0.0, min_reading=0.1), 0.05, 0.0, 300.0, "wss")
    assert [s.measure(0.0, v) for v in (0.0, 0.04, 0.099)] == [0.0, 0.0, 0.0]
    moving = [s.measure(0.0, 5.0) for _ in range(200)]
    assert min(moving) < 5.0 < max(moving)  # noise above the minimum
    assert load_vehicle("sedan").sensors.wheel_speed.min_reading == 0.1  # active sensors
    assert SensorError(0.0, 0.0, 0.0).min_reading == 0.0  # other sensors: none


def test_the_noise_is_random_gauss_of_the_seeded_generator_to_the_bit() -> None:
    error = SensorError(0.37, 0.0, 0.0)
    sensor = Sensor(error, 1e-9, -1e9, 1e9, "gauss")
    reference = random.Random("gauss")
    for k in range(2001):  # odd: the cached second deviate of a pair is used too
        truth = 0.001 * k
        got = sensor.measure(0.0, truth)
        expected = round((truth + reference.gauss(0.0, 0.37)) / 1e-9) * 1e-9
        assert got == expected, k
