"""HCU: lag, rate limits, limits, and the brake-request watchdog."""

from __future__ import annotations

import pytest

from espsim.plant.hydraulics import RequestWatchdog, follow_pressure, follow_pressures
from espsim.plant.vehicle import Hydraulics

PARAMS = Hydraulics(
    lag_s=0.02,
    build_rate_bar_per_s=300.0,
    release_rate_bar_per_s=600.0,
    max_pressure_bar=200.0,
    request_timeout_s=0.05,
)
DT = 0.001


def _time_to(target: float, start: float, reach: float) -> float:
    p, t = start, 0.0
    while (p < reach) if reach > start else (p > reach):
        p = follow_pressure(p, target, DT, PARAMS)
        t += DT
        assert t < 5.0
    return t


def test_build_is_rate_limited() -> None:
    # 0 → 150 bar at 300 bar/s needs at least 0.5 s
    assert _time_to(150.0, 0.0, 149.0) >= 149.0 / 300.0 - DT


def test_release_is_faster_but_limited() -> None:
    t = _time_to(0.0, 150.0, 1.0)
    assert 149.0 / 600.0 - DT <= t < _time_to(150.0, 0.0, 149.0)


def test_small_steps_follow_the_first_order_lag() -> None:
    p = follow_pressure(10.0, 12.0, 0.02, PARAMS)  # one time constant
    assert p == pytest.approx(12.0 - 2.0 * 0.3679, abs=1e-3)


def test_limits() -> None:
    p = 0.0
    for _ in range(3000):
        p = follow_pressure(p, 500.0, DT, PARAMS)
    assert p == 200.0
    assert follow_pressure(1.0, -50.0, 1.0, PARAMS) == 0.0
    assert follow_pressures((0.0,) * 4, (10.0, 0.0, 0.0, 0.0), DT, PARAMS)[1:] == (0.0,) * 3


def test_watchdog_releases_after_the_timeout_and_records_it_once() -> None:
    dog = RequestWatchdog(timeout_s=0.05)
    assert dog.targets(0.0) == (0.0,) * 4  # nothing requested yet: nothing applied, no event
    for k in range(10):
        dog.accept(k * 0.01, True, (80.0, 0.0, 20.0, 0.0))
    last = 0.09
    assert dog.targets(last + 0.05) == (80.0, 0.0, 20.0, 0.0)  # exactly 50 ms: still held
    assert not dog.failsafe
    assert dog.targets(last + 0.0501) == (0.0,) * 4
    assert dog.failsafe
    dog.targets(last + 0.2)
    assert dog.events == [pytest.approx(last + 0.0501)]
    dog.accept(1.0, True, (5.0, 5.0, 5.0, 5.0))  # a new valid request resumes
    assert dog.targets(1.01) == (5.0,) * 4
    assert not dog.failsafe


def test_inactive_request_means_no_pressure_and_driver_always_passes() -> None:
    dog = RequestWatchdog(timeout_s=0.05)
    dog.accept(0.0, False, (80.0, 80.0, 80.0, 80.0))
    assert dog.targets(0.01) == (0.0,) * 4
    assert dog.targets(1.0, driver_bar=30.0) == (30.0,) * 4  # released ESP, driver still brakes


def test_four_wheels_at_once_equal_each_wheel_alone() -> None:
    """follow_pressures (constants worked out once, wheels at their target skipped) gives
    exactly what follow_pressure gives wheel by wheel."""
    import random

    from espsim.plant.vehicle import load_vehicle

    params = load_vehicle("sedan").hydraulics
    rng = random.Random(3)
    levels = [0.0, 0.04, 1.0, 50.0, 199.99, 200.0, 250.0, -5.0]
    for _ in range(2000):
        p = tuple(rng.choice([rng.uniform(0, 200), rng.choice(levels[:6])]) for _ in range(4))
        t = tuple(rng.choice([rng.uniform(-10, 260), rng.choice(levels), p[i]]) for i in range(4))
        dt = rng.choice([0.001, 0.01])
        together = follow_pressures(p, t, dt, params)  # type: ignore[arg-type]
        alone = tuple(follow_pressure(p[i], t[i], dt, params) for i in range(4))
        assert together == alone, (p, t, dt)
