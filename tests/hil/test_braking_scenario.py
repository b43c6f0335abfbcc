"""The straight-braking and mu-jump scenarios (issue 13, §6): plant-side manoeuvres the ABS
and ESC work needs, with their metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from espsim.dbc.errors import ParameterError
from espsim.dbc.units import GRAVITY, KPH_PER_MPS
from espsim.hil.loop.rig import resolve
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.hil.scenarios.scenario import available_scenarios, load_scenario
from espsim.plant.tire_analysis import static_wheel_loads, wheel_tire
from espsim.plant.vehicle import load_vehicle


def _run(scenario: str | Path, mu: float | None = None, esp: bool = True) -> dict[str, object]:
    setup = resolve(str(scenario), "sedan", mu=mu)
    cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, esp=esp, bus="inproc")
    report = metrics(cfg, run_lockstep(cfg))
    return {**report["metrics"], "verdict": report["verdict"]}


def _sliding_deceleration(mu: float, decel: float) -> float:
    """What locked tires give (their own force at κ = −1 at each axle's load under ``decel``'s
    load transfer) plus rolling resistance, over the mass, m/s²."""
    vehicle = load_vehicle("sedan").with_mu(mu)
    b = vehicle.body
    tire, (front, rear) = wheel_tire(vehicle), static_wheel_loads(vehicle)
    shift = b.mass_kg * decel * b.cg_height_m / (b.cg_to_front_axle_m + b.cg_to_rear_axle_m) / 2
    sliding = -2.0 * sum(
        tire.evaluate(-1.0, 0.0, fz, mu)[0] for fz in (front + shift, rear - shift)
    )
    rolling = vehicle.resistance.rolling_resistance_coefficient * b.mass_kg * GRAVITY
    return (sliding + rolling) / b.mass_kg


@pytest.mark.parametrize("mu", [0.9, 0.3])
def test_locked_wheels_brake_at_the_sliding_friction_not_the_peak(mu: float) -> None:
    m = _run("straight-braking", mu, esp=False)  # ESP off: no ABS
    assert m["stopped"] is True
    decel = m["mean_deceleration_mps2"]
    assert isinstance(decel, float)
    # the tires' sliding force and rolling resistance, plus drag (≈ 0.15 m/s² on average)
    assert decel == pytest.approx(_sliding_deceleration(mu, decel) + 0.1, abs=0.15)
    assert decel < 0.8 * mu * GRAVITY  # well below the peak: ABS has room (the next issue)
    v0 = m["speed_at_brake_kph"] / KPH_PER_MPS  # type: ignore[operator]
    assert m["stopping_distance_m"] == pytest.approx(v0 * v0 / (2 * decel), rel=0.05)
    for wheel in ("fl", "fr", "rl", "rr"):  # 150 bar locks every wheel (no ABS)
        assert m[f"locked_{wheel}_s"] > 0.8 * m["stopping_time_s"]  # type: ignore[operator]


def test_a_gentle_brake_locks_no_wheel(tmp_path: Path) -> None:
    text = load_scenario("straight-braking").path.read_text()
    gentle = tmp_path / "gentle.toml"
    gentle.write_text(text.replace("brake_bar = 150.0", "brake_bar = 25.0"))
    m = _run(gentle)
    assert m["stopped"] is True
    assert m["mean_deceleration_mps2"] < 0.6 * 0.9 * GRAVITY  # type: ignore[operator]
    assert [m[f"locked_{w}_s"] for w in ("fl", "fr", "rl", "rr")] == [0.0] * 4


def test_the_scenario_is_packaged() -> None:
    assert "straight-braking" in available_scenarios()
    assert load_scenario("straight-braking").maneuver == "straight-braking"


def test_a_friction_drop_under_a_turning_car_takes_its_grip() -> None:
    m = _run("mu-jump", esp=False)  # the plant alone: the ESC would catch the car
    p = load_scenario("mu-jump").params
    assert m["lat_accel_before_mps2"] < p.mu_before * GRAVITY  # type: ignore[operator]
    # after the drop the car slides at the new limit
    assert m["lat_accel_end_mps2"] == pytest.approx(p.mu_after * GRAVITY, rel=0.15)
    grown = m["max_side_slip_after_deg"] - m["side_slip_before_deg"]  # type: ignore[operator]
    assert grown > 10.0


def test_without_a_friction_change_the_turn_stays_steady(tmp_path: Path) -> None:
    text = load_scenario("mu-jump").path.read_text()
    same = tmp_path / "same.toml"
    same.write_text(text.replace("mu_after = 0.3", "mu_after = 0.9"))
    m = _run(same, esp=False)
    grown = m["max_side_slip_after_deg"] - m["side_slip_before_deg"]  # type: ignore[operator]
    assert grown < 1.0
    # coasting, the car slows: its yaw rate never rises above what it was, but for sensor noise
    noise = load_vehicle("sedan").sensors.yaw_rate.noise_std  # deg/s
    rise = m["yaw_rate_peak_after_deg_s"] - m["yaw_rate_before_deg_s"]  # type: ignore[operator]
    assert rise < 4 * noise


def test_split_mu_braking_measures_a_car_that_spins_until_it_really_stops() -> None:
    setup = resolve("split-mu-braking", "sedan")
    cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, esp=False, bus="inproc")
    result = run_lockstep(cfg)
    m = metrics(cfg, result)["metrics"]
    t, vx, vy, r = (result.truth.array(k) for k in ("t", "vx", "vy", "r"))
    x, y = result.truth.array("x"), result.truth.array("y")
    assert m["stopped"] is True
    stop = int(np.searchsorted(t, m["stopping_time_s"]))
    assert np.hypot(vx[stop:], vy[stop:]).max() < 0.1 and np.abs(r[stop:]).max() < 0.02
    assert np.hypot(vx[stop - 20], vy[stop - 20]) > 0.1  # it was moving just before
    assert vx.min() < 0.0  # it travelled backwards during the spin: no freeze at vx = 0
    path = np.hypot(np.diff(x[: stop + 1]), np.diff(y[: stop + 1])).sum()
    assert m["stopping_distance_m"] == pytest.approx(path)
    assert m["stopping_distance_m"] > x[stop] - x[0]  # the path, longer than the advance


def test_grade_and_bank_are_scenario_parameters(tmp_path: Path) -> None:
    text = load_scenario("straight-braking").path.read_text()
    hill = tmp_path / "hill.toml"
    hill.write_text(text.replace("mu = 0.9\n", "mu = 0.9\ngrade_pct = 8.0\nbank_deg = 3.0\n"))
    scenario = load_scenario(hill)
    driver = scenario.driver(load_vehicle("sedan"))
    assert driver.grade == pytest.approx(0.08)
    assert driver.bank == pytest.approx(np.tan(np.radians(3.0)))
    steep = tmp_path / "steep.toml"
    steep.write_text(text.replace("mu = 0.9\n", "mu = 0.9\ngrade_pct = 80.0\n"))
    with pytest.raises(ParameterError, match="grade_pct"):
        load_scenario(steep)
    flat, up = _run("straight-braking", esp=False), _run(hill, esp=False)
    # uphill the car stops sooner (gravity helps the brakes; without ABS, the plant alone)
    assert up["stopping_distance_m"] < flat["stopping_distance_m"]  # type: ignore[operator]


def test_braking_in_a_turn_holds_the_steering_wheel_and_judges_one_second_later() -> None:
    setup = resolve("braking-in-turn", "sedan")
    cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, esp=False, bus="inproc")
    result = run_lockstep(cfg)
    m = metrics(cfg, result)["metrics"]
    p = setup.scenario.params
    t, x, y = (result.truth.array(k) for k in ("t", "x", "y"))
    held = result.truth.array("swa")[t >= p.brake_start_s]
    assert np.ptp(held) == 0.0  # fixed from the brake on, not steering
    assert abs(held[0]) > 10.0  # and held where the circle needed it
    on_circle = (t > 2.0) & (t < p.brake_start_s)  # the driver keeps it on the 100 m circle
    distance = np.hypot(x[on_circle], y[on_circle] - p.radius_m)
    assert distance == pytest.approx(np.full_like(distance, p.radius_m), rel=0.03)
    speed = np.hypot(result.truth.array("vx"), result.truth.array("vy"))
    i0, i1 = np.searchsorted(t, [p.brake_start_s, p.brake_start_s + p.after_s])
    assert m["mean_deceleration_mps2"] == pytest.approx((speed[i0] - speed[i1]) / p.after_s, 0.02)
    assert m["speed_at_brake_kph"] == pytest.approx(speed[i0] * KPH_PER_MPS, rel=0.01)
    assert m["yaw_rate_before_deg_s"] > 0.0  # a left circle
    # the accelerator held the entry speed on the circle, then the driver lifted off
    entry = setup.scenario.initial_speed_kph
    assert m["speed_at_brake_kph"] == pytest.approx(entry, rel=0.03)
    assert m["radius_before_m"] == pytest.approx(p.radius_m, rel=0.06)
    assert m["lat_accel_before_mps2"] == pytest.approx(  # v²/R with the IMU's reading
        (entry / KPH_PER_MPS) ** 2 / p.radius_m, rel=0.08
    )


@pytest.mark.parametrize("scenario", ["straight-braking", "split-mu-braking"])
def test_driver_braking_is_no_master_cylinder_fault(scenario: str) -> None:
    """The master cylinder steps to 120 bar in 0.2 s; the wheels follow at their build rate,
    so for a moment they read less than it: shorter than the plausibility time, no C0131."""
    setup = resolve(scenario, "sedan")
    cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, bus="inproc")
    report = metrics(cfg, run_lockstep(cfg))
    codes = [d["code"] for d in report["ecu"]["dtcs"]]  # type: ignore[index]
    assert "C0131" not in codes


def test_every_run_reports_how_far_the_ecu_estimates_were_from_the_truth() -> None:
    """side_slip_error_rms_deg / _max_deg and speed_error_max_mps, from ESP_Status against
    the plant's truth; in a split-μ spin the speed estimate must hold (issue 14 §2)."""
    steady = _run("straight-braking", 0.3)
    assert 0.0 <= steady["speed_error_max_mps"] < 0.5  # type: ignore[operator]
    setup = resolve("split-mu-braking", "sedan")
    cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, bus="inproc")
    result = run_lockstep(cfg)
    m = metrics(cfg, result)["metrics"]
    t_esp, speed_kph = result.trace.signal("ESP_Status", "ESP_VehicleSpeed")
    t = result.truth.array("t")
    true = np.hypot(result.truth.array("vx"), result.truth.array("vy"))
    at = t_esp - result.trace.start
    inside = (at >= t[0]) & (at <= t[-1])  # where the truth was recorded
    errors = np.abs(speed_kph[inside] / KPH_PER_MPS - np.interp(at[inside], t, true))
    assert m["speed_error_max_mps"] == pytest.approx(errors.max())
    # the reference speed holds the spinning car too (issue 14 §2: 3 % or 0.5 m/s)
    assert m["speed_error_max_mps"] < 0.5
    assert m["side_slip_error_max_deg"] >= m["side_slip_error_rms_deg"] > 0.0


def test_ramp_and_hold_judges_the_esp_at_the_limit() -> None:
    """Article car, μ 0.35, 90° held: metrics from truth and CAN; the verdict needs |β| ≤ 3°
    and no yaw moment pinned at its largest while the yaw rate is on target."""
    reports = {}
    for esp in (True, False):
        setup = resolve("ramp-and-hold", "article")
        cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, esp=esp, bus="inproc")
        result = run_lockstep(cfg)
        reports[esp] = metrics(cfg, result)
        m = reports[esp]["metrics"]
        beta = np.degrees(np.abs(result.truth.array("beta")[result.truth.array("t") >= 1.0]))
        assert m["max_side_slip_deg"] == pytest.approx(beta.max())
        y = result.truth.array("y")
        assert m["lateral_displacement_m"] == pytest.approx(abs(y[-1] - y[0]))
        ok = m["max_side_slip_deg"] <= 3.0 and m["yaw_moment_pinned_s"] == 0.0
        assert reports[esp]["verdict"] == ("pass" if ok else "fail")
    assert reports[False]["metrics"]["largest_yaw_moment_nm"] == 0.0  # the ESP off: no moment
    assert reports[True]["metrics"]["largest_yaw_moment_nm"] > 0.0


def test_with_the_esp_a_friction_drop_under_a_turning_car_is_caught() -> None:
    """The ECU sees the car drift (its yaw rate no longer matches ay), drops its friction
    estimate and brakes: the scenario's verdict (|β| ≤ 5° after the change) passes with the ESP
    and fails without."""
    on, off = _run("mu-jump"), _run("mu-jump", esp=False)
    assert on["verdict"] == "pass" and off["verdict"] == "fail"
    assert on["max_side_slip_after_deg"] < 0.5 * off["max_side_slip_after_deg"]
