"""The four-wheel car moves in any direction and on sloped roads (issue 13 §2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from espsim.dbc.units import GRAVITY, KPH_PER_MPS
from espsim.plant.driver import DriverInput, SineWithDwell
from espsim.plant.models import FourWheel, Inputs, VehicleState
from espsim.plant.models.four_wheel import gravity_in_plane, normal_share
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle

DT = 0.001


def _drive(model: FourWheel, s: VehicleState, u: Inputs, seconds: float) -> list[VehicleState]:
    states = []
    for _ in range(round(seconds / DT)):
        s = model.step(s, u, DT)
        states.append(s)
    return states


def test_a_spinning_car_stays_finite_and_keeps_moving() -> None:
    """Article car, μ 0.35, no ESP, 180° sine with dwell from 80 km/h, 10 s."""
    vehicle = load_vehicle("article").with_mu(0.35)
    driver = DriverInput("spin", 80.0 / KPH_PER_MPS, 10.0, SineWithDwell(180.0))
    sim = PlantSimulation(vehicle, driver)
    rows: list[tuple[float, ...]] = []
    sim.on_step = lambda t, s, u: rows.append((t, s.x, s.y, s.psi, s.side_slip, *s.omega))
    sim.advance_to(10.0)
    a = np.asarray(rows)
    assert np.isfinite(a).all()
    assert np.degrees(np.abs(a[:, 3]).max()) > 90.0  # it turned past a right angle
    # sliding far beyond the tires' peak slip angle (≈ 3° on this road; measured 31°)
    assert np.degrees(np.abs(a[:, 4]).max()) > 20.0
    last = a[a[:, 0] >= 8.0]
    travelled = np.hypot(np.diff(last[:, 1]), np.diff(last[:, 2])).sum()
    assert travelled > 1.0  # not frozen: still sliding in the last 2 s


def test_split_mu_spin_goes_through_beta_90_and_comes_to_rest() -> None:
    vehicle = load_vehicle("sedan")
    model = FourWheel(vehicle)
    s = model.initial_state(80.0 / KPH_PER_MPS)
    u = Inputs(brake_bar=(60.0,) * 4, mu=(0.9, 0.2, 0.9, 0.2))
    states = _drive(model, s, u, 10.0)
    beta = np.degrees([abs(x.side_slip) for x in states])
    assert beta.max() > 100.0  # travelling backwards at some point (vx < 0)
    assert min(x.vx for x in states) < -1.0
    end = states[-1]
    assert all(math.isfinite(v) for v in (end.vx, end.vy, end.r, *end.omega))
    assert math.hypot(end.vx, end.vy) < 0.01 and abs(end.r) < 0.01  # at rest at last


def test_a_car_rolling_backwards_brakes_to_rest_with_forward_tire_force() -> None:
    vehicle = load_vehicle("sedan")
    model = FourWheel(vehicle)
    w = -5.0 / vehicle.body.wheel_radius_m
    s = VehicleState(-5.0, 0.0, 0.0, 0.0, 0.0, 0.0, (w, w, w, w))
    coast = _drive(model, s, Inputs(), 1.0)
    assert -5.0 < coast[-1].vx < -4.8  # resistance slows it, in the backward direction
    assert all(x.omega[0] < 0.0 for x in coast)  # wheels spin backwards with it
    braked = _drive(model, coast[-1], Inputs(brake_bar=(150.0,) * 4), 3.0)
    assert braked[100].ax > 0.5 * GRAVITY * vehicle.road.mu  # the tire force points forwards
    assert all(x.vx <= 1e-9 for x in braked)  # it stops; the brake never drives it forwards
    assert abs(braked[-1].vx) < 1e-3 and braked[-1].omega == (0.0, 0.0, 0.0, 0.0)


def test_gravity_components_on_a_plane_road() -> None:
    theta = math.atan(0.1)
    gx, gy = gravity_in_plane(0.1, 0.0, 0.0)
    assert gx == pytest.approx(-GRAVITY * math.sin(theta)) and gy == pytest.approx(0.0)
    gx, gy = gravity_in_plane(0.1, 0.0, math.pi / 2)  # across the slope, facing +Y
    assert gx == pytest.approx(0.0, abs=1e-12) and gy == pytest.approx(GRAVITY * math.sin(theta))
    phi = math.radians(5.0)
    gx, gy = gravity_in_plane(0.0, math.tan(phi), 0.0)  # left side higher: pulled right
    assert gx == pytest.approx(0.0) and gy == pytest.approx(-GRAVITY * math.sin(phi))
    assert normal_share(0.1, 0.0) == pytest.approx(math.cos(theta))


def test_braked_on_a_grade_the_car_holds_and_the_accelerometer_reads_gravity() -> None:
    vehicle = load_vehicle("sedan")
    model = FourWheel(vehicle)
    s = model.initial_state(0.0)
    held = _drive(model, s, Inputs(brake_bar=(80.0,) * 4, grade=0.1), 3.0)
    end = held[-1]
    theta = math.atan(0.1)
    assert math.hypot(end.vx, end.vy) < 0.01  # the brakes hold it (a slow creep at most)
    assert end.ax == pytest.approx(GRAVITY * math.sin(theta), rel=0.01)  # nose-up accelerometer
    total = sum(model.loads(end.ax, end.ay, normal_share(0.1, 0.0)))
    assert total == pytest.approx(vehicle.body.mass_kg * GRAVITY * math.cos(theta), rel=1e-9)


def _slope_acceleration(vehicle_name: str, grade: float) -> float:
    """(m·g·sin θ − rolling resistance) / (m + 4·J/R²): a free-rolling car on a grade, m/s²."""
    vehicle = load_vehicle(vehicle_name)
    b, m = vehicle.body, vehicle.body.mass_kg
    rolling = vehicle.resistance.rolling_resistance_coefficient * m * GRAVITY
    theta = math.atan(abs(grade))
    return (m * GRAVITY * math.sin(theta) - rolling) / (
        m + 4 * b.wheel_inertia_kgm2 / b.wheel_radius_m**2
    )


def test_down_a_grade_the_car_speeds_up_at_the_slope_acceleration() -> None:
    vehicle = load_vehicle("sedan").with_mu(0.9)
    model = FourWheel(vehicle)
    states = _drive(model, model.initial_state(20.0), Inputs(grade=-0.1), 2.0)
    drag = vehicle.resistance.drag_area_m2 * 0.5 * vehicle.resistance.air_density_kg_m3
    mean_v = 0.5 * (states[0].vx + states[-1].vx)
    expected = _slope_acceleration("sedan", -0.1) - drag * mean_v**2 / vehicle.body.mass_kg
    assert (states[-1].vx - states[0].vx) / 2.0 == pytest.approx(expected, rel=0.02)


def test_unbraked_on_a_grade_the_car_rolls_back_down() -> None:
    vehicle = load_vehicle("sedan")
    model = FourWheel(vehicle)
    states = _drive(model, model.initial_state(0.0), Inputs(grade=0.1), 4.0)
    assert states[-1].vx < -1.0 and all(w < 0.0 for w in states[-1].omega)  # backwards
    a = -(states[-1].vx - states[1999].vx) / 2.0  # between 2 s and 4 s (1.6 to 3.2 m/s)
    # below a few m/s the wheels' linearly implicit spin step lags the body by (1 + dt·k)
    # (k = R²·Cκ/(J·|v|)), an apparent extra wheel inertia: 6.6 % here, < 1 % at 20 m/s
    assert 0.9 * _slope_acceleration("sedan", 0.1) < a <= _slope_acceleration("sedan", 0.1)


def test_on_a_banked_road_the_accelerometer_sees_the_bank() -> None:
    vehicle = load_vehicle("sedan")
    model = FourWheel(vehicle)
    phi = math.radians(5.0)
    s = model.initial_state(0.0)
    held = _drive(model, s, Inputs(brake_bar=(80.0,) * 4, bank=math.tan(phi)), 3.0)
    assert held[-1].ay == pytest.approx(GRAVITY * math.sin(phi), rel=0.01)
    assert abs(held[-1].vy) < 0.01
