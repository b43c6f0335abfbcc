"""The torque converter (plant/converter.py) and the driveline's inertia on the driven wheels
(plant/models/four_wheel.py with a :class:`~plant.models.state.Driveline`), issue 14 §5."""

from __future__ import annotations

import math

import pytest

from espsim.plant.converter import capacity_at_stall, converter
from espsim.plant.models import FourWheel, Inputs
from espsim.plant.models.state import Driveline
from espsim.plant.vehicle import load_vehicle

C0 = capacity_at_stall(180.0)
STALL, COUPLING = 2.0, 0.85
DT = 0.001


def test_the_k_factor_sets_the_stall_torque() -> None:
    rpm = 2000.0
    n = rpm * math.pi / 30.0
    tc = converter(n, 0.0, C0, STALL, COUPLING)
    assert tc.pump_nm == pytest.approx((rpm / 180.0) ** 2)  # n_rpm = K·√T_p
    assert tc.turbine_nm == pytest.approx(STALL * tc.pump_nm)


def test_the_converter_is_continuous_and_transmits_nothing_without_slip() -> None:
    n = 200.0
    eps = 1e-10
    for sr in (COUPLING, 1.0, 1.0 / COUPLING):
        below = converter(n, n * sr * (1.0 - eps), C0, STALL, COUPLING)
        above = converter(n, n * sr * (1.0 + eps), C0, STALL, COUPLING)
        assert below.pump_nm == pytest.approx(above.pump_nm, abs=1e-5)
        assert below.turbine_nm == pytest.approx(above.turbine_nm, abs=1e-5)
    assert converter(n, n, C0, STALL, COUPLING).turbine_nm == 0.0
    at_coupling = converter(n, COUPLING * n, C0, STALL, COUPLING)
    assert at_coupling.turbine_nm == pytest.approx(at_coupling.pump_nm)  # torque ratio 1
    overrun = converter(n, 1.1 * n, C0, STALL, COUPLING)
    assert overrun.pump_nm < 0.0 and overrun.turbine_nm == overrun.pump_nm  # engine braking


def test_the_slopes_match_the_torques() -> None:
    n, h = 200.0, 1e-4
    for sr in (0.3, 0.9, 1.05, 1.5):
        w = sr * n
        tc = converter(n, w, C0, STALL, COUPLING)
        dn = (
            converter(n + h, w, C0, STALL, COUPLING).pump_nm
            - converter(n - h, w, C0, STALL, COUPLING).pump_nm
        )
        dw = (
            converter(n, w + h, C0, STALL, COUPLING).turbine_nm
            - converter(n, w - h, C0, STALL, COUPLING).turbine_nm
        )
        assert tc.pump_slope == pytest.approx(dn / (2 * h), rel=1e-4)
        assert tc.turbine_damping == pytest.approx(-dw / (2 * h), rel=1e-4)
        assert tc.pump_slope >= 0.0 and tc.turbine_damping >= 0.0


def _model() -> FourWheel:
    return FourWheel(load_vehicle("sedan").with_mu(0.2))


def test_a_driveline_without_inertia_is_the_per_wheel_drive_torque() -> None:
    model = _model()
    state = model.initial_state(2.0)
    drive = (300.0, 300.0, 0.0, 0.0)
    plain = model.step(state, Inputs(drive_nm=drive), DT)
    line = Driveline((0.5, 0.5, 0.0, 0.0), 600.0, 0.0, 0.0)
    coupled = model.step(state, Inputs(drive_nm=drive, driveline=line), DT)
    for a, b in zip(plain.omega, coupled.omega, strict=True):
        assert a == pytest.approx(b, rel=1e-12)


def test_a_spinning_axle_also_spins_up_the_driveline() -> None:
    """Wheels far past the friction peak (flat tire force): the axle gains speed at the excess
    torque over 2·J_wheel + J_driveline (an open differential, both wheels alike)."""
    model = _model()
    state = model.initial_state(1.0)
    spin = 10.0 / model.radius  # 10 m/s at the wheels: κ = 9
    state = state._replace(omega=(spin, spin, state.omega[2], state.omega[3]))
    torque = 1000.0
    gains = []
    for inertia in (0.0, 9.0):
        line = Driveline((0.5, 0.5, 0.0, 0.0), torque, 0.0, inertia)
        after = model.step(state, Inputs(drive_nm=(500.0, 500.0, 0.0, 0.0), driveline=line), DT)
        gains.append(after.omega[0] - spin)
        assert after.omega[0] == pytest.approx(after.omega[1])
    wheel = model.inertia
    assert gains[1] / gains[0] == pytest.approx(2 * wheel / (2 * wheel + 9.0), rel=0.02)


def test_a_wheel_braked_to_rest_leaves_the_other_driven() -> None:
    """Split μ with the spinning wheel braked to rest: the open differential passes the same
    torque to the other wheel, which now turns the driveline alone."""
    model = _model()
    state = model.initial_state(0.0)
    line = Driveline((0.5, 0.5, 0.0, 0.0), 400.0, 0.0, 9.0)
    u = Inputs(brake_bar=(0.0, 80.0, 0.0, 0.0), drive_nm=(200.0, 200.0, 0.0, 0.0), driveline=line)
    after = model.step(state, u, DT)
    assert after.omega[1] == 0.0  # held by its brake
    assert after.omega[0] > 0.0
