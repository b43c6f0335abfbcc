"""Oversteer allocation: the outer front first, the outer rear only beyond the front's cap."""

from __future__ import annotations

import dataclasses

import pytest

from espsim.ecu.allocation import allocate, brake_yaw_moment, torque_gains, wheel_loads
from espsim.ecu.calibration import load_calibration

CAL = load_calibration("sedan")
V = CAL.vehicle


def _front_cap_moment(mu: float, ay: float) -> float:
    """The moment the outer (right) front gives at its friction cap, straight wheels, N·m."""
    loads = wheel_loads(V, 0.0, ay)
    return mu * loads[1] * V.track_width_m / 2.0


def test_oversteer_brakes_the_outer_front_alone_up_to_its_friction_cap() -> None:
    a = CAL.allocation
    cap = _front_cap_moment(0.5, 3.0)
    p = allocate(-0.9 * cap, True, 0.0, 0.0, 3.0, 0.5, V, a)
    assert p[3] == 0.0 and p[1] > 0.0
    assert brake_yaw_moment(p, 0.0, V) == pytest.approx(-0.9 * cap, rel=1e-6)


def test_the_outer_rear_gives_what_the_front_cannot_at_its_cap() -> None:
    a = CAL.allocation
    mu, ay = 0.5, 3.0
    cap = _front_cap_moment(mu, ay)
    p = allocate(-1.3 * cap, True, 0.0, 0.0, ay, mu, V, a)
    front_force = p[1] * torque_gains(V)[1] / V.wheel_radius_m
    assert front_force == pytest.approx(mu * wheel_loads(V, 0.0, ay)[1], rel=1e-6)
    assert p[3] > 0.0
    assert brake_yaw_moment(p, 0.0, V) == pytest.approx(-1.3 * cap, rel=1e-6)
    rear_force = p[3] * torque_gains(V)[3] / V.wheel_radius_m
    assert rear_force <= mu * wheel_loads(V, 0.0, ay)[3] * (1.0 - a.lateral_reserve) + 1e-6


def test_the_pressure_limit_also_hands_over_to_the_rear() -> None:
    a = dataclasses.replace(CAL.allocation, max_pressure_bar=20.0)
    p = allocate(-1500.0, True, 0.0, 0.0, 2.0, 1.0, V, a)
    assert p[1] == pytest.approx(20.0)
    assert p[3] > 0.0
    assert brake_yaw_moment(p, 0.0, V) == pytest.approx(-1500.0, rel=1e-6)


def test_a_front_share_below_one_still_splits_as_before() -> None:
    a = dataclasses.replace(CAL.allocation, oversteer_front_share=0.8)
    p = allocate(-1500.0, True, 0.0, 0.0, 2.0, 0.9, V, a)
    assert p[1] > 0.0 and p[3] > 0.0
    assert brake_yaw_moment(p, 0.0, V) == pytest.approx(-1500.0, rel=1e-6)
