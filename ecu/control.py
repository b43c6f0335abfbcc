"""Yaw-moment controller (ESC): state feedback designed at the friction limit, an optional
feedforward, and the intervention logic (entry thresholds, deadband, hysteresis) that keeps
ordinary driving free of braking.

Mz = −(K_vy·e_vy + K_r·e_r) + feedforward_gain·Mz_ff, K = K(vx) from :mod:`ecu.gains` (an
LQR on the car with its rear axle at the friction limit). e_r is the yaw-rate error beyond the
deadband; e_vy is the lateral velocity beyond the side-slip bound, vy − vx·tan(clamp(β, ±β_max)):
the β term acts only once the car slides further than the reference allows, so a side-slip
estimate that differs from the linear model inside the bound does not make the ESP brake.

The feedforward (the linear model's steady-state moment at the friction bound, which at the
limit far exceeds what the brakes can give) only adds to the feedback: in its direction and at
most as much (:func:`bounded_feedforward`), so the feedback alone decides whether and which way
the ESP brakes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from espsim.dbc.units import KPH_PER_MPS
from espsim.ecu.calibration import Calibration
from espsim.ecu.calibration import Controller as ControllerCal
from espsim.ecu.gains import GainSchedule
from espsim.ecu.model import Bicycle
from espsim.ecu.reference import Target


class Command(NamedTuple):
    mz: float
    """requested yaw moment, N·m (0 when not intervening)"""
    intervening: bool
    oversteer: bool
    """the moment opposes the car's rotation (True) or adds to it (understeer)"""


def bounded_feedforward(feedforward: float, feedback: float) -> float:
    """The share of ``feedforward`` (N·m) that is added to ``feedback`` (N·m): none against
    it, at most its magnitude with it (the sum is at most twice the feedback)."""
    if feedforward * feedback <= 0.0:
        return 0.0
    return math.copysign(min(abs(feedforward), abs(feedback)), feedback)


class Intervention:
    """When the ESC intervenes: entry on a yaw-rate error or a side slip beyond the bound,
    exit after both stay inside the exit thresholds for ``exit_hold_s`` (hysteresis); none
    below ``min_speed_kph`` or while not allowed. Shared by every packaged yaw controller."""

    def __init__(self, cal: ControllerCal) -> None:
        self.cal = cal
        self.intervening = False
        self._calm_since: float | None = None
        self._entry = math.radians(cal.entry_yaw_rate_error_deg_s)
        self._exit = math.radians(cal.exit_yaw_rate_error_deg_s)
        self._beta_margin = math.radians(cal.entry_side_slip_margin_deg)
        self._min_speed = cal.min_speed_kph / KPH_PER_MPS

    def reset(self) -> None:
        self.intervening = False
        self._calm_since = None

    def update(
        self,
        now: float,
        vx: float,
        error_r: float,
        beta_excess: float,
        allowed: bool,
        may_enter: bool,
    ) -> bool:
        """Whether to intervene this cycle, from the yaw-rate error (rad/s) and how far |β|
        exceeds its bound (rad)."""
        if not allowed or vx < self._min_speed:
            self.reset()
            return False
        if not self.intervening:
            if may_enter and (abs(error_r) > self._entry or beta_excess > self._beta_margin):
                self.intervening = True
                self._calm_since = None
        else:
            calm = abs(error_r) < self._exit and beta_excess < 0.0
            if calm:
                if self._calm_since is None:
                    self._calm_since = now
                elif now - self._calm_since >= self.cal.exit_hold_s:
                    self.reset()
            else:
                self._calm_since = None
        return self.intervening


class YawController:
    """``step`` once per cycle; keeps the intervention state (hysteresis) between cycles."""

    def __init__(self, cal: ControllerCal, schedule: GainSchedule) -> None:
        self.cal = cal
        self.schedule = schedule
        self.logic = Intervention(cal)
        self._deadband = math.radians(cal.deadband_yaw_rate_deg_s)

    @property
    def intervening(self) -> bool:
        return self.logic.intervening

    def reset(self) -> None:
        self.logic.reset()

    def step(
        self,
        now: float,
        vx: float,
        vy: float,
        r: float,
        beta: float,
        ref: Target,
        allowed: bool,
        may_enter: bool = True,
    ) -> Command:
        """Yaw moment for estimated (vy, r, β) against ``ref``; 0 unless intervening.

        ``allowed`` False (degraded, or ESP off) ends any intervention at once; ``may_enter``
        False (the yaw rate is not confirmed by a second source) only blocks a new one.
        """
        cal = self.cal
        error_r = r - ref.r_ref
        if not self.logic.update(now, vx, error_r, abs(beta) - ref.beta_max, allowed, may_enter):
            return Command(0.0, False, False)
        k_vy, k_r = self.schedule.gain(vx)
        e_r = math.copysign(max(abs(error_r) - self._deadband, 0.0), error_r)
        bound = ref.beta_max
        e_vy = vy - vx * math.tan(max(-bound, min(bound, beta)))
        feedback = -(k_vy * e_vy + k_r * e_r)
        mz = feedback + bounded_feedforward(cal.feedforward_gain * ref.mz_feedforward, feedback)
        limit = cal.max_yaw_moment_nm
        mz = max(-limit, min(limit, mz))
        return Command(mz, True, mz * r < 0.0)


def lqr_controller(calibration: Calibration, model: Bicycle) -> YawController:
    """The packaged ``lqr`` yaw controller (``[controller] yaw_controller = "lqr"``): the gain
    schedule designed from the calibration's ``[controller]``."""
    return YawController(
        calibration.controller, GainSchedule.build(calibration.vehicle, calibration.controller)
    )
