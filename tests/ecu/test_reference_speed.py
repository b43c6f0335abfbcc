"""Reference speed through hard braking (issue 14 §2): within 3 % or 0.5 m/s of the true speed
over ground with locked or cycling wheels, and exactly 0 at standstill.

Fed from a :class:`~espsim.plant.simulation.PlantSimulation` with the sedan's noisy sensors
(``tests/support/sensed_run.py``); "cycling" wheels come from a crude truth-based slip ABS
in that harness (a stimulus: the wheels lock and spin up as under an ABS).
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from sensed_run import CYCLE_S, sensed_run

from espsim.dbc.units import GRAVITY
from espsim.ecu.reference_speed import STILL_S, ReferenceSpeed
from espsim.hil.scenarios.scenario import load_scenario, on_road
from espsim.plant.driver import DriverInput
from espsim.plant.vehicle import Vehicle, load_vehicle

SEDAN = load_vehicle("sedan")
STAND = (0.0, 0.0, 0.0, 0.0)
ZERO_WITHIN_S = 1.0
"""s: the estimate reads 0 this long after the car stopped (the accelerometer settles from the
stop's jerk, then STILL_S)."""


def _at_150_bar(driver: DriverInput) -> DriverInput:
    def brake(t: float) -> float:
        return 150.0 * min(1.0, max(0.0, (t - 0.5) / 0.2))

    return dataclasses.replace(driver, brake_bar=brake)


def _errors(vehicle: Vehicle, driver: DriverInput, cycling: bool) -> tuple[float, float, float]:
    """(worst error / allowed, worst error m/s, the estimate's largest value at standstill)."""
    est = ReferenceSpeed(vehicle.body.track_width_m)
    worst_ratio = worst = at_rest = 0.0
    still_s = 0.0
    for s in sensed_run(vehicle, driver, seed=3, cycling=cycling):
        got = est.step(CYCLE_S, s.wheel_mps, s.pressures_bar, s.yaw_rate, s.ax, s.ay, s.delta)
        assert got is not None and got >= 0.0
        speed = math.hypot(s.truth.vx, s.truth.vy)
        still_s = still_s + CYCLE_S if speed < 0.01 else 0.0
        if still_s > ZERO_WITHIN_S:  # the car has stood for a while: the estimate says so
            at_rest = max(at_rest, got)
        error = abs(got - speed)
        worst = max(worst, error)
        worst_ratio = max(worst_ratio, error / max(0.5, 0.03 * speed))
    assert still_s > 1.0, "the run must end with the car at rest"
    return worst_ratio, worst, at_rest


@pytest.mark.parametrize("mu", [0.9, 0.3])
@pytest.mark.parametrize("cycling", [False, True], ids=["locked-120bar", "abs-cycling-150bar"])
def test_reference_speed_through_straight_braking(mu: float, cycling: bool) -> None:
    scenario, vehicle = on_road(load_scenario("straight-braking"), SEDAN, mu)
    driver = scenario.driver(vehicle)
    if cycling:
        driver = _at_150_bar(driver)
    ratio, worst, at_rest = _errors(vehicle, driver, cycling)
    assert ratio <= 1.0, f"max error {worst:.2f} m/s"
    assert at_rest == 0.0


def test_reference_speed_through_split_mu_braking_with_locked_wheels() -> None:
    """The plant-only car spins (it travels backwards for a while): with every wheel locked the
    speed falls at the magnitude of the measured acceleration, not at ax."""
    scenario = load_scenario("split-mu-braking")
    ratio, worst, at_rest = _errors(SEDAN, scenario.driver(SEDAN), cycling=False)
    assert ratio <= 1.0, f"max error {worst:.2f} m/s"
    assert at_rest == 0.0


def test_never_below_zero_and_zero_after_standstill() -> None:
    est = ReferenceSpeed(1.5)
    wheels = (0.3, 0.3, 0.3, 0.3)
    assert est.step(CYCLE_S, wheels, None, 0.0, 0.0, 0.0, 0.0) == pytest.approx(0.3)
    braked = (50.0, 50.0, 50.0, 50.0)
    for _ in range(20):  # a strong deceleration on wheels that read 0: never below 0
        v = est.step(CYCLE_S, STAND, braked, 0.0, -9.0, 0.0, 0.0)
        assert v is not None and v >= 0.0
    est = ReferenceSpeed(1.5)
    est.step(CYCLE_S, (5.0, 5.0, 5.0, 5.0), None, 0.0, 0.0, 0.0, 0.0)
    n = 0
    while est.vx != 0.0:  # wheels at 0 and a quiet accelerometer: drops to 0
        est.step(CYCLE_S, STAND, braked, 0.0, 0.0, 0.0, 0.0)
        n += 1
        assert n * CYCLE_S < STILL_S + 0.05
    assert n * CYCLE_S >= STILL_S - 1e-9


def test_locked_wheels_sliding_are_not_standstill() -> None:
    est = ReferenceSpeed(1.5)
    est.step(CYCLE_S, (20.0, 20.0, 20.0, 20.0), None, 0.0, 0.0, 0.0, 0.0)
    for _ in range(100):  # 1 s of locked wheels at 0.5 g
        v = est.step(CYCLE_S, STAND, (80.0, 80.0, 80.0, 80.0), 0.0, -4.9, 0.0, 0.0)
    assert v == pytest.approx(20.0 - 4.9, abs=0.1)


def test_a_spinning_wheel_does_not_lift_the_estimate() -> None:
    est = ReferenceSpeed(1.5)
    est.step(CYCLE_S, (20.0, 20.0, 20.0, 20.0), None, 0.0, 0.0, 0.0, 0.0)
    braked = (30.0, 30.0, 30.0, 0.0)
    for _ in range(50):  # RR, unbraked, jumps to 30 m/s while the others slip below the car
        v = est.step(CYCLE_S, (18.0, 18.0, 18.0, 30.0), braked, 0.0, -3.0, 0.0, 0.0)
    assert v == pytest.approx(20.0 - 50 * CYCLE_S * 3.0, abs=0.05)


@pytest.mark.parametrize("grade", [0.08, -0.08])
def test_the_accelerometer_offset_of_a_grade_is_learned_while_rolling(grade: float) -> None:
    """On a grade the accelerometer reads g·sin θ beyond the car's acceleration; 2 s of free
    rolling at constant speed learn it (less the 0.1 m/s² deadband), and braking afterwards
    predicts with it taken off."""
    offset = GRAVITY * math.sin(math.atan(grade))
    est = ReferenceSpeed(1.5)
    for _ in range(200):  # constant 20 m/s, the accelerometer reads the grade only
        est.step(CYCLE_S, (20.0, 20.0, 20.0, 20.0), STAND, 0.0, offset, 0.0, 0.0)
    assert est.offset == pytest.approx(offset - math.copysign(0.1, offset), abs=0.05)
    braked = (60.0, 60.0, 60.0, 60.0)
    v = 20.0
    for _ in range(100):  # 1 s at −5 m/s², wheels 10 % slow (no wheel lifts the estimate)
        v -= 5.0 * CYCLE_S
        got = est.step(CYCLE_S, (0.9 * v,) * 4, braked, 0.0, -5.0 + offset, 0.0, 0.0)  # type: ignore[arg-type]
    assert got == pytest.approx(v, abs=0.15)  # without the offset: 0.78 m/s off


def test_four_agreeing_steady_wheels_pull_a_high_estimate_down() -> None:
    est = ReferenceSpeed(1.5)
    est.step(CYCLE_S, (3.0, 3.0, 3.0, 3.0), STAND, 0.0, 0.0, 0.0, 0.0)
    lightly = (3.0, 3.0, 3.0, 3.0)
    for _ in range(30):  # lightly braked wheels at 2.6 m/s, the accelerometer reading nothing
        got = est.step(CYCLE_S, (2.6, 2.6, 2.6, 2.6), lightly, 0.0, 0.0, 0.0, 0.0)
    assert got == pytest.approx(2.6, abs=1e-9)  # 0.4 m/s at 2 m/s² takes 0.2 s
    hard = ReferenceSpeed(1.5)
    hard.step(CYCLE_S, (3.0, 3.0, 3.0, 3.0), STAND, 0.0, 0.0, 0.0, 0.0)
    for _ in range(5):  # the same wheels under hard braking (−5 m/s²): they may all slip alike
        got = hard.step(CYCLE_S, (2.6, 2.6, 2.6, 2.6), lightly, 0.0, -5.0, 0.0, 0.0)
    assert got == pytest.approx(3.0 - 5 * CYCLE_S * 5.0, abs=1e-6)  # the prediction, not 2.6


def test_with_the_driven_axle_known_the_undriven_wheels_give_the_speed() -> None:
    """Nothing brakes, the front (driven) wheels spin at 6 m/s over a car at 1 m/s."""
    est = ReferenceSpeed(1.5, driven=(0, 1))
    est.step(CYCLE_S, (1.0, 1.0, 1.0, 1.0), STAND, 0.0, 0.0, 0.0, 0.0)
    for _ in range(100):
        got = est.step(CYCLE_S, (6.0, 6.0, 1.0, 1.0), STAND, 0.0, 0.0, 0.0, 0.0)
    assert got == pytest.approx(1.0, abs=0.01)
    median = ReferenceSpeed(1.5)  # without: the median of the four is 3.5 m/s
    median.step(CYCLE_S, (1.0, 1.0, 1.0, 1.0), STAND, 0.0, 0.0, 0.0, 0.0)
    for _ in range(100):
        got = median.step(CYCLE_S, (6.0, 6.0, 1.0, 1.0), STAND, 0.0, 0.0, 0.0, 0.0)
    assert got == pytest.approx(3.5, abs=0.01)
