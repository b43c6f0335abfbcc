"""HCU: lag, rate limits, limits, the valve phases (build, hold, dump, pump) and the
brake-request watchdog.

Issue 13 replaced the rule target = max(driver, ESP request) by the valve-level rule: a wheel
the ESP controls follows its target above or below the master cylinder, every other wheel the
master cylinder (the tests of the old rule are replaced by the tests of the new one below)."""

from __future__ import annotations

import dataclasses
import itertools

import pytest

from espsim.plant.driver import DriverInput
from espsim.plant.hydraulics import (
    BUILD,
    DUMP,
    HOLD,
    NONE_CONTROLLED,
    PUMP,
    HydraulicUnit,
    RequestWatchdog,
    follow_pressure,
    follow_pressures,
)
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import Hydraulics, load_vehicle

PARAMS = Hydraulics(
    lag_s=0.02,
    build_rate_bar_per_s=300.0,
    release_rate_bar_per_s=600.0,
    pump_build_rate_bar_per_s=300.0,
    dump_rate_bar_per_s=600.0,
    max_pressure_bar=200.0,
    request_timeout_s=0.05,
)
DISTINCT = dataclasses.replace(
    PARAMS, build_rate_bar_per_s=250.0, pump_build_rate_bar_per_s=150.0, dump_rate_bar_per_s=900.0
)
"""Four different rates, so a test sees which one a phase uses."""
DT = 0.001
FL_ONLY = (True, False, False, False)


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
    assert dog.command(0.0) == (NONE_CONTROLLED, (0.0,) * 4)  # nothing requested, no event
    for k in range(10):
        dog.accept(k * 0.01, (True, False, True, False), (80.0, 0.0, 20.0, 0.0))
    last = 0.09
    held = ((True, False, True, False), (80.0, 0.0, 20.0, 0.0))
    assert dog.command(last + 0.05) == held  # exactly 50 ms: still held
    assert not dog.failsafe
    assert dog.command(last + 0.0501) == (NONE_CONTROLLED, (0.0,) * 4)
    assert dog.failsafe
    dog.command(last + 0.2)
    assert dog.events == [pytest.approx(last + 0.0501)]
    dog.accept(1.0, (True,) * 4, (5.0,) * 4)  # a new valid request resumes
    assert dog.command(1.01) == ((True,) * 4, (5.0,) * 4)
    assert not dog.failsafe


def _run(
    hcu: HydraulicUnit, master: float, controlled: tuple[bool, bool, bool, bool], target: float
) -> tuple[list[tuple[float, ...]], list[tuple[int, ...]]]:
    """Step ``hcu`` until nothing moves (at most 3 s): pressures and phases after each step."""
    pressures, phases = [], []
    for _ in range(3000):
        before = hcu.pressures
        hcu.step(master, controlled, (target,) * 4)
        pressures.append(hcu.pressures)
        phases.append(hcu.phases())
        if hcu.pressures == before:
            break
    return pressures, phases


def _steepest(pressures: list[tuple[float, ...]], start: tuple[float, ...], wheel: int) -> float:
    """Largest change of one wheel's pressure in one step, bar/s (signed by its direction)."""
    series = [start[wheel]] + [p[wheel] for p in pressures]
    steps = [b - a for a, b in itertools.pairwise(series)]
    return max(steps, key=abs) / DT


def _at(hcu: HydraulicUnit, master: float) -> None:
    """Every wheel settled at the master-cylinder pressure (uncontrolled)."""
    _run(hcu, master, NONE_CONTROLLED, 0.0)
    assert hcu.pressures == (master,) * 4


def test_an_uncontrolled_wheel_follows_the_driver_through_the_inlet_valve() -> None:
    hcu = HydraulicUnit(DISTINCT, DT)
    pressures, phases = _run(hcu, 90.0, NONE_CONTROLLED, 0.0)
    assert hcu.pressures == (90.0,) * 4
    assert _steepest(pressures, (0.0,) * 4, 0) == pytest.approx(250.0)  # inlet build rate
    assert {ph for step in phases for ph in step} == {BUILD}  # valves de-energised
    pressures, _ = _run(hcu, 10.0, NONE_CONTROLLED, 0.0)  # the driver lets go
    assert hcu.pressures == (10.0,) * 4
    assert _steepest(pressures, (90.0,) * 4, 3) == pytest.approx(-600.0)  # inlet release rate


def test_a_controlled_wheel_dumps_below_the_driver_at_the_dump_rate() -> None:
    hcu = HydraulicUnit(DISTINCT, DT)
    _at(hcu, 100.0)
    pressures, phases = _run(hcu, 100.0, FL_ONLY, 20.0)
    assert hcu.pressures == (20.0, 100.0, 100.0, 100.0)  # below the driver; others unchanged
    assert _steepest(pressures, (100.0,) * 4, 0) == pytest.approx(-900.0)
    assert phases[0][0] == DUMP and phases[-1][0] == HOLD
    assert all(ph[1:] == (BUILD,) * 3 for ph in phases)
    # a fall of 80 bar takes at least 80 / 900 s
    first_at = next(k for k, p in enumerate(pressures) if p[0] == 20.0)
    assert (first_at + 1) * DT >= 80.0 / 900.0 - DT


def test_a_controlled_wheel_builds_above_the_driver_only_with_the_pump() -> None:
    hcu = HydraulicUnit(DISTINCT, DT)
    _at(hcu, 30.0)
    pressures, phases = _run(hcu, 30.0, (False, True, False, False), 120.0)
    assert hcu.pressures == (30.0, 120.0, 30.0, 30.0)
    assert _steepest(pressures, (30.0,) * 4, 1) == pytest.approx(150.0)  # pump, not inlet
    assert phases[0][1] == PUMP and phases[-1][1] == HOLD


def test_a_controlled_wheel_below_the_driver_rebuilds_through_the_inlet_valve() -> None:
    hcu = HydraulicUnit(DISTINCT, DT)
    _at(hcu, 100.0)
    _run(hcu, 100.0, FL_ONLY, 10.0)
    pressures, phases = _run(hcu, 100.0, FL_ONLY, 70.0)  # still below the master cylinder
    assert hcu.pressures[0] == 70.0
    assert _steepest(pressures, (10.0, 100.0, 100.0, 100.0), 0) == pytest.approx(250.0)
    assert phases[0][0] == BUILD


def test_failsafe_returns_every_wheel_to_the_drivers_pressure_after_the_timeout() -> None:
    """FL dumped below the driver, FR pumped above: 30 ms (the sedan's ``request_timeout_s``,
    3 cycles) after the last valid request all four
    wheels go back to the master-cylinder pressure; nothing the ESP built stays."""
    vehicle = load_vehicle("sedan")
    sim = PlantSimulation(vehicle, DriverInput("braking", 20.0, 3.0, brake_bar=lambda t: 60.0))
    sim.advance_to(0.5)
    assert sim.pressures == (60.0,) * 4
    last = 0.0
    while sim.t < 1.0 - 1e-9:  # a request every 10 ms
        last = sim.t
        sim.request(last, (True, True, False, False), (5.0, 110.0, 0.0, 0.0))
        sim.advance_to(last + 0.01)
    assert sim.pressures[0] == 5.0 and sim.pressures[1] == 110.0
    assert sim.pressures[2:] == (60.0, 60.0)
    timeout = vehicle.hydraulics.request_timeout_s
    assert timeout == 0.03
    sim.advance_to(last + timeout)
    assert not sim.watchdog.failsafe and sim.pressures[0] == 5.0  # 30 ms: still controlled
    sim.advance_to(last + timeout + 0.002)
    assert sim.watchdog.failsafe
    assert sim.watchdog.events == [pytest.approx(last + timeout + 0.001, abs=1e-9)]
    assert sim.valve_phases() == (BUILD,) * 4
    sim.advance_to(last + 1.0)
    assert sim.pressures == (60.0,) * 4
    assert sim.master_cylinder_bar() == 60.0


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
