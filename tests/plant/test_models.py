"""Vehicle models: signs, integrator accuracy, consistency, braking, friction circle."""

from __future__ import annotations

import dataclasses
import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from espsim.plant.analysis import state_matrix
from espsim.plant.driver import DriverInput, SineWithDwell
from espsim.plant.models import MODELS, FourWheel, Inputs, VehicleState, make_model
from espsim.plant.models.tires import friction_circle, pacejka_lateral
from espsim.plant.simulation import PlantSimulation
from espsim.plant.tire_analysis import figures as tire_figures
from espsim.plant.tire_analysis import static_wheel_loads, wheel_tire
from espsim.plant.vehicle import Vehicle, load_vehicle

DT = 0.001


def _run(
    model_name: str, vehicle: Vehicle, speed: float, u: Inputs, seconds: float, dt: float = DT
) -> list[VehicleState]:
    model = make_model(model_name, vehicle)
    states = [model.initial_state(speed)]
    for _ in range(round(seconds / dt)):
        states.append(model.step(states[-1], u, dt))
    return states


@pytest.mark.parametrize("name", list(MODELS))
def test_left_turn_signs(name: str) -> None:
    states = _run(name, load_vehicle("assignment"), 20.0, Inputs(steer_rad=0.02), 3.0)
    end = states[-1]
    assert end.r > 0
    assert end.ay > 0
    assert end.y > states[len(states) // 2].y > 0
    assert end.psi > 0


@pytest.mark.parametrize("name", list(MODELS))
def test_pose_follows_the_heading(name: str) -> None:
    model = make_model(name, load_vehicle("assignment"))
    s = model.initial_state(10.0)._replace(psi=math.pi / 2)
    for _ in range(100):
        s = model.step(s, Inputs(), DT)
    assert s.y == pytest.approx(1.0, rel=1e-3)  # heading +90°: all motion along +Y
    assert abs(s.x) < 1e-9
    # moving sideways to the left while heading along X: Y grows (Ẏ = vx sinψ + vy cosψ)
    s = model.initial_state(10.0)._replace(vy=1.0)
    s2 = model.step(s, Inputs(), DT)
    assert s2.y > 0


def test_linear_rk4_matches_the_exact_solution() -> None:
    vehicle = load_vehicle("assignment")
    vx, delta, t_end = 65 / 3.6, 0.04, 2.0
    states = _run("linear", vehicle, vx, Inputs(steer_rad=delta), t_end, dt=0.01)
    a = state_matrix(vehicle, vx)
    b = np.array([70500 / 1780, 1.32 * 70500 / 4400]) * delta
    # x(t) = A⁻¹ (e^{At} − I) b for x(0) = 0 and a constant input
    exact = np.linalg.solve(a, (expm(a * t_end) - np.eye(2)) @ b)
    assert states[-1].vy == pytest.approx(exact[0], abs=1e-7)
    assert states[-1].r == pytest.approx(exact[1], abs=1e-7)


def test_bilinear_saturates_both_signs_symmetrically() -> None:
    vehicle = load_vehicle("assignment")
    left = _run("bilinear", vehicle, 135 / 3.6, Inputs(steer_rad=0.04), 5.0, dt=0.01)[-1]
    right = _run("bilinear", vehicle, 135 / 3.6, Inputs(steer_rad=-0.04), 5.0, dt=0.01)[-1]
    linear = _run("linear", vehicle, 135 / 3.6, Inputs(steer_rad=0.04), 5.0, dt=0.01)[-1]
    assert right.r == pytest.approx(-left.r, rel=1e-9)
    assert right.vy == pytest.approx(-left.vy, rel=1e-9)
    assert left.r < 0.9 * linear.r  # saturation limits the response
    assert left.ay < 0.9 * linear.ay


def test_four_wheel_steady_state_matches_linear_for_small_inputs() -> None:
    """The assignment car's file keeps seed 000's Cf, Cr for the bicycle models; its four-wheel
    model runs on the tire file, so the linear bicycle to agree with is the one with that tire's
    cornering stiffness at the static loads."""
    vehicle = load_vehicle("assignment").with_mu(1.0)
    tire, (front, rear) = wheel_tire(vehicle), static_wheel_loads(vehicle)
    mu = vehicle.road.mu
    same_tire = dataclasses.replace(
        vehicle,
        tires=dataclasses.replace(
            vehicle.tires,
            front_axle_cornering_stiffness_n_per_rad=2.0
            * front
            * tire_figures(tire, front, mu)["cornering_stiffness_per_load_per_rad"],
            rear_axle_cornering_stiffness_n_per_rad=2.0
            * rear
            * tire_figures(tire, rear, mu)["cornering_stiffness_per_load_per_rad"],
        ),
    )
    u = Inputs(steer_rad=0.01)
    linear = _run("linear", same_tire, 20.0, u, 6.0)[-1]
    four = _run("four-wheel", vehicle, 20.0, u, 6.0)[-1]
    assert four.r == pytest.approx(linear.r, rel=0.02)
    assert four.vx == pytest.approx(20.0, rel=0.02)  # coasting: slow induced-drag loss


def test_braking_while_coasting_only_decelerates() -> None:
    vehicle = load_vehicle("sedan")
    model = FourWheel(vehicle)
    s = model.initial_state(25.0)
    speeds = [s.vx]
    for bar, steps in ((30.0, 2000), (200.0, 4000)):  # moderate, then enough to lock all
        u = Inputs(brake_bar=(bar, bar, bar, bar))
        for _ in range(steps):
            s = model.step(s, u, DT)
            assert all(math.isfinite(v) for v in (s.vx, s.vy, s.r, *s.omega))
            speeds.append(s.vx)
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(speeds))
    # at rest, wheels held (the tire file's horizontal shift S_Hx leaves a 0.17 mm/s creep)
    assert abs(s.vx) < 1e-3 and s.omega == (0.0, 0.0, 0.0, 0.0)
    assert speeds[1000] < 25.0 - 2.0


@pytest.mark.parametrize("mu", [0.5, 0.9])
def test_locked_wheels_slide_at_the_sliding_friction_not_the_peak(mu: float) -> None:
    vehicle = load_vehicle("assignment").with_mu(mu)
    model = FourWheel(vehicle)
    s = model.initial_state(20.0)
    u = Inputs(brake_bar=(200.0,) * 4)
    for _ in range(300):
        s = model.step(s, u, DT)
    assert s.omega == (0.0, 0.0, 0.0, 0.0)
    # the tire's own force at κ = −1 at each wheel's load (from the tire, not the model)
    tire, loads = wheel_tire(vehicle), model.forces(s, u).fz
    sliding = sum(-tire.evaluate(-1.0, 0.0, fz, mu)[0] for fz in loads)
    resistance = vehicle.resistance.rolling_resistance_coefficient * 9.81 * vehicle.body.mass_kg
    assert -s.ax * vehicle.body.mass_kg == pytest.approx(sliding + resistance, rel=0.02)
    assert -s.ax < 0.85 * mu * 9.81  # well below the peak


def test_split_mu_braking_yaws_towards_the_high_friction_side() -> None:
    vehicle = load_vehicle("sedan")
    u = Inputs(brake_bar=(60.0,) * 4, mu=(0.9, 0.2, 0.9, 0.2))
    s = _run("four-wheel", vehicle, 25.0, u, 1.0)[-1]
    assert s.r > 0.05  # left wheels brake harder: the car turns left


def test_every_tire_stays_inside_its_friction_ellipse() -> None:
    """The magic-formula tires: (Fx/Dx')² + (Fy/Dy')² with each wheel's pure-slip peaks D'
    (peak plus vertical shift, at its load and road) stays at 1, up to the smoothstep fade of the
    limit near pure slip (measured 1.0006 on the article, 1.013 on the assignment car)."""
    vehicle = load_vehicle("article")
    driver = DriverInput(
        "swd+brake",
        25.0,
        4.0,
        SineWithDwell(250.0),
        brake_bar=lambda t: 80.0 if 1.5 < t < 2.5 else 0.0,
    )
    sim = PlantSimulation(vehicle, driver)
    model = sim.model
    assert isinstance(model, FourWheel)
    worst = 0.0
    count = 0
    before = sim.state
    tire = vehicle.tire_model
    assert tire is not None
    p, q, fz0 = tire.longitudinal, tire.lateral, tire.fz_nominal_n * tire.scaling.lfzo
    ref = vehicle.body.mass_kg * 9.81 / 4.0  # where the road's μ is the peak
    mu_x = p.pdx1 + p.pdx2 * (ref - fz0) / fz0
    mu_y = q.pdy1 + q.pdy2 * (ref - fz0) / fz0
    while sim.t < driver.duration_s:
        sim.step()
        f = model.forces(before, sim.inputs)
        for fz, fx, fy, mu in zip(f.fz, f.fx, f.fy, f.mu, strict=True):
            dfz = (fz - fz0) / fz0
            dx = fz * mu / mu_x * (p.pdx1 + p.pdx2 * dfz + abs(p.pvx1 + p.pvx2 * dfz))
            dy = fz * mu / mu_y * (q.pdy1 + q.pdy2 * dfz + abs(q.pvy1 + q.pvy2 * dfz))
            if fz > 0.0:
                worst = max(worst, (fx / dx) ** 2 + (fy / dy) ** 2)
            count += 1
        before = sim.state
    assert count == 4 * 4000
    assert 0.9 < worst <= 1.02  # at the limit, never beyond it


def test_deterministic() -> None:
    vehicle = load_vehicle("article")
    driver = DriverInput("swd", 22.0, 3.0, SineWithDwell(200.0))
    runs = []
    for _ in range(2):
        sim = PlantSimulation(vehicle, driver)
        sim.advance_to(3.0)
        runs.append(sim.state)
    assert runs[0] == runs[1]


def test_article_spins_out_without_esp() -> None:
    vehicle = load_vehicle("article")
    driver = DriverInput("large swd", 22.0, 5.0, SineWithDwell(180.0))
    sim = PlantSimulation(vehicle, driver)
    beta = []
    sim.on_step = lambda t, s, u: beta.append(abs(s.side_slip))
    sim.advance_to(driver.duration_s)
    assert math.degrees(max(beta)) > 20.0


def test_the_same_car_on_a_dry_road_does_not_spin() -> None:
    vehicle = load_vehicle("article").with_mu(1.0)
    driver = DriverInput("gentle", 22.0, 5.0, SineWithDwell(30.0))
    sim = PlantSimulation(vehicle, driver)
    beta = []
    sim.on_step = lambda t, s, u: beta.append(abs(s.side_slip))
    sim.advance_to(driver.duration_s)
    assert math.degrees(max(beta)) < 3.0


def test_friction_can_change_with_time() -> None:
    vehicle = load_vehicle("assignment")
    from espsim.plant.driver import MuChange

    driver = DriverInput("ice", 20.0, 3.0, lambda t: 60.0, mu=MuChange(1.0, 0.1, at_s=1.5))
    sim = PlantSimulation(vehicle, driver)
    sim.advance_to(1.4)
    ay_dry = sim.state.ay
    sim.advance_to(3.0)
    assert abs(sim.state.ay) <= 0.1 * 9.81 * 1.05 < ay_dry


def test_tire_curves() -> None:
    c_alpha, peak = 40000.0, 4000.0
    slope = pacejka_lateral(1e-6, c_alpha, peak, 1.3, 0.0) / 1e-6
    assert slope == pytest.approx(c_alpha, rel=1e-4)
    curve = [pacejka_lateral(math.radians(a), c_alpha, peak, 1.3, 0.0) for a in range(0, 30)]
    assert max(curve) == pytest.approx(peak, rel=1e-3)
    assert pacejka_lateral(-0.1, c_alpha, peak, 1.3, 0.0) == -pacejka_lateral(
        0.1, c_alpha, peak, 1.3, 0.0
    )
    fx, fy, scale = friction_circle(3000.0, 4000.0, 2500.0)
    assert math.hypot(fx, fy) == pytest.approx(2500.0)
    assert fy / fx == pytest.approx(4000.0 / 3000.0)
    assert scale == pytest.approx(0.5)
    assert friction_circle(1.0, 1.0, 10.0) == (1.0, 1.0, 1.0)


def test_rolling_resistance_and_drag_slow_a_coasting_car() -> None:
    vehicle = load_vehicle("sedan")  # f_r 0.012, Cd·A 0.65 m², ρ 1.2
    s = FourWheel(vehicle).step(FourWheel(vehicle).initial_state(30.0), Inputs(), DT)
    expected = -(0.012 * 1610 * 9.81 + 0.5 * 1.2 * 0.65 * 30.0**2) / 1610
    assert s.ax == pytest.approx(expected, rel=1e-6)
    assert load_vehicle("article").resistance.drag_area_m2 == 0.0
    plain = FourWheel(load_vehicle("article"))
    # free-rolling tires give no force (to the rounding of their zero-force slip)
    assert plain.step(plain.initial_state(30.0), Inputs(), DT).ax == pytest.approx(0.0, abs=1e-9)


@pytest.mark.processes
def test_the_models_load_without_the_can_stack(tmp_path: Path) -> None:
    """Pure models: importing them must not drag in cantools or python-can (dbc loads its
    names on first use)."""
    code = (
        "import sys, espsim.plant.models.four_wheel, espsim.plant.models.bicycle, "
        "espsim.ecu.kalman; "
        "print(sorted(m for m in ('cantools', 'can') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"
