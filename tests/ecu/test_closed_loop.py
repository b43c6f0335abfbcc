"""The ESP on the plant, closed loop over CAN: interventions, no false interventions, estimation."""

from __future__ import annotations

import bisect
import math
from dataclasses import replace

import pytest
from closed_loop import closed_loop

from espsim.ecu.calibration import load_calibration
from espsim.ecu.esp import EspState
from espsim.plant.driver import DriverInput, SineSteer, SineWithDwell, StepSteer
from espsim.plant.vehicle import load_vehicle

SWD = DriverInput("sine with dwell 180 deg", 22.0, 6.0, SineWithDwell(180.0, start_s=1.0))


def _max_beta_deg(beta: list[float]) -> float:
    return math.degrees(max(abs(b) for b in beta))


def test_esp_keeps_the_article_car_from_spinning() -> None:
    vehicle = load_vehicle("article")  # mu = 0.35
    with closed_loop(vehicle, SWD, enabled=False) as off:
        off.runner.run(SWD.duration_s)
    with closed_loop(vehicle, SWD) as on:
        on.runner.run(SWD.duration_s)
    assert _max_beta_deg(off.trace.beta) > 20.0
    assert _max_beta_deg(on.trace.beta) < 5.0
    states = {o.state for o in on.trace.ecu}
    assert EspState.INTERVENING in states
    assert max(on.trace.brake_max) > 5.0  # the brakes did it
    assert on.ecu.fault is None
    assert on.ecu.esp.dtcs.stored() == []
    assert all(o.state is EspState.OFF for o in off.trace.ecu)
    assert max(off.trace.brake_max) == 0.0


def test_no_intervention_in_a_gentle_lane_change_on_a_dry_road() -> None:
    for vehicle, calibration, amplitude in (
        (load_vehicle("sedan"), "sedan", 12.0),
        (load_vehicle("article").with_mu(1.0), "article", 12.0),
    ):
        driver = DriverInput("lane change", 22.0, 5.0, SineSteer(amplitude, 0.5, 1.0))
        with closed_loop(vehicle, driver, calibration) as rig:
            rig.runner.run(driver.duration_s)
        states = {o.state for o in rig.trace.ecu[20:]}
        assert states == {EspState.READY}, (calibration, states)
        assert max(rig.trace.brake_max) == 0.0
        assert not any(o.request_active for o in rig.trace.ecu)
        peak_ay = max(abs(a) for a in rig.trace.ay)  # every plant step
        assert 0.5 < peak_ay < 4.0, (calibration, peak_ay)


@pytest.mark.xfail(
    reason="issue 14 §2 (estimator, not the ESC): the ESC now holds the article car at its "
    "limit (r 8.7 deg/s, the feedforward no longer pins 2800 N·m and holds it at 3 deg/s), "
    "where the article filter's known beta bias (stiffness x 0.35) gives 1.95 deg, not < 0.5",
    strict=True,
)
def test_kalman_filter_converges_from_a_wrong_initial_state() -> None:
    """The filter's own side slip (``side_slip = "filter"``): the kinematic blend, default
    since issue 14, integrates at the limit and keeps a wrong start there (about 1° here)."""
    vehicle = load_vehicle("article")  # seed-001 sensor noise, mu = 0.35
    step = 0.06 * 16.0 * 180.0 / math.pi  # seed 001: 0.06 rad road-wheel step at t = 1 s
    driver = DriverInput("step steer", 22.0, 4.0, StepSteer(step, start_s=1.0))
    article = load_calibration("article")
    calibration = replace(article, estimator=replace(article.estimator, side_slip="filter"))
    with closed_loop(vehicle, driver, calibration, seed=11) as rig:
        rig.runner.run(1.0)
        rig.ecu.esp.estimators.reset(vy=1.5, r=0.2)  # β ≈ 3.9° and a wrong yaw rate
        true_beta = rig.trace.beta[-1]
        rig.runner.run(driver.duration_s - 1.0)
    tr = rig.trace
    errors = []
    for t, beta_hat in zip(tr.ecu_t, tr.beta_hat, strict=True):
        if t >= 2.5:
            i = bisect.bisect_left(tr.t, t)
            errors.append(abs(math.degrees(beta_hat - tr.beta[min(i, len(tr.beta) - 1)])))
    assert len(errors) >= 140
    assert max(errors) < 0.5
    assert abs(math.degrees(math.atan2(1.5, 22.0) - true_beta)) > 3.0  # it really started wrong


def test_the_ecu_runs_on_its_own_calibration_not_the_plant_parameters() -> None:
    """A deliberate mismatch: the article ECU calibration on the heavier sedan."""
    sedan = load_vehicle("sedan").with_mu(0.35)
    with closed_loop(sedan, SWD, "article") as rig:
        rig.runner.run(SWD.duration_s)
    assert rig.ecu.esp.cal.vehicle.mass_kg == 1400.0
    assert rig.plant.sim.vehicle.body.mass_kg == 1610.0
    assert EspState.INTERVENING in {o.state for o in rig.trace.ecu}
    assert _max_beta_deg(rig.trace.beta) < 10.0


def test_no_false_dtcs_in_hard_driving() -> None:
    for vehicle, calibration in (
        (load_vehicle("article"), "article"),
        (load_vehicle("sedan"), "sedan"),
    ):
        driver = DriverInput("swd", 22.0, 6.0, SineWithDwell(200.0))
        with closed_loop(vehicle, driver, calibration) as rig:
            rig.runner.run(driver.duration_s)
        assert rig.ecu.esp.dtcs.stored() == [], calibration
