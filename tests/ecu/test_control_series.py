"""The feedback alone holds the car (issue 14 §3): a reduced FMVSS 126 series on the sedan with
``controller.feedforward_gain = 0`` and the packaged ramp-and-hold on the article car, in
lockstep (about a second of CPU per run, like the other lockstep scenario tests)."""

from __future__ import annotations

import dataclasses

import pytest

from espsim.ecu.calibration import Calibration, load_calibration
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.hil.scenarios.scenario import load_scenario, reference_amplitude
from espsim.hil.scenarios.series import series_scenario
from espsim.plant.vehicle import load_vehicle

SEDAN = load_vehicle("sedan")


def _without_feedforward(cal: Calibration) -> Calibration:
    return dataclasses.replace(
        cal, controller=dataclasses.replace(cal.controller, feedforward_gain=0.0)
    )


@pytest.mark.parametrize("k", [3.0, 6.5, 15.6])
@pytest.mark.parametrize("direction", ["left", "right"])
def test_the_sine_with_dwell_passes_on_feedback_alone(k: float, direction: str) -> None:
    cal = _without_feedforward(load_calibration("sedan"))
    a_ref = reference_amplitude(SEDAN)
    top = max(6.5 * a_ref, 270.0)
    scenario = series_scenario(
        load_scenario("sine-with-dwell"), min(k, top / a_ref), direction, top
    )
    cfg = RunConfig(scenario, SEDAN, cal, esp=True, seed=0)
    report = metrics(cfg, run_lockstep(cfg))
    m = report["metrics"]
    assert report["verdict"] == "pass", m
    assert abs(m["yaw_rate_ratio_1s"]) <= 0.35 and abs(m["yaw_rate_ratio_1_75s"]) <= 0.20
    off = metrics(cfg := dataclasses.replace(cfg, esp=False), run_lockstep(cfg))
    if k >= 6.5:
        assert off["verdict"] == "fail"  # the ESP, not the car, made the difference


@pytest.mark.parametrize("feedforward", [False, True])
def test_ramp_and_hold_at_the_limit(feedforward: bool) -> None:
    vehicle = load_vehicle("article")
    cal = load_calibration("article")
    if not feedforward:
        cal = _without_feedforward(cal)
    scenario = load_scenario("ramp-and-hold")
    on = metrics(cfg := RunConfig(scenario, vehicle, cal, esp=True), run_lockstep(cfg))
    off = metrics(cfg := RunConfig(scenario, vehicle, cal, esp=False), run_lockstep(cfg))
    assert off["verdict"] == "pass"  # ESP off stays stable
    assert on["verdict"] == "pass", on["metrics"]
    assert on["metrics"]["max_side_slip_deg"] <= 3.0
    assert on["metrics"]["yaw_moment_pinned_s"] == 0.0
    ratio = on["metrics"]["lateral_displacement_m"] / off["metrics"]["lateral_displacement_m"]
    assert ratio >= 0.8
