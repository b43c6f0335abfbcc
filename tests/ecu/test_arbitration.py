"""Arbitration (ecu/arbitration.py): the functions' wishes → one per-wheel request."""

from __future__ import annotations

import pytest

from espsim.ecu.arbitration import NOTHING, WheelWish, arbitrate

NONE4 = (False, False, False, False)


def test_without_the_driver_the_esc_pressure_is_added_alone() -> None:
    request = arbitrate((0.0, 30.0, 0.0, 0.0), None)
    assert request.controlled == (False, True, False, False)
    assert request.targets_bar == (0.0, 30.0, 0.0, 0.0)


def test_while_the_driver_brakes_the_esc_releases_the_other_wheel_of_its_axle() -> None:
    """The ESC's 20 bar on FR is a yaw moment against unbraked wheels: with the driver at
    40 bar on all four, FL falls to 40 − 20 bar, so the difference is the ESC's again."""
    request = arbitrate((0.0, 20.0, 0.0, 0.0), 40.0)
    assert request.controlled == (True, True, False, False)
    assert request.targets_bar[:2] == pytest.approx((20.0, 40.0))
    strong = arbitrate((0.0, 60.0, 0.0, 0.0), 40.0)  # more than the driver: FR up, FL to 0
    assert strong.targets_bar[:2] == pytest.approx((0.0, 60.0))


def test_the_release_follows_the_abs_limit_on_the_esc_wheel() -> None:
    held = WheelWish((False, True, False, False), (40.0, 30.0, 40.0, 40.0))
    request = arbitrate((0.0, 60.0, 0.0, 0.0), 40.0, held)  # ABS holds FR at 30 bar
    assert request.targets_bar[1] == pytest.approx(30.0)
    assert request.targets_bar[0] == pytest.approx(0.0)  # 30 − 60, at least 0
    abs_lower = WheelWish((True, False, False, False), (10.0, 40.0, 40.0, 40.0))
    request = arbitrate((0.0, 20.0, 0.0, 0.0), 40.0, abs_lower)  # ABS wants FL lower still
    assert request.targets_bar[0] == pytest.approx(10.0)


def test_the_esc_on_both_wheels_of_an_axle_releases_neither() -> None:
    request = arbitrate((10.0, 30.0, 0.0, 0.0), 40.0)
    assert request.targets_bar[:2] == pytest.approx((40.0, 40.0))
    assert request.controlled[2:] == (False, False)


def test_nothing_wanted_is_nothing_requested() -> None:
    request = arbitrate((0.0, 0.0, 0.0, 0.0), 80.0, NOTHING, NOTHING)
    assert request.controlled == NONE4 and request.targets_bar == (0.0, 0.0, 0.0, 0.0)
