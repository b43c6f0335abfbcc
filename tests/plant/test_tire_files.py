"""The packaged tire files (plant/vehicles/*.tir) and the magic-formula four-wheel model:
peaks where the coefficients put them, locked and combined slip, relaxation, the linear range,
the vehicle-file checks and ``espsim analyze --tires``."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from espsim.dbc.errors import ParameterError
from espsim.hil.cli import main
from espsim.plant.models import Inputs, make_model
from espsim.plant.models.four_wheel import V_EPS, V_RELAX, FourWheel
from espsim.plant.tire_analysis import static_wheel_loads
from espsim.plant.tires import MagicFormula
from espsim.plant.tires.wheel import SLIDE_FROM, WheelTire
from espsim.plant.vehicle import VEHICLE_DIR, Resistance, Vehicle, load_vehicle

VEHICLES = ("article", "sedan", "assignment")
DT = 0.001


def _tire(name: str) -> MagicFormula:
    tire = load_vehicle(name).tire_model
    assert tire is not None
    return tire


def _solve(target: float, b: float, e: float) -> float:
    """x > 0 with B·x − E(B·x − atan B·x) = target (B > 0, E < 1: monotone), by bisection."""
    lo, hi = 0.0, 1.0
    while b * hi - e * (b * hi - math.atan(b * hi)) < target:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if b * mid - e * (b * mid - math.atan(b * mid)) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _expected_fx_peak(t: MagicFormula, fz: float) -> tuple[float, float]:
    """(κ, Fx) of the pure-slip peak from B, C, D, E and the shifts of the file."""
    p, s = t.longitudinal, t.scaling
    fz0 = t.fz_nominal_n * s.lfzo
    dfz = (fz - fz0) / fz0
    c = p.pcx1 * s.lcx
    d = (p.pdx1 + p.pdx2 * dfz) * s.lmux * fz
    e = (p.pex1 + p.pex2 * dfz + p.pex3 * dfz**2) * (1 - p.pex4) * s.lex  # x > 0 branch
    b = fz * (p.pkx1 + p.pkx2 * dfz) * math.exp(p.pkx3 * dfz) * s.lkx / (c * d)
    sh = (p.phx1 + p.phx2 * dfz) * s.lhx
    sv = fz * (p.pvx1 + p.pvx2 * dfz) * s.lvx * s.lmux
    x = _solve(math.tan(math.pi / (2 * c)), b, e)  # sin(C atan φ) = 1
    return x - sh, d + sv


def _expected_fy_peak(t: MagicFormula, fz: float) -> tuple[float, float]:
    """(α, |Fy|) of the pure-slip peak for α > 0 (Fy < 0 with PKY1 < 0)."""
    q, s = t.lateral, t.scaling
    fz0 = t.fz_nominal_n * s.lfzo
    dfz = (fz - fz0) / fz0
    c = q.pcy1 * s.lcy
    d = (q.pdy1 + q.pdy2 * dfz) * s.lmuy * fz
    e = (q.pey1 + q.pey2 * dfz) * (1 - q.pey3) * s.ley  # ay > 0 branch
    k = q.pky1 * fz0 * math.sin(2 * math.atan(fz / (q.pky2 * fz0))) * s.lky
    b = abs(k / (c * d))
    sh = (q.phy1 + q.phy2 * dfz) * s.lhy
    sv = fz * (q.pvy1 + q.pvy2 * dfz) * s.lvy * s.lmuy
    ay = _solve(math.tan(math.pi / (2 * c)), b, e)  # B·ay at sin(C atan φ) = −1
    return math.atan(ay - sh), d - sv


@pytest.mark.parametrize("name", VEHICLES)
def test_pure_slip_peaks_are_where_the_file_puts_them(name: str) -> None:
    tire = _tire(name)
    for fz in (*static_wheel_loads(load_vehicle(name)), tire.fz_nominal_n * tire.scaling.lfzo):
        kappa, fx = _expected_fx_peak(tire, fz)
        grid = np.linspace(0.0, 1.0, 100001)
        curve = np.array([tire.pure_fx(k, fz) for k in grid])
        assert grid[int(np.argmax(curve))] == pytest.approx(kappa, abs=2e-5)
        assert curve.max() == pytest.approx(fx, rel=1e-9)
        alpha, fy = _expected_fy_peak(tire, fz)
        angles = np.radians(np.linspace(0.0, 30.0, 60001))
        side = np.array([-tire.pure_fy(a, fz) for a in angles])
        assert angles[int(np.argmax(side))] == pytest.approx(alpha, abs=1e-5)
        assert side.max() == pytest.approx(fy, rel=1e-9)
        # a passenger-car tire (limit.md): peak at 5-10 deg, Cα/Fz 15-25 /rad
        assert 5.0 < math.degrees(alpha) < 10.0
        stiffness = (tire.pure_fy(-1e-5, fz) - tire.pure_fy(1e-5, fz)) / 2e-5 / fz
        assert 15.0 < stiffness < 25.0


@pytest.mark.parametrize("name", VEHICLES)
def test_the_wheel_tire_is_the_magic_formula(name: str) -> None:
    """WheelTire (the model's per-step path) computes MagicFormula.forces, mirrored on the
    right, and its dFx/dκ is the slope of Fx where Fx rises."""
    tire = _tire(name)
    left, right = WheelTire(tire), WheelTire(tire, mirror=True)
    for kappa, deg, fz, mu in itertools.product(
        (-1.0, -0.1, 0.0, 0.03), (-20.0, 0.0, 4.0), (1500.0, 4500.0), (0.3, 1.0)
    ):
        alpha = math.radians(deg)
        fx, fy = tire.forces(kappa, alpha, fz, mu)
        gx, gy, _ = left.evaluate_scaled(kappa, math.tan(alpha), fz, mu, mu)
        hx, hy, _ = right.evaluate_scaled(kappa, -math.tan(alpha), fz, mu, mu)
        assert (hx, hy) == pytest.approx((gx, -gy), rel=1e-12, abs=1e-9)  # mirrored
        sliding = math.hypot(kappa, math.tan(alpha)) > SLIDE_FROM
        if (kappa == 0.0 or deg == 0.0) and not sliding:  # pure slip: MF 5.2 as it is
            assert (gx, gy) == pytest.approx((fx, fy), rel=1e-12, abs=1e-9)
        elif not sliding:  # combined: MF 5.2 or less,
            assert math.hypot(gx, gy) <= math.hypot(fx, fy) + 1e-9  # never more,
            assert math.atan2(gy, gx) == pytest.approx(math.atan2(fy, fx), abs=1e-12)  # same way
        else:  # sliding: turned towards the sliding direction, never stronger than MF 5.2
            assert math.hypot(gx, gy) <= math.hypot(fx, fy) + 1e-9
    for kappa in (0.0, 0.02, 0.05):
        slope = (tire.pure_fx(kappa + 1e-6, 4000.0) - tire.pure_fx(kappa - 1e-6, 4000.0)) / 2e-6
        assert left.evaluate_scaled(kappa, 0.0, 4000.0, 1.0, 1.0)[2] == pytest.approx(
            slope, rel=1e-5
        )
    assert left.evaluate_scaled(-0.5, 0.0, 4000.0, 1.0, 1.0)[2] == 0.0  # past the peak


@pytest.mark.parametrize("name", VEHICLES)
@pytest.mark.parametrize("reference", [None, 3900.0])
def test_road_friction_sets_the_peak_at_the_reference_load(
    name: str, reference: float | None
) -> None:
    tire = WheelTire(_tire(name), reference_load_n=reference)
    fz = tire.fz_ref
    assert fz == (tire.fz0 if reference is None else reference)
    for mu in (0.3, 0.9):
        fx = max(tire.evaluate(k, 0.0, fz, mu)[0] for k in np.linspace(0, 0.4, 40001))
        fy = max(-tire.evaluate(0.0, a, fz, mu)[1] for a in np.linspace(0, 0.3, 30001))
        dfz = (fz - tire.fz0) / tire.fz0  # the peak plus the curve's vertical shift S_V/Fz
        shift_x = (tire.pvx1 + tire.pvx2 * dfz) * mu / tire.mu_ref_x
        shift_y = (tire.pvy1 + tire.pvy2 * dfz) * mu / tire.mu_ref_y
        assert fx / fz == pytest.approx(mu + shift_x, rel=1e-6)
        assert fy / fz == pytest.approx(mu - shift_y, rel=1e-6)


def _locked(name: str, deg: float, mirror: bool) -> tuple[float, float, float]:
    """(direction error in deg, |F|, peak) of a locked wheel sliding at ``deg``."""
    vehicle = load_vehicle(name)
    tire = WheelTire(_tire(name), mirror)
    fz, mu = static_wheel_loads(vehicle)[0], vehicle.road.mu
    tan_alpha = math.tan(math.radians(deg))  # sliding velocity (vx, vy) ∝ (1, tan α)
    fx, fy, _ = tire.evaluate(-1.0, tan_alpha, fz, mu)
    error = math.degrees(math.atan2(-fy, -fx)) - deg
    peak = max(abs(tire.evaluate(0.0, -math.tan(math.radians(a)), fz, mu)[1]) for a in range(31))
    return error, math.hypot(fx, fy), peak


@pytest.mark.parametrize("name", VEHICLES)
def test_a_locked_wheel_pushes_back_and_sideways_below_the_peak(name: str) -> None:
    for deg, mirror in itertools.product((5.0, 10.0, 20.0, 30.0, 45.0, 60.0), (False, True)):
        error, force, peak = _locked(name, deg, mirror)
        assert abs(error) < 5.0  # against the slide (the sliding-direction correction)
        assert force < peak


@pytest.mark.parametrize("name", VEHICLES)
def test_a_locked_wheel_force_opposes_the_sliding_velocity_within_5_degrees(name: str) -> None:
    for deg, mirror in itertools.product((5.0, 10.0, 20.0, 30.0, 45.0, 60.0), (False, True)):
        assert abs(_locked(name, deg, mirror)[0]) < 5.0


@pytest.mark.parametrize("name", VEHICLES)
def test_combined_slip_takes_side_force_away_as_kappa_grows(name: str) -> None:
    tire = WheelTire(_tire(name))
    fz, mu = static_wheel_loads(load_vehicle(name))[0], load_vehicle(name).road.mu
    for deg in (2.0, 5.0, 10.0):
        tan_alpha = math.tan(math.radians(deg))
        for sign in (-1.0, 1.0):  # braking and driving
            side = [
                abs(tire.evaluate(sign * k, tan_alpha, fz, mu)[1])
                for k in (0.0, 0.05, 0.1, 0.2, 0.5, 1.0)
            ]
            assert all(a > b for a, b in itertools.pairwise(side)), (deg, sign, side)


# -- the four-wheel model ------------------------------------------------------------------


def _lagged(
    vehicle: Vehicle, vx: float, vy: float, kappa: float, steps: int, dt: float
) -> list[tuple[float, ...]]:
    """The relaxed slips after each of ``steps`` steps of a constant slip step from zero (the
    body and the wheel spin held, so the wheels' own slips stay κ and vy/|vx|)."""
    model = FourWheel(vehicle)
    vden = max(abs(vx), 0.5)  # the model's floor
    omega = (kappa * vden + vx) / model.radius
    held = model.initial_state(vx)._replace(vy=vy, omega=(omega,) * 4, tire_slip=(0.0,) * 8)
    s = held
    history = []
    for _ in range(steps):
        s = held._replace(tire_slip=model.step(s, Inputs(), dt).tire_slip)
        history.append(s.tire_slip)
    return history


def test_relaxation_is_a_first_order_lag_in_distance() -> None:
    vehicle = load_vehicle("sedan")
    sigma_k = vehicle.tires.relaxation_length_longitudinal_m
    sigma_a = vehicle.tires.relaxation_length_lateral_m
    vx, vy, kappa = 15.0, 0.5, 0.04
    history = _lagged(vehicle, vx, vy, kappa, 200, DT)
    for n, slips in enumerate(history, start=1):
        distance = n * DT * vx
        assert slips[0] == pytest.approx(kappa * (1 - math.exp(-distance / sigma_k)), rel=1e-9)
        assert slips[6] == pytest.approx(vy / vx * (1 - math.exp(-distance / sigma_a)), rel=1e-9)
    # after σ rolled: 63 % of the step
    at_sigma = round(sigma_a / vx / DT)
    assert at_sigma * DT * vx == pytest.approx(sigma_a, rel=1e-12)
    assert history[at_sigma - 1][6] / (vy / vx) == pytest.approx(1 - math.exp(-1), rel=1e-9)


@pytest.mark.parametrize("vx", [0.0, 0.2, 40.0])
@pytest.mark.parametrize("dt", [0.001, 0.01])
def test_relaxation_never_overshoots_down_to_standstill(vx: float, dt: float) -> None:
    vy, kappa = 0.3, 0.05
    history = _lagged(load_vehicle("article"), vx, vy, kappa, 400, dt)
    targets = (kappa,) * 4 + (vy / max(vx, 0.5),) * 4
    for column, target in enumerate(targets):
        shares = [h[column] / target for h in history]
        assert all(math.isfinite(v) for v in shares)
        assert all(0.0 < a <= b <= 1.0 + 1e-12 for a, b in itertools.pairwise(shares))
    if vx == 0.0:  # at rest the lag fades (V_EPS / V_RELAX of it is left): it settles fast
        sigma = load_vehicle("article").tires.relaxation_length_longitudinal_m
        per_step = V_EPS / V_RELAX * math.exp(-V_EPS * dt / sigma)
        expected = 1.0 - per_step ** len(history)
        assert history[-1][0] / kappa == pytest.approx(expected, rel=1e-9)


def test_four_wheel_with_the_tire_file_agrees_with_the_linear_bicycle_at_0_2_g() -> None:
    """Sedan (Cf, Cr are its tire file's at the static loads), 20 m/s, δ for ay ≈ 0.2 g, no
    rolling resistance or drag (the linear model holds vx): steady-state yaw rate within 2 %
    (measured −1.0 %)."""
    vehicle = dataclasses.replace(load_vehicle("sedan"), resistance=Resistance(0.0, 0.0, 1.2))
    u = Inputs(steer_rad=0.0138)
    result = {}
    for name in ("linear", "four-wheel"):
        model = make_model(name, vehicle)
        s = model.initial_state(20.0)
        for _ in range(8000):
            s = model.step(s, u, DT)
        result[name] = s
    four, linear = result["four-wheel"], result["linear"]
    assert four.ay == pytest.approx(0.2 * 9.81, rel=0.05)
    assert four.r == pytest.approx(linear.r, rel=0.02)


def test_sedan_cornering_stiffness_is_its_tire_files() -> None:
    vehicle = load_vehicle("sedan")
    tire = WheelTire(_tire("sedan"))
    for load, key in zip(
        static_wheel_loads(vehicle),
        ("front_axle_cornering_stiffness_n_per_rad", "rear_axle_cornering_stiffness_n_per_rad"),
        strict=True,
    ):
        per_wheel = (
            tire.evaluate_scaled(0.0, -1e-5, load, 1, 1)[1]
            - tire.evaluate_scaled(0.0, 1e-5, load, 1, 1)[1]
        ) / 2e-5
        assert getattr(vehicle.tires, key) == pytest.approx(2 * per_wheel, abs=1.0)


# -- vehicle files and the command ---------------------------------------------------------


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = (VEHICLE_DIR / "sedan.toml").read_text()
    assert old in text
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_the_tire_file_is_checked_strictly(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"variant.toml: tires.tir_file: 'nope.tir': no such"):
        load_vehicle(_variant(tmp_path, 'tir_file = "sedan.tir"', 'tir_file = "nope.tir"'))
    bad = tmp_path / "bad.tir"
    bad.write_text((VEHICLE_DIR / "sedan.tir").read_text().replace("PCX1 ", "PCXX1 ", 1))
    with pytest.raises(ParameterError) as caught:
        load_vehicle(_variant(tmp_path, 'tir_file = "sedan.tir"', 'tir_file = "bad.tir"'))
    message = str(caught.value)
    assert "tires.tir_file" in message and "'bad.tir'" in message
    assert "[LONGITUDINAL_COEFFICIENTS] PCXX1" in message
    with pytest.raises(ParameterError, match=r"tires.tir_file: missing key"):
        load_vehicle(_variant(tmp_path, 'tir_file = "sedan.tir"', ""))
    copied = load_vehicle(_variant(tmp_path, "mass_kg = 1610.0", "mass_kg = 1610.0"))
    assert copied.tire_model == load_vehicle("sedan").tire_model  # packaged tire by name


def test_analyze_tires_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["analyze", "--vehicle", "sedan", "--tires", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    front, rear = static_wheel_loads(load_vehicle("sedan"))
    for axle, load in (("front", front), ("rear", rear)):
        entry = data["tires"][axle]
        assert set(entry) == {"load_n", "longitudinal", "lateral"}
        assert entry["load_n"] == pytest.approx(load)
        kappas = [k for k, _ in entry["longitudinal"]]
        angles = [a for a, _ in entry["lateral"]]
        assert kappas[0] == 0.0 and kappas[-1] == 1.0 and kappas == sorted(kappas)
        assert angles[0] == 0.0 and angles[-1] == 30.0 and angles == sorted(angles)
        assert max(f for _, f in entry["lateral"]) > 0.8 * 0.9 * load
    capsys.readouterr()
    assert main(["analyze", "--vehicle", _bilinear(tmp_path), "--tires"]) == 1
    assert "has no tire file" in capsys.readouterr().err


def _bilinear(tmp_path: Path) -> str:
    path = _variant(tmp_path, 'lateral_model = "magic-formula"', 'lateral_model = "bilinear"')
    return str(path)


@pytest.mark.parametrize("name", VEHICLES)
def test_a_wheel_spinning_beyond_kappa_1_keeps_the_sliding_force(name: str) -> None:
    """Driving slip κ > 1 (the circumference faster than twice the car): the force of κ = 1,
    not the file's extrapolation falling towards sin(C·π/2) of the peak."""
    vehicle = load_vehicle(name)
    tire = WheelTire(_tire(name))
    fz, mu = static_wheel_loads(vehicle)[0], vehicle.road.mu
    at_one = tire.evaluate(1.0, 0.0, fz, mu)
    for kappa in (1.5, 5.0, 50.0):
        fx, fy, slope = tire.evaluate(kappa, 0.0, fz, mu)
        assert (fx, fy) == pytest.approx(at_one[:2], rel=1e-12, abs=1e-9)
        assert slope == 0.0
    peak = max(tire.evaluate(k, 0.0, fz, mu)[0] for k in np.linspace(0, 1, 101))
    asymptote = math.sin(_tire(name).longitudinal.pcx1 * math.pi / 2)  # where it would fall
    assert at_one[0] > 1.5 * asymptote * peak
