"""A front wheel's speed, projected onto the body x axis, is v_wheel·cos δ (issue 14)."""

from __future__ import annotations

import math

import pytest

from espsim.ecu.speed import SpeedEstimator, wheel_speeds_at_cg


@pytest.mark.parametrize("delta", [0.1, 0.3, -0.3])
def test_front_wheel_speed_is_projected_by_cos_delta(delta: float) -> None:
    vx = 20.0
    rolling = vx / math.cos(delta)  # a front wheel rolling along its heading, no lateral slip
    est = SpeedEstimator(track_width_m=1.5)
    got = est.step(0.01, (rolling, rolling, None, None), None, 0.0, 0.0, delta)
    assert got == pytest.approx(vx, rel=1e-9)


def test_yaw_rate_moves_each_wheel_to_the_cg() -> None:
    vx, r, half = 15.0, 0.4, 0.75  # left turn: the left wheels are inner (slower)
    delta = 0.2
    wheels = (
        (vx - r * half) / math.cos(delta),
        (vx + r * half) / math.cos(delta),
        vx - r * half,
        vx + r * half,
    )
    at_cg = wheel_speeds_at_cg(wheels, r, delta, half)
    assert at_cg == pytest.approx([vx] * 4, rel=1e-9)
