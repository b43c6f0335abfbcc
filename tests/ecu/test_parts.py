"""ECU pieces on their own: reference, allocation, speed, DTC memory."""

from __future__ import annotations

import math

import pytest

from espsim.ecu.allocation import (
    DRIVER_BRAKING_BAR,
    allocate,
    brake_request,
    brake_yaw_moment,
    rate_limit,
    yaw_levers,
)
from espsim.ecu.calibration import load_calibration
from espsim.ecu.diagnostics import CONFIRMED, DTCS, TEST_FAILED, DtcMemory
from espsim.ecu.model import Bicycle
from espsim.ecu.reference import (
    ReferenceModel,
    desired_yaw_rate,
    side_slip_limit,
    target,
    yaw_rate_limit,
)
from espsim.ecu.speed import SpeedEstimator

CAL = load_calibration("article")
V = CAL.vehicle


def test_reference_formulae() -> None:
    kus = V.understeer_gradient
    assert desired_yaw_rate(22.0, 0.02, 2.6, kus) == pytest.approx(22 * 0.02 / (2.6 + kus * 484))
    assert yaw_rate_limit(0.35, 22.0, 0.85) == pytest.approx(0.85 * 0.35 * 9.81 / 22)
    assert side_slip_limit(0.35, 0.02) == pytest.approx(math.atan(0.02 * 0.35 * 9.81))
    model = Bicycle.nominal(V)
    small = target(model, 22.0, 0.005, 0.35, CAL.reference)
    assert small.r_ref == small.r_des  # inside the friction limit
    assert small.mz_feedforward == pytest.approx(0.0, abs=1e-6)
    big = target(model, 22.0, 0.1, 0.35, CAL.reference)
    assert big.r_ref == pytest.approx(yaw_rate_limit(0.35, 22.0, 0.85))
    assert big.mz_feedforward < 0  # holding a smaller yaw rate needs a clockwise moment
    assert abs(big.vy_ref) <= 22.0 * math.tan(big.beta_max) + 1e-12


def test_reference_model_lags_and_settles_at_the_steady_state() -> None:
    ref = ReferenceModel(Bicycle.nominal(V), CAL.reference)
    first = ref.step(0.01, 22.0, 0.005, 1.0)
    assert 0 < first.r_ref < first.r_des / 5
    for _ in range(300):
        last = ref.step(0.01, 22.0, 0.005, 1.0)
    assert last.r_ref == pytest.approx(last.r_des, rel=1e-3)


def test_allocation_brakes_outer_front_in_oversteer_and_inner_rear_in_understeer() -> None:
    a = CAL.allocation
    # left turn (r > 0) oversteering: clockwise moment → the right (outer) front alone
    p = allocate(-1500.0, True, 0.03, 0.0, 2.0, 0.9, V, a)
    assert p[0] == 0.0 and p[2] == 0.0
    assert p[1] > 0 and p[3] == 0.0
    assert brake_yaw_moment(p, 0.03, V) == pytest.approx(-1500.0, rel=1e-6)
    # left turn understeering: counter-clockwise moment → left (inner) wheels, mostly rear
    q = allocate(800.0, False, 0.03, 0.0, 2.0, 0.9, V, a)
    assert q[1] == 0.0 and q[3] == 0.0
    assert q[2] * V.rear_torque_gain_nm_per_bar > q[0] * V.front_torque_gain_nm_per_bar
    assert brake_yaw_moment(q, 0.03, V) == pytest.approx(800.0, rel=1e-6)
    assert allocate(0.0, True, 0.0, 0.0, 0.0, 0.9, V, a) == (0.0, 0.0, 0.0, 0.0)


def test_allocation_respects_friction_and_pressure_limits() -> None:
    a = CAL.allocation
    p = allocate(-50_000.0, True, 0.0, 0.0, 3.0, 0.35, V, a)
    assert max(p) <= a.max_pressure_bar
    assert brake_yaw_moment(p, 0.0, V) > -50_000.0 * 0.2  # capped, far below the request
    loads_front = V.mass_kg * 9.81 * V.cg_to_rear_axle_m / V.wheelbase_m / 2
    assert p[1] * V.front_torque_gain_nm_per_bar / V.wheel_radius_m <= 0.35 * loads_front * 1.5


def test_front_lever_shrinks_on_the_inside_of_the_steer() -> None:
    levers = yaw_levers(V, 0.1)
    assert levers[0] < V.track_width_m / 2 < -levers[1]
    assert levers[2] == -levers[3] == V.track_width_m / 2


def test_rate_limit() -> None:
    out = rate_limit((0.0, 50.0, 10.0, 0.0), (100.0, 0.0, 10.0, 1.0), 0.01, 300.0, 600.0)
    assert out == pytest.approx((3.0, 44.0, 10.0, 1.0))


def test_speed_ignores_braked_and_spinning_wheels() -> None:
    est = SpeedEstimator(1.55)
    v = est.step(0.01, (20.0, 20.0, 20.0, 20.0), (0.0,) * 4, 0.0, 0.0, 0.0)
    assert v == pytest.approx(20.0)
    for _ in range(100):  # FR braked hard (slips to 12 m/s), RL spinning at 26 m/s
        v = est.step(0.01, (20.0, 12.0, 26.0, 20.0), (0.0, 80.0, 0.0, 0.0), 0.0, 0.0, 0.0)
    assert v == pytest.approx(20.0, abs=0.01)
    for _ in range(100):  # every wheel braked and locking: follow the deceleration
        v = est.step(0.01, (5.0, 5.0, 5.0, 5.0), (100.0,) * 4, 0.0, -6.0, 0.0)
    assert v == pytest.approx(20.0 - 6.0, abs=0.05)


def test_speed_corrects_for_yaw() -> None:
    est = SpeedEstimator(1.6)
    r = 0.5  # left turn: left wheels slower by r·t/2
    v = est.step(0.01, (19.6, 20.4, 19.6, 20.4), None, r, 0.0, 0.0)
    assert v == pytest.approx(20.0)


def test_dtc_memory_status_bits_and_times() -> None:
    mem = DtcMemory(confirm_s=0.1)
    mem.report("sas_lost", True, 1.00)
    rec = mem.records["sas_lost"]
    assert rec.status & TEST_FAILED and not rec.status & CONFIRMED
    mem.report("sas_lost", True, 1.10)
    assert rec.status & CONFIRMED
    mem.report("sas_lost", False, 1.20)
    assert not rec.active and rec.confirmed
    mem.report("sas_lost", True, 2.00)
    assert (rec.first_failed_s, rec.last_failed_s, rec.occurrences) == (1.0, 2.0, 2)
    [snap] = mem.snapshot()
    assert snap["code"] == "U0126" and snap["test_failed"] is True
    assert DTCS["sas_lost"].number == 0xC12600  # U0126 → 0xC126, failure type 0x00
    assert DTCS["yaw_implausible"].number == 0x419600


def test_the_brake_request_controls_only_the_braked_wheels_and_never_takes_from_the_driver() -> (
    None
):
    own = (0.0, 35.0, 0.0, 8.0)
    assert brake_request(own, None) == ((False, True, False, True), (0.0, 35.0, 0.0, 8.0))
    # the driver brakes with 20 bar: the braked wheels get at least that, the others are his
    assert brake_request(own, 20.0) == ((False, True, False, True), (0.0, 35.0, 0.0, 20.0))
    # a reading under the threshold is sensor noise, not the driver
    below = DRIVER_BRAKING_BAR - 0.25
    assert brake_request(own, below) == ((False, True, False, True), own)
    assert brake_request((0.0,) * 4, 80.0) == ((False,) * 4, (0.0,) * 4)
