"""Side slip at the limit (issue 14 §2): error rms ≤ 1° and max ≤ 2.5° open loop, from a
:class:`~espsim.plant.simulation.PlantSimulation` with the vehicle's seeded noisy sensors.

The speed fed to the estimator is :class:`~espsim.ecu.reference_speed.ReferenceSpeed` from the
same sensors (with the side-slip estimate's vy fed back), not the truth. β is compared with
the plant's true side slip while the car moves faster than the estimator's minimum speed.
"""

from __future__ import annotations

import math

import pytest
from sensed_run import CYCLE_S, sensed_run

from espsim.ecu.calibration import load_calibration
from espsim.ecu.model import Bicycle
from espsim.ecu.reference_speed import ReferenceSpeed
from espsim.ecu.side_slip import MIN_SPEED, SideSlipEstimator
from espsim.hil.scenarios.scenario import load_scenario
from espsim.plant.driver import DriverInput, StepSteer
from espsim.plant.vehicle import Vehicle, load_vehicle

RMS_DEG = 1.0
MAX_DEG = 2.5


def ramp_and_hold() -> DriverInput:
    """Article car at 80 km/h, coasting: steering ramped at 90 °/s to 90° from 1 s, held."""
    return DriverInput(
        "ramp-and-hold", 80.0 / 3.6, 6.0, steering_wheel_deg=StepSteer(90.0, 1.0, 90.0)
    )


def side_slip_errors(
    vehicle: Vehicle, calibration: str, driver: DriverInput, mu: float, seed: int = 1
) -> tuple[float, float, float]:
    """(rms error, max |error|, max |true β|), deg."""
    est = SideSlipEstimator(Bicycle.nominal(load_calibration(calibration).vehicle))
    speed = ReferenceSpeed(vehicle.body.track_width_m)
    squares, worst, beta_max, n = 0.0, 0.0, 0.0, 0
    for s in sensed_run(vehicle, driver, seed=seed):
        vx = speed.step(
            CYCLE_S, s.wheel_mps, s.pressures_bar, s.yaw_rate, s.ax, s.ay, s.delta, est.vy
        )
        beta = est.step(CYCLE_S, vx or 0.0, s.delta, s.yaw_rate, s.ay, mu)
        if s.truth.vx > MIN_SPEED:
            error = math.degrees(beta - s.truth.side_slip)
            squares += error * error
            worst = max(worst, abs(error))
            beta_max = max(beta_max, abs(math.degrees(s.truth.side_slip)))
            n += 1
    assert n > 100
    return math.sqrt(squares / n), worst, beta_max


def test_sedan_sine_with_dwell_6_5_a_esp_off() -> None:
    """The ESP-off sedan spins (β beyond 50°): the kinematics carry it."""
    sedan = load_vehicle("sedan")
    driver = load_scenario("sine-with-dwell").driver(sedan)
    rms, worst, beta_max = side_slip_errors(sedan, "sedan", driver, sedan.road.mu)
    assert beta_max > 20.0  # the run is at and beyond the limit
    assert rms <= RMS_DEG and worst <= MAX_DEG, f"rms {rms:.2f}°, max {worst:.2f}°"


def test_article_ramp_and_hold_at_mu_0_35() -> None:
    article = load_vehicle("article").with_mu(0.35)
    rms, worst, beta_max = side_slip_errors(article, "article", ramp_and_hold(), 0.35)
    assert beta_max > 1.0
    assert rms <= RMS_DEG and worst <= MAX_DEG, f"rms {rms:.2f}°, max {worst:.2f}°"


def test_the_linear_model_alone_loses_beta_at_the_limit() -> None:
    """With the kinematics never trusted (a friction estimate far too high: w stays 0) the
    same run misses the target: the blend is what holds β."""
    sedan = load_vehicle("sedan")
    driver = load_scenario("sine-with-dwell").driver(sedan)
    _, worst, _ = side_slip_errors(sedan, "sedan", driver, mu=50.0)
    assert worst > MAX_DEG


@pytest.mark.parametrize("ay", [0.0, 3.0, 9.0])
def test_weight_rule_and_standstill(ay: float) -> None:
    est = SideSlipEstimator(Bicycle.nominal(load_calibration("sedan").vehicle))
    est.step(CYCLE_S, 20.0, 0.0, ay / 20.0, ay, mu=1.0)  # a steady turn: r = ay / vx
    share = ay / 9.81
    expected = min(1.0, max(0.0, (share - 0.5) / 0.3))
    assert est.weight == pytest.approx(expected)
    assert est.step(CYCLE_S, MIN_SPEED * 0.5, 0.1, 0.3, ay) == 0.0
    assert est.vy == 0.0


@pytest.mark.parametrize(("drift", "expected"), [(0.5, 0.0), (1.25, 0.5), (3.0, 1.0)])
def test_a_yaw_rate_that_does_not_match_ay_is_a_drift(drift: float, expected: float) -> None:
    """|vx·r − ay| (m/s²) in DRIFT_START … DRIFT_FULL (1.0 … 1.5): the car slides although
    |ay| is far below the friction estimate (the road's friction dropped)."""
    est = SideSlipEstimator(Bicycle.nominal(load_calibration("sedan").vehicle))
    ay = 2.0  # 0.2 g on an estimated μ of 1: the μ share alone gives w = 0
    est.step(CYCLE_S, 20.0, 0.0, (ay + drift) / 20.0, ay, mu=1.0)
    assert est.weight == pytest.approx(expected)


def test_linear_vy_inverts_the_bicycle() -> None:
    model = Bicycle.nominal(load_calibration("sedan").vehicle)
    vx, delta, r, vy = 20.0, 0.03, 0.2, -0.3
    alpha_f = delta - (vy + model.a * r) / vx
    alpha_r = -(vy - model.b * r) / vx
    ay = (model.cf * alpha_f + model.cr * alpha_r) / model.mass
    est = SideSlipEstimator(model)
    assert est.linear_vy(vx, delta, r, ay) == pytest.approx(vy, rel=1e-9)
