"""Scenario files, their evaluations, and a lockstep run of every packaged scenario."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from espsim.dbc.errors import ParameterError
from espsim.ecu.calibration import load_calibration
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.hil.scenarios.evaluation import fmvss126, reference_amplitude, step_response
from espsim.hil.scenarios.scenario import SCENARIO_DIR, available_scenarios, load_scenario
from espsim.plant.driver import SineWithDwell
from espsim.plant.vehicle import load_vehicle

SEDAN = load_vehicle("sedan")
SEDAN_CAL = load_calibration("sedan")


@pytest.mark.parametrize("name", available_scenarios())
def test_every_scenario_runs_in_lockstep(name: str) -> None:
    # the soak's first 40 s: no fault before its first cycle ends (tests/hil/test_soak.py)
    duration = 40.0 if name == "soak" else None
    cfg = RunConfig(load_scenario(name), SEDAN, SEDAN_CAL, seed=3, duration_s=duration)
    result = run_lockstep(cfg)
    report = metrics(cfg, result)
    assert report["metrics"], name
    assert report["frames"]["IMU_YawRateAccel"]["received"] >= 100 * cfg.duration - 1
    assert all(f["lost"] == 0 and f["missing"] == 0 for f in report["frames"].values())
    assert report["ecu"]["fault"] is None
    assert report["ecu"]["dtcs"] == []
    assert report["simulated_time_s"] == pytest.approx(cfg.duration)


def test_fmvss126_esp_off_fails_and_esp_on_passes() -> None:
    scenario = load_scenario("sine-with-dwell")
    off = metrics(cfg := RunConfig(scenario, SEDAN, SEDAN_CAL, esp=False), run_lockstep(cfg))
    on = metrics(cfg := RunConfig(scenario, SEDAN, SEDAN_CAL, esp=True), run_lockstep(cfg))
    assert off["verdict"] == "fail"
    assert off["metrics"]["yaw_rate_ratio_1s"] > 0.35
    assert on["verdict"] == "pass"
    assert on["metrics"]["yaw_rate_ratio_1s"] <= 0.35
    assert on["metrics"]["yaw_rate_ratio_1_75s"] <= 0.20
    assert on["metrics"]["lateral_displacement_m"] >= 1.83
    a = on["metrics"]["reference_amplitude_deg"]
    assert on["metrics"]["amplitude_deg"] == pytest.approx(6.5 * a)


def test_sis_finds_a_like_the_reference_amplitude() -> None:
    cfg = RunConfig(load_scenario("slowly-increasing-steer"), SEDAN, SEDAN_CAL, esp=False)
    found = metrics(cfg, run_lockstep(cfg))["metrics"]["reference_amplitude_deg"]
    swd = load_scenario("sine-with-dwell")
    _, a_ref = swd.amplitude_deg(SEDAN)
    assert found == pytest.approx(a_ref, rel=0.03)  # from CAN signals vs the plant's truth


def _synthetic_swd(recovers: bool) -> dict[str, object]:
    t = np.arange(0, 6, 0.01)
    swa = np.array([SineWithDwell(100.0)(x) for x in t])  # 0.7 Hz, 0.5 s dwell, from t = 1 s
    yaw = np.interp(t, [0, 1.3, 1.7, 2.3, 3.0, 6], [0, 20, 0, -30, -30, -30])
    if recovers:
        yaw = np.where(t > 3.0, -30 * np.exp(-(t - 3.0) * 4), yaw)
    ay = np.where((t > 1) & (t < 2.07), 6.0, 0.0)
    return fmvss126(t, swa, yaw, t, ay, 100.0, 20.0)


def test_fmvss126_evaluation_on_synthetic_signals() -> None:
    good, bad = _synthetic_swd(True), _synthetic_swd(False)
    assert good["bos_s"] == pytest.approx(1.01, abs=0.02)
    assert good["cos_s"] == pytest.approx(1 + 1 / 0.7 + 0.5, abs=0.02)
    assert good["peak_yaw_rate_deg_s"] == pytest.approx(30.0)
    assert good["verdict"] == "pass"
    assert bad["yaw_rate_ratio_1s"] == pytest.approx(1.0)
    assert bad["verdict"] == "fail"
    assert good["lateral_displacement_m"] == pytest.approx(0.5 * 6.0 * 1.07**2, rel=0.02)
    assert good["displacement_required"] is True  # 100° ≥ 5 × 20°


def test_reference_amplitude_and_step_response_on_synthetic_signals() -> None:
    t = np.arange(0, 10, 0.01)
    swa = 13.5 * t
    ay = swa / 20.0 * 0.3 * 9.81  # linear: A = 20°
    assert reference_amplitude(t, swa, t, ay)["reference_amplitude_deg"] == pytest.approx(20.0)
    step = np.where(t > 1, 40.0, 0.0)
    yaw = np.where(t > 1, 20 * (1 - np.exp(-(t - 1) / 0.2)), 0.0)
    m = step_response(t, step, yaw, t, yaw * 0.3)
    assert m["yaw_rate_steady"] == pytest.approx(20.0, rel=1e-3)
    assert m["yaw_rate_response_time_s"] == pytest.approx(0.2 * math.log(10), abs=0.02)
    assert m["yaw_rate_overshoot_pct"] == pytest.approx(0.0, abs=0.5)


def test_scenario_file_errors(tmp_path: Path) -> None:
    text = (SCENARIO_DIR / "sine-with-dwell.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('direction = "left"', 'direction = "up"'))
    with pytest.raises(ParameterError, match=r"bad\.toml: sine-with-dwell\.direction: 'up'"):
        load_scenario(bad)
    bad.write_text(text.replace("amplitude_a = 6.5", "amplitude_deg = 90.0\namplitude_a = 6.5"))
    with pytest.raises(ParameterError, match="exactly one of amplitude_deg and amplitude_a"):
        load_scenario(bad)
    bad.write_text(text.replace('maneuver = "sine-with-dwell"', 'maneuver = "moose"'))
    with pytest.raises(ParameterError, match=r"maneuver: 'moose' is not one of"):
        load_scenario(bad)
    bad.write_text(text.replace("initial_speed_kph = 80.0", "initial_speed_kph = -1.0"))
    with pytest.raises(ParameterError, match=r"initial_speed_kph: -1\.0 must be in"):
        load_scenario(bad)
    with pytest.raises(ParameterError, match="no such scenario"):
        load_scenario("nope")


def _icy_step_steer(tmp_path: Path) -> Path:
    """The packaged step steer as a user's file with its own road friction, 0.3."""
    path = tmp_path / "icy.toml"
    path.write_text(
        (SCENARIO_DIR / "step-steer.toml")
        .read_text()
        .replace('maneuver = "step-steer"', 'maneuver = "step-steer"\nmu = 0.3')
    )
    return path


def test_a_user_scenario_file_with_a_road_friction(tmp_path: Path) -> None:
    scenario = load_scenario(_icy_step_steer(tmp_path))
    assert scenario.mu == 0.3
    driver = scenario.driver(SEDAN)
    assert driver.mu(2.0) == (0.3, 0.3, 0.3, 0.3)


def test_series_amplitudes_follow_fmvss126() -> None:
    from espsim.hil.scenarios.series import amplitudes

    small = amplitudes(20.0)  # 6.5 A = 130° < 270°: on to 270°
    assert small[0] == (1.5, 30.0)
    assert small[-1][1] == pytest.approx(270.0)
    assert all(b[0] - a[0] == pytest.approx(0.5) for a, b in itertools.pairwise(small[:-1]))
    big = amplitudes(50.0)  # 6.5 A = 325° > 270°: up to 6.5 A
    assert big[-1] == (6.5, 325.0)
    assert amplitudes(20.0, max_a=3.0)[-1] == (3.0, 60.0)


@pytest.mark.parametrize("seconds", [0.5, 1.3, 2.2])
def test_a_cut_short_sine_with_dwell_is_invalid_not_a_crash(seconds: float) -> None:
    cfg = RunConfig(load_scenario("sine-with-dwell"), SEDAN, SEDAN_CAL, duration_s=seconds)
    report = metrics(cfg, run_lockstep(cfg))
    assert report["verdict"] == "invalid"
    assert report["metrics"]["reason"]


def test_other_cut_short_scenarios_say_why() -> None:
    lane_change = RunConfig(load_scenario("double-lane-change"), SEDAN, SEDAN_CAL, duration_s=0.5)
    report = metrics(lane_change, run_lockstep(lane_change))
    assert report["verdict"] == "invalid"
    assert "did not pass the last lane" in report["metrics"]["reason"]
    step = RunConfig(load_scenario("step-steer"), SEDAN, SEDAN_CAL, duration_s=0.5)
    own = {  # the step steer's own metrics (the estimate errors come with every run)
        k: v for k, v in metrics(step, run_lockstep(step))["metrics"].items() if "_error_" not in k
    }
    assert own == {"reason": "no steering step"}


def test_series_runs_know_a_so_the_displacement_is_required_from_5_a() -> None:
    from espsim.hil.scenarios.series import series_scenario

    base = load_scenario("sine-with-dwell")
    a_ref = base.amplitude_deg(SEDAN)[1]
    assert a_ref is not None
    for k, required in ((4.5, False), (5.0, True)):
        scenario = series_scenario(base, k, "right", 300.0)
        amplitude, a = scenario.amplitude_deg(SEDAN)
        assert a == a_ref and amplitude == pytest.approx(k * a_ref)
        t = np.arange(0, 6, 0.01)
        swa = np.array([scenario.driver(SEDAN).steering_wheel_deg(x) for x in t])
        assert swa.min() == pytest.approx(-k * a_ref, rel=1e-3)  # right first
        result = fmvss126(t, swa, np.zeros_like(t), t, np.zeros_like(t), amplitude, a)
        assert result["displacement_required"] is required


def test_the_users_friction_beats_the_scenarios(tmp_path: Path) -> None:
    from espsim.hil.scenarios.scenario import on_road

    icy = load_scenario(_icy_step_steer(tmp_path))
    scenario, vehicle = on_road(icy, SEDAN, 0.6)  # --mu 0.6
    assert vehicle.road.mu == 0.6 and scenario.driver(vehicle).mu(2.0) == (0.6,) * 4
    scenario, vehicle = on_road(icy, SEDAN)  # the scenario's own
    assert vehicle.road.mu == 0.3 and scenario.driver(vehicle).mu(2.0) == (0.3,) * 4
    scenario, vehicle = on_road(load_scenario("step-steer"), SEDAN)  # the vehicle's
    assert vehicle.road.mu == SEDAN.road.mu and scenario.driver(vehicle).mu(2.0) is None
