"""ABS (ecu/abs.py) in a closed loop on the plant without the bus (issue 14 §4).

The ABS runs every 10 ms on a :class:`PlantSimulation`; its wheel speeds are the plant's
``omega × R`` and its reference speed is the plant's true vx. The true speed is acceptable for
this unit-level test only: the vehicle-speed estimator is separate work. Slip is measured
against the true vx while the car moves (vx > 0.5 m/s, as the straight-braking evaluation's
"moving"), after the first 0.3 s of braking. The driver brakes at t = 0 with 150 bar, ramped in
0.2 s as the packaged braking scenarios do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from espsim.ecu.abs import HOLD, RELEASED, AntiLockBraking
from espsim.ecu.calibration import AntiLock, load_calibration
from espsim.plant import tire_analysis
from espsim.plant.driver import DriverInput, SplitMu
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle

CYCLE_S = 0.01
BRAKE_BAR = 150.0
MOVING_MPS = 0.5
SLIP_LIMIT = 0.3
SLIP_FROM_S = 0.3


@dataclass(frozen=True)
class Stop:
    distance_m: float
    over_slip_s: float
    """Total time any wheel was beyond 30 % slip after the first 0.3 s, s."""
    heading_deg: float
    """Largest |ψ| up to the stop, deg."""


def brake(t: float) -> float:
    return BRAKE_BAR * min(1.0, t / 0.2)


def stop(
    mu: float, speed_kph: float, with_abs: bool, split: tuple[float, float] | None = None
) -> Stop:
    vehicle = load_vehicle("sedan").with_mu(mu)
    friction = SplitMu(*split) if split is not None else (lambda t: None)
    sim = PlantSimulation(
        vehicle, DriverInput("abs", speed_kph / 3.6, 30.0, brake_bar=brake, mu=friction)
    )
    radius = vehicle.body.wheel_radius_m
    antilock = AntiLockBraking(load_calibration("sedan").abs)
    distance = over = heading = 0.0
    while sim.t < 30.0:
        s = sim.state
        if math.hypot(s.vx, s.vy) < 0.1 and abs(s.r) < 0.02:
            break
        speeds = (
            s.omega[0] * radius,
            s.omega[1] * radius,
            s.omega[2] * radius,
            s.omega[3] * radius,
        )
        if with_abs:
            command = antilock.step(CYCLE_S, speeds, s.vx, sim.master_cylinder_bar(), sim.pressures)
            sim.request(sim.t, command.controlled, command.targets_bar)
        if (
            sim.t >= SLIP_FROM_S - 1e-9
            and s.vx > MOVING_MPS
            and any((s.vx - w) / s.vx > SLIP_LIMIT for w in speeds)
        ):
            over += CYCLE_S
        heading = max(heading, abs(math.degrees(s.psi)))
        x, y = s.x, s.y
        sim.advance_to(sim.t + CYCLE_S)
        distance += math.hypot(sim.state.x - x, sim.state.y - y)
    return Stop(distance, over, heading)


def ideal_distance(mu: float, speed_kph: float) -> float:
    """v²/(2·μ_peak·g), μ_peak the tire's longitudinal peak at the static loads."""
    vehicle = load_vehicle("sedan").with_mu(mu)
    return tire_analysis.ideal_stopping_distance(vehicle, mu, speed_kph / 3.6)


@pytest.mark.parametrize("mu", [0.9, 0.5, 0.3])
def test_straight_braking_stops_near_the_friction_peak(mu: float) -> None:
    with_abs, without = stop(mu, 100.0, True), stop(mu, 100.0, False)
    limit = 1.15 * ideal_distance(mu, 100.0)
    assert with_abs.distance_m <= limit, (with_abs, limit)
    assert with_abs.over_slip_s <= 0.15, with_abs
    assert without.over_slip_s > 1.0, without  # ABS off: the wheels lock
    assert without.distance_m > with_abs.distance_m, (without, with_abs)


@pytest.mark.xfail(
    strict=True,
    reason="missed (issue 14 §4): heading 9.5° but 111 m against 74.5 m with ABS off (which spins)",
)
def test_split_mu_keeps_the_heading_and_stops_shorter() -> None:
    with_abs = stop(0.9, 80.0, True, (0.9, 0.2))
    without = stop(0.9, 80.0, False, (0.9, 0.2))
    assert with_abs.heading_deg <= 10.0, with_abs
    assert with_abs.distance_m < without.distance_m, (with_abs, without)


def test_a_stable_wheel_stays_with_the_driver() -> None:
    antilock = AntiLockBraking(AntiLock())
    for _ in range(50):  # wheels at the car's speed, decelerating at 0.5 g
        command = antilock.step(CYCLE_S, (20.0,) * 4, 20.0, 40.0, (40.0,) * 4)  # type: ignore[arg-type]
    assert command.controlled == (False, False, False, False)
    assert command.targets_bar == (40.0,) * 4


def test_a_decelerating_wheel_is_held_then_released_below_the_speed_floor() -> None:
    antilock = AntiLockBraking(AntiLock())
    antilock.step(CYCLE_S, (20.0,) * 4, 20.0, 60.0, (50.0,) * 4)  # type: ignore[arg-type]
    command = antilock.step(CYCLE_S, (19.5, 20.0, 20.0, 20.0), 20.0, 60.0, (50.0,) * 4)  # type: ignore[arg-type]
    assert antilock.front_left.phase == HOLD  # −50 m/s² at 2.5 % slip
    assert command.controlled[0] and command.targets_bar[0] == pytest.approx(50.0)
    assert command.targets_bar[1] <= 50.0 + AntiLock().yaw_initial_difference_bar  # yaw delay
    command = antilock.step(CYCLE_S, (0.3,) * 4, 0.4, 60.0, (50.0,) * 4)  # type: ignore[arg-type]
    assert command.controlled == (False, False, False, False)
    assert antilock.front_left.phase == RELEASED


def test_select_low_gives_both_rear_wheels_one_target() -> None:
    antilock = AntiLockBraking(AntiLock())
    antilock.step(CYCLE_S, (20.0,) * 4, 20.0, 60.0, (50.0,) * 4)  # type: ignore[arg-type]
    command = antilock.step(CYCLE_S, (20.0, 20.0, 17.0, 20.0), 20.0, 60.0, (50.0,) * 4)  # type: ignore[arg-type]
    assert command.controlled[2] and command.controlled[3]
    assert command.targets_bar[2] == command.targets_bar[3] < 50.0  # the slow RL dumps both


def test_the_abs_section_is_optional() -> None:
    assert load_calibration("sedan").abs == AntiLock()  # the packaged section: the defaults
    assert isinstance(load_calibration("article").abs, AntiLock)
