"""ABS (ecu/abs.py) in a closed loop on the plant without the bus (issue 14 §4).

The ABS runs every 10 ms on a :class:`PlantSimulation`; its wheel speeds are the plant's
``omega × R`` and its reference speed is the plant's true vx. The true speed is acceptable for
this unit-level test only: the vehicle-speed estimator is separate work. Slip is measured
against the true vx while the car moves (vx > 0.5 m/s, as the straight-braking evaluation's
"moving"), after the first 0.3 s of braking. The driver brakes at t = 0 with 150 bar, ramped in
0.2 s as the packaged braking scenarios do.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import pytest

from espsim.ecu.abs import (
    DUMP,
    HOLD,
    HOLD_AFTER_DUMP,
    RELEASED,
    SLOW_BUILD,
    AbsCommand,
    AntiLockBraking,
    WheelChannel,
)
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
    mu: float,
    speed_kph: float,
    with_abs: bool,
    split: tuple[float, float] | None = None,
    yaw_feedback: bool = False,
) -> Stop:
    """``yaw_feedback``: the ABS gets the true yaw rate as its yaw-rate error (the steering
    is straight, so the reference is 0), as the ESP gives it the measured one."""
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
            error = s.r if yaw_feedback else None
            command = antilock.step(
                CYCLE_S, speeds, s.vx, sim.master_cylinder_bar(), sim.pressures, error
            )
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
    reason='out of reach with the steering held straight (issue 14 §4, README "ABS"): '
    "heading 9.3° but 107 m against 74.5 m with ABS off (which spins)",
)
def test_split_mu_keeps_the_heading_and_stops_shorter() -> None:
    with_abs = stop(0.9, 80.0, True, (0.9, 0.2))
    without = stop(0.9, 80.0, False, (0.9, 0.2))
    assert with_abs.heading_deg <= 10.0, with_abs
    assert with_abs.distance_m < without.distance_m, (with_abs, without)


def test_split_mu_with_the_yaw_rate_stops_within_the_heading_budget() -> None:
    """With the yaw-rate error the front difference follows the predicted heading at the stop."""
    budget = AntiLock().yaw_heading_budget_deg
    with_feedback = stop(0.9, 80.0, True, (0.9, 0.2), yaw_feedback=True)
    assert with_feedback.heading_deg <= budget, with_feedback
    # it brakes the high-μ side harder than the low side alone could: shorter than μ 0.2
    assert with_feedback.distance_m < stop(0.2, 80.0, True).distance_m, with_feedback


def _constant_difference(difference_bar: float) -> Stop:
    """Split-μ stop with the front difference fixed (neither growing nor shrinking)."""
    cal = dataclasses.replace(
        AntiLock(),
        yaw_initial_difference_bar=difference_bar,
        yaw_difference_rate_bar_per_s=0.0,
    )
    vehicle = load_vehicle("sedan")
    sim = PlantSimulation(
        vehicle, DriverInput("abs", 80.0 / 3.6, 30.0, brake_bar=brake, mu=SplitMu(0.9, 0.2))
    )
    radius = vehicle.body.wheel_radius_m
    antilock = AntiLockBraking(cal)
    distance = heading = 0.0
    while sim.t < 30.0 and math.hypot(sim.state.vx, sim.state.vy) > 0.1:
        s = sim.state
        speeds = tuple(w * radius for w in s.omega)
        command = antilock.step(CYCLE_S, speeds, s.vx, sim.master_cylinder_bar(), sim.pressures)  # type: ignore[arg-type]
        sim.request(sim.t, command.controlled, command.targets_bar)
        heading = max(heading, abs(math.degrees(s.psi)))
        x, y = s.x, s.y
        sim.advance_to(sim.t + CYCLE_S)
        distance += math.hypot(sim.state.x - x, sim.state.y - y)
    return Stop(distance, 0.0, heading)


def test_with_the_steering_straight_a_shorter_split_mu_stop_costs_the_heading() -> None:
    """Why the test above fails (README "ABS"): with δ = 0 only the yaw rate's own tire forces
    hold a brake moment, so the heading grows with ∫Mz ds; a front difference that stops the car
    within 10° brakes only a little harder than the low side, and one that stops it shorter
    than ABS off (74.5 m, spinning) turns it far beyond 10°."""
    without = stop(0.9, 80.0, False, (0.9, 0.2)).distance_m
    runs = [_constant_difference(d) for d in (8.0, 12.0, 40.0)]
    for run in runs:
        assert (run.heading_deg <= 10.0) <= (run.distance_m > without), (run, without)
    assert runs[0].heading_deg < runs[1].heading_deg  # more difference, more heading
    assert runs[-1].distance_m < without < runs[0].distance_m


def test_the_reapply_steps_back_towards_the_lock_pressure() -> None:
    channel = WheelChannel(AntiLock())
    cal = channel.cal
    channel.step(CYCLE_S, 20.0, 20.0, 100.0, 60.0)
    channel.step(CYCLE_S, 17.0, 20.0, 100.0, 60.0)  # 15 % slip: dump from 60 bar
    assert channel.phase == DUMP and channel.lock_bar == pytest.approx(60.0)
    for speed in (17.0, 17.1, 17.2):  # recovering slowly: hold after the dump
        channel.step(CYCLE_S, speed, 20.0, 100.0, 30.0)
    assert channel.phase == HOLD_AFTER_DUMP
    channel.step(CYCLE_S, 17.3, 20.0, 100.0, 30.0)  # +10 m/s²: re-accelerated beyond +a
    target = channel.step(CYCLE_S, 17.3, 20.0, 100.0, 30.0)  # and back below it: build
    assert channel.phase == SLOW_BUILD
    # the step, then this cycle's slow build on top (20 m/s: the full slow rate)
    assert target == pytest.approx(
        cal.reapply_fraction * 60.0 + cal.slow_build_rate_bar_per_s * CYCLE_S
    )


def _split_cycle(antilock: AntiLockBraking, error: float) -> AbsCommand:
    """One cycle of a split-μ stop at 20 m/s: FR (low μ) held in control at 20 bar, FL free."""
    speeds = (20.0, 19.4, 20.0, 20.0)  # FR 3 % slip
    return antilock.step(CYCLE_S, speeds, 20.0, 100.0, (60.0, 20.0, 60.0, 60.0), error)  # type: ignore[arg-type]


def test_the_front_difference_shrinks_when_the_predicted_heading_leaves_the_budget() -> None:
    antilock = AntiLockBraking(AntiLock())
    antilock.front_right.phase = HOLD  # the low-μ front wheel is under control
    _split_cycle(antilock, 0.0)
    start = antilock.yaw_allowed_bar
    _split_cycle(antilock, 0.0)  # on course: grows
    assert antilock.yaw_allowed_bar > start
    grown = antilock.yaw_allowed_bar
    antilock.heading = math.radians(AntiLock().yaw_heading_budget_deg)  # the budget is spent
    command = _split_cycle(antilock, math.radians(1.0))  # and it still yaws left, slowly
    assert antilock.yaw_allowed_bar < grown
    assert command.targets_bar[0] == pytest.approx(20.0 + antilock.yaw_allowed_bar)


def test_a_difference_that_counters_the_yaw_is_not_limited() -> None:
    antilock = AntiLockBraking(AntiLock())
    antilock.front_right.phase = HOLD
    _split_cycle(antilock, 0.0)
    # the car yaws right (away from the harder-braked left) at 10 deg/s: FL is left alone
    command = _split_cycle(antilock, math.radians(-10.0))
    assert command.targets_bar[0] == pytest.approx(100.0)
    assert not command.controlled[0]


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
