"""The ESC yaw controller alone: feedback at the limit, the bounded feedforward, the side-slip
term beyond the bound, entry and exit."""

from __future__ import annotations

import dataclasses
import math

import pytest

from espsim.ecu.calibration import load_calibration
from espsim.ecu.control import YawController, bounded_feedforward
from espsim.ecu.gains import GainSchedule
from espsim.ecu.reference import Target

CAL = load_calibration("sedan")
SCHEDULE = GainSchedule.build(CAL.vehicle, CAL.controller)
BETA_MAX = math.radians(9.0)


def _controller(feedforward_gain: float) -> YawController:
    c = dataclasses.replace(CAL.controller, feedforward_gain=feedforward_gain)
    return YawController(c, SCHEDULE)


def _target(r_ref: float, mz_ff: float = 0.0) -> Target:
    return Target(r_ref, r_ref, 0.0, BETA_MAX, mz_ff)


def test_the_feedforward_only_adds_to_the_feedback() -> None:
    assert bounded_feedforward(-8000.0, -1000.0) == -1000.0
    assert bounded_feedforward(-300.0, -1000.0) == -300.0
    assert bounded_feedforward(-8000.0, 1000.0) == 0.0
    assert bounded_feedforward(5000.0, 0.0) == 0.0


def test_feedback_alone_counters_a_spin() -> None:
    """Car spinning right (r −25°/s) after the driver steered straight: the feedback alone asks
    for a large counter-clockwise moment, which the feedforward cannot take away."""
    r, vx = math.radians(-25.0), 22.0
    moments = []
    for ff_gain in (0.0, 1.0):
        ctl = _controller(ff_gain)
        cmd = ctl.step(0.0, vx, 0.0, r, 0.0, _target(0.0, mz_ff=-20_000.0), True)
        assert cmd.intervening and cmd.oversteer
        moments.append(cmd.mz)
    _, k_r = SCHEDULE.gain(vx)
    expected = k_r * (-r - math.radians(CAL.controller.deadband_yaw_rate_deg_s))
    assert moments[0] == pytest.approx(min(expected, CAL.controller.max_yaw_moment_nm))
    assert moments[0] > 0.5 * CAL.controller.max_yaw_moment_nm
    assert moments[1] == moments[0]  # a feedforward against the feedback is not added


def test_side_slip_counts_only_beyond_its_bound() -> None:
    """Left turn oversteering: the rear slides out, β < 0; beyond the bound the clockwise
    moment grows by −K_vy times the lateral velocity beyond it, inside it not at all."""
    vx, r, r_ref = 22.0, math.radians(10.0), _target(math.radians(4.0))
    ctl = _controller(0.0)
    moments = []
    for share in (0.0, 0.8, 1.1):
        beta = -share * BETA_MAX
        moments.append(ctl.step(0.0, vx, vx * math.tan(beta), r, beta, r_ref, True).mz)
        ctl.reset()
    k_vy, _ = SCHEDULE.gain(vx)
    excess = vx * (math.tan(1.1 * BETA_MAX) - math.tan(BETA_MAX))
    assert moments[1] == moments[0] < 0.0
    assert moments[2] - moments[1] == pytest.approx(k_vy * excess, rel=1e-6)
    assert moments[2] < moments[1]
    assert abs(moments[2]) < CAL.controller.max_yaw_moment_nm  # not clipped: a real check


def test_it_exits_once_calm_for_the_hold_time() -> None:
    ctl = _controller(0.0)
    vx = 22.0
    assert ctl.step(0.0, vx, 0.0, math.radians(10.0), 0.0, _target(0.0), True).intervening
    t, dt = 0.0, 0.01
    while ctl.intervening and t < 2.0:
        t += dt
        ctl.step(t, vx, 0.0, math.radians(0.5), 0.0, _target(0.0), True)
    assert not ctl.intervening
    assert t == pytest.approx(dt + CAL.controller.exit_hold_s, abs=dt + 1e-9)
