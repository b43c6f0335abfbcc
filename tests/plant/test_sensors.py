"""Sensor models: quantisation, saturation, bias, latency, seeded noise."""

from __future__ import annotations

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
