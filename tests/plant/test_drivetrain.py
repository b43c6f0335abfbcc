"""The drivetrain (issue 13 §4, issue 14 §5): engine limits and lag, engine inertia and the
torque converter, driven axles, lift-off drag, and the strictly checked ``[drivetrain]`` section."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import pytest

from espsim.dbc.errors import ParameterError
from espsim.plant.driver import DriverInput
from espsim.plant.drivetrain import RAD_S_PER_RPM, Drivetrain
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import VEHICLE_DIR, load_vehicle

DT = 0.001


def _engine(layout: str, share: float | None = None) -> Drivetrain:
    params = load_vehicle("sedan").drivetrain
    return Drivetrain(dataclasses.replace(params, layout=layout, awd_front_share=share))


@pytest.mark.parametrize(
    ("layout", "share", "front", "rear"),
    [("FWD", None, 1.0, 0.0), ("RWD", None, 0.0, 1.0), ("AWD", 0.4, 0.4, 0.6)],
)
def test_the_torque_reaches_the_driven_wheels(
    layout: str, share: float | None, front: float, rear: float
) -> None:
    engine = _engine(layout, share)
    spin = (20.0, 20.0, 20.0, 20.0)
    engine.select_gear(spin)
    line = engine.step(100.0, 0.0, spin, DT)
    for _ in range(1000):  # 1 s of full throttle: the lag has settled
        line = engine.step(100.0, 0.0, spin, DT)
    p = engine.params
    ratio = engine.ratios[engine.gear - 1]
    assert engine.torque_nm > 100.0
    assert line.torque_nm == pytest.approx(engine.turbine_nm * ratio * p.efficiency)
    assert line.shares[0] == line.shares[1] == pytest.approx(0.5 * front)  # open differential
    assert line.shares[2] == line.shares[3] == pytest.approx(0.5 * rear)
    assert line.inertia_kgm2 == pytest.approx(p.driveline_inertia_kgm2 * ratio**2)
    assert line.damping_nm_s_per_rad >= 0.0


def test_the_turbine_turns_with_the_driven_wheels() -> None:
    fwd, rwd = _engine("FWD"), _engine("RWD")
    ratio = fwd.params.gear_ratios[0] * fwd.params.final_drive_ratio  # in first gear
    assert fwd.turbine_speed((30.0, 40.0, 0.0, 0.0)) == pytest.approx(35.0 * ratio)
    assert rwd.turbine_speed((30.0, 40.0, 0.0, 0.0)) == 0.0
    awd = _engine("AWD", 0.4)
    assert awd.turbine_speed((10.0, 10.0, 20.0, 20.0)) == pytest.approx((4.0 + 12.0) * ratio)


def _stall_speed(engine: Drivetrain) -> float:
    """The engine speed (rad/s) where full load meets the converter's stall load (bisection)."""
    low, high = engine.idle, engine.limit
    for _ in range(60):
        mid = 0.5 * (low + high)
        if engine.full_load_nm(mid) > engine.capacity * mid * mid:
            low = mid
        else:
            high = mid
    return 0.5 * (low + high)


def test_against_held_wheels_the_engine_spins_up_at_its_inertia_to_the_stall_speed() -> None:
    held = (0.0, 0.0, 0.0, 0.0)
    gains = []
    for scale in (1.0, 2.0):
        params = load_vehicle("sedan").drivetrain
        inertia = scale * params.engine_inertia_kgm2
        engine = Drivetrain(dataclasses.replace(params, engine_inertia_kgm2=inertia))
        engine.torque_nm = params.max_torque_nm  # the lag already settled: full torque now
        for _ in range(20):  # 20 ms: ṅ = (T − C₀n²)/J_e, n barely above idle
            engine.step(100.0, 0.0, held, DT)
        gains.append(engine.speed - engine.idle)
        torque = engine.full_load_nm(engine.idle)
        expected = 0.020 * (torque - engine.capacity * engine.idle**2) / inertia
        assert gains[-1] == pytest.approx(expected, rel=0.1)
    assert gains[0] / gains[1] == pytest.approx(2.0, rel=0.05)  # twice the inertia: half the rate
    engine = _engine("FWD")
    for _ in range(3000):
        line = engine.step(100.0, 0.0, held, DT)
    stall = _stall_speed(engine)
    assert engine.speed == pytest.approx(stall, rel=0.01)
    p = engine.params
    pump = engine.capacity * stall * stall
    assert engine.turbine_nm == pytest.approx(p.converter_stall_torque_ratio * pump, rel=0.02)
    assert line.torque_nm == pytest.approx(engine.turbine_nm * engine.ratio * p.efficiency)
    assert 1500.0 < stall / RAD_S_PER_RPM < 3500.0  # a passenger car's stall speed


def test_full_throttle_against_the_brakes_stalls_the_converter_and_the_car_stays() -> None:
    vehicle = load_vehicle("sedan").with_mu(0.9)
    driver = DriverInput("stall", 0.0, 3.0, brake_bar=lambda t: 150.0, throttle_pct=lambda t: 100.0)
    sim = PlantSimulation(vehicle, driver)
    sim.advance_to(3.0)
    assert abs(sim.state.vx) < 0.01 and sim.state.omega[:2] == (0.0, 0.0)  # held
    assert sim.engine.speed == pytest.approx(_stall_speed(sim.engine), rel=0.01)
    assert sim.inputs.drive_nm[0] > 1000.0  # the converter's stall torque on the held wheels


def test_full_load_torque_has_its_limits() -> None:
    engine = _engine("FWD")
    p = engine.params
    speeds = [rpm * RAD_S_PER_RPM for rpm in range(0, 8000, 50)]
    torques = [engine.full_load_nm(w) for w in speeds]
    assert max(torques) == pytest.approx(p.max_torque_nm)
    for w, torque in zip(speeds, torques, strict=True):
        assert torque * w <= p.max_power_kw * 1000.0 + 1e-6  # the power limit
    assert engine.full_load_nm(p.max_rpm * RAD_S_PER_RPM) == 0.0  # the rev limiter
    assert engine.full_load_nm(p.idle_rpm * RAD_S_PER_RPM) == pytest.approx(0.5 * p.max_torque_nm)


def test_engine_torque_lags_the_pedal() -> None:
    engine = _engine("FWD")
    spin = (30.0, 30.0, 30.0, 30.0)
    engine.select_gear(spin)
    engine.step(100.0, 0.0, spin, DT)
    target = engine.driver_nm
    steps = round(engine.params.torque_lag_s / DT)
    for _ in range(steps - 1):
        engine.step(100.0, 0.0, spin, DT)
    assert engine.torque_nm == pytest.approx((1.0 - 1.0 / 2.718281828) * target, rel=0.01)


def test_a_reduction_request_lowers_the_torque_but_never_the_drag() -> None:
    engine = _engine("FWD")
    spin = (30.0, 30.0, 30.0, 30.0)
    engine.select_gear(spin)
    for _ in range(1000):
        engine.step(100.0, 40.0, spin, DT)
    assert engine.torque_nm == pytest.approx(0.6 * engine.driver_nm, rel=1e-3)
    for _ in range(1000):
        engine.step(0.0, 40.0, spin, DT)
    assert engine.driver_nm < 0.0
    assert engine.torque_nm == pytest.approx(engine.driver_nm, rel=1e-3)


def _coast(throttle: float | None) -> PlantSimulation:
    driver = DriverInput(
        "coast", 8.0, 2.0, throttle_pct=None if throttle is None else (lambda t: throttle)
    )
    sim = PlantSimulation(load_vehicle("sedan"), driver)
    sim.advance_to(2.0)
    return sim


def test_engine_drag_on_lift_off_decelerates() -> None:
    free, engaged = _coast(None), _coast(0.0)
    assert free.inputs.drive_nm == (0.0, 0.0, 0.0, 0.0)  # disengaged: the car coasts freely
    drive = engaged.inputs.drive_nm
    assert drive[0] < 0.0 and drive[1] < 0.0 and drive[2:] == (0.0, 0.0)  # FWD drag
    assert engaged.engine.torque_nm < 0.0
    # the extra deceleration is the drag at the wheels over the car's mass (±30 %: the speed,
    # so the drag, falls during the 2 s, and the spinning wheels take some of it)
    vehicle = load_vehicle("sedan")
    p, body = vehicle.drivetrain, vehicle.body
    assert engaged.engine.gear == 2  # at 8 m/s the gearbox started in second
    gear = p.gear_ratios[1]
    rpm = 8.0 / body.wheel_radius_m * gear * p.final_drive_ratio / RAD_S_PER_RPM
    drag_nm = p.drag_torque_at_max_rpm_nm * (rpm - p.idle_rpm) / (p.max_rpm - p.idle_rpm)
    wheel_n = drag_nm * gear * p.final_drive_ratio * p.efficiency / body.wheel_radius_m
    expected = wheel_n / body.mass_kg
    extra = (free.state.vx - engaged.state.vx) / 2.0
    assert extra == pytest.approx(expected, rel=0.3)


def test_full_throttle_accelerates_from_standstill() -> None:
    driver = DriverInput("launch", 0.0, 2.0, throttle_pct=lambda t: 100.0)
    sim = PlantSimulation(load_vehicle("article").with_mu(0.9), driver)
    sim.advance_to(2.0)
    assert sim.state.vx > 3.0
    assert sim.inputs.drive_nm[2] > 0.0 and sim.inputs.drive_nm[0] == 0.0  # RWD


def test_the_gearbox_shifts_up_under_full_throttle_and_down_when_slowing() -> None:
    vehicle = load_vehicle("sedan").with_mu(0.9)
    p = vehicle.drivetrain
    sim = PlantSimulation(vehicle, DriverInput("pull", 0.0, 12.0, throttle_pct=lambda t: 100.0))
    gears, rpms = [], []
    sim.on_step = lambda t, s, u: (gears.append(sim.engine.gear), rpms.append(sim.engine.speed))
    sim.advance_to(12.0)
    assert gears[0] == 1 and max(gears) >= 3  # started in first, went up through the box
    assert all(b - a in (-1, 0, 1) for a, b in itertools.pairwise(gears))  # one at a time
    shifts = [i for i, (a, b) in enumerate(itertools.pairwise(gears)) if a != b]
    assert all(b - a >= 1000 for a, b in itertools.pairwise(shifts))  # ≥ 1 s apart (1 ms steps)
    assert max(rpms) / RAD_S_PER_RPM < p.upshift_rpm + 100.0  # it shifts before the limiter
    assert sim.state.vx > 80.0 / 3.6  # one fixed gear would stop at 58 km/h
    braked = PlantSimulation(
        vehicle,
        DriverInput("slow", 30.0, 6.0, brake_bar=lambda t: 30.0, throttle_pct=lambda t: 0.0),
    )
    start = braked.engine.gear
    braked.advance_to(6.0)
    assert start >= 4 and braked.engine.gear < start  # it shifted down as the car slowed


def test_the_engaged_gear_at_the_start_suits_the_speed() -> None:
    vehicle = load_vehicle("sedan")
    p = vehicle.drivetrain
    for speed in (0.0, 5.0, 15.0, 30.0, 45.0):
        engine = Drivetrain(p)
        w = speed / vehicle.body.wheel_radius_m
        engine.select_gear((w, w, w, w))
        rpm = engine.turbine_speed((w, w, w, w)) / RAD_S_PER_RPM
        assert engine.speed == pytest.approx(max(engine.idle, rpm * RAD_S_PER_RPM))
        assert speed == 0.0 or rpm > p.downshift_rpm or engine.gear == 1
        if engine.gear < len(p.gear_ratios):  # the next gear up would lug the engine
            assert w * engine.ratios[engine.gear] / RAD_S_PER_RPM <= p.downshift_rpm


def _variant(tmp_path: Path, old: str, new: str, vehicle: str = "sedan") -> Path:
    text = (VEHICLE_DIR / f"{vehicle}.toml").read_text()
    assert old in text
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "key", "fragment", "vehicle"),
    [
        ('layout = "FWD"', 'layout = "4WD"', "drivetrain.layout", "'4WD' is not one of", "sedan"),
        (
            "efficiency = 0.92",
            "efficiency = 1.5",
            "drivetrain.efficiency",
            "1.5 must be in (0, 1)",
            "sedan",
        ),
        (
            "max_torque_nm = 250.0",
            "max_torque_nm = -250.0",
            "drivetrain.max_torque_nm",
            "-250.0 must be > 0",
            "sedan",
        ),
        (
            "gear_ratios = [3.46, 1.95, 1.28, 0.97, 0.78, 0.65]",
            "gear_ratios = [3.46, 1.95, 2.28, 0.97, 0.78, 0.65]",
            "drivetrain.gear_ratios",
            "must fall from first gear to top gear",
            "sedan",
        ),
        (
            "gear_ratios = [3.46, 1.95, 1.28, 0.97, 0.78, 0.65]",
            'gear_ratios = [3.46, "x"]',
            "drivetrain.gear_ratios[1]",
            "'x' is not a number",
            "sedan",
        ),
        (
            "downshift_rpm = 1500.0",
            "downshift_rpm = 3500.0",
            "drivetrain.downshift_rpm",
            "or the gearbox hunts",
            "sedan",
        ),
        (
            "upshift_rpm = 6000.0",
            "upshift_rpm = 6000.0\ngears = 6",
            "drivetrain.gears",
            "unknown key (value 6)",
            "sedan",
        ),
        (
            'layout = "FWD"',
            'layout = "FWD"\nawd_front_share = 0.5',
            "drivetrain.awd_front_share",
            "0.5: only for layout AWD",
            "sedan",
        ),
        (
            "awd_front_share = 0.4",
            "",
            "drivetrain.awd_front_share",
            "missing key (AWD needs it)",
            "assignment",
        ),
        (
            "max_torque_from_rpm = 1500.0",
            "max_torque_from_rpm = 7000.0",
            "drivetrain.max_torque_from_rpm",
            "7000.0 must be between idle_rpm",
            "sedan",
        ),
        ("torque_lag_s = 0.1", "", "drivetrain.torque_lag_s", "missing key", "sedan"),
        (
            "engine_inertia_kgm2 = 0.2",
            "",
            "drivetrain.engine_inertia_kgm2",
            "missing key",
            "sedan",
        ),
        (
            "converter_coupling_speed_ratio = 0.85",
            "converter_coupling_speed_ratio = 1.2",
            "drivetrain.converter_coupling_speed_ratio",
            "1.2 must be in (0, 1)",
            "sedan",
        ),
        (
            "converter_stall_torque_ratio = 2.0",
            "converter_stall_torque_ratio = 0.5",
            "drivetrain.converter_stall_torque_ratio",
            "0.5",
            "sedan",
        ),
    ],
)
def test_a_bad_drivetrain_key_names_file_key_and_value(
    tmp_path: Path, old: str, new: str, key: str, fragment: str, vehicle: str
) -> None:
    path = _variant(tmp_path, old, new, vehicle)
    with pytest.raises(ParameterError) as info:
        load_vehicle(path)
    assert info.value.file == str(path)
    assert info.value.key == key
    assert fragment in info.value.problem


def test_every_packaged_vehicle_names_its_driven_axles() -> None:
    layouts = {name: load_vehicle(name).drivetrain.layout for name in ("sedan", "article")}
    assert layouts == {"sedan": "FWD", "article": "RWD"}
    assert load_vehicle("assignment").drivetrain.awd_front_share == 0.4
