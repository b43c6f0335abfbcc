"""Yaw-moment controller: LQR tracking of the reference with feedforward, and the
intervention logic (entry thresholds, deadband, hysteresis) that keeps ordinary driving free of
braking."""

from __future__ import annotations

import math
from typing import NamedTuple

from espsim.dbc.units import KPH_PER_MPS
from espsim.ecu.calibration import Controller as ControllerCal
from espsim.ecu.gains import GainSchedule
from espsim.ecu.reference import Target


class Command(NamedTuple):
    mz: float
    """requested yaw moment, N·m (0 when not intervening)"""
    intervening: bool
    oversteer: bool
    """the moment opposes the car's rotation (True) or adds to it (understeer)"""


class YawController:
    """``step`` once per cycle; keeps the intervention state (hysteresis) between cycles."""

    def __init__(self, cal: ControllerCal, schedule: GainSchedule) -> None:
        self.cal = cal
        self.schedule = schedule
        self.intervening = False
        self._calm_since: float | None = None
        self._entry = math.radians(cal.entry_yaw_rate_error_deg_s)
        self._exit = math.radians(cal.exit_yaw_rate_error_deg_s)
        self._deadband = math.radians(cal.deadband_yaw_rate_deg_s)
        self._beta_margin = math.radians(cal.entry_side_slip_margin_deg)
        self._min_speed = cal.min_speed_kph / KPH_PER_MPS

    def reset(self) -> None:
        self.intervening = False
        self._calm_since = None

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
        beta_excess = abs(beta) - ref.beta_max
        if not allowed or vx < self._min_speed:
            self.reset()
            return Command(0.0, False, False)
        if not self.intervening:
            if may_enter and (abs(error_r) > self._entry or beta_excess > self._beta_margin):
                self.intervening = True
                self._calm_since = None
        else:
            calm = abs(error_r) < self._exit and beta_excess < 0.0
            if calm:
                if self._calm_since is None:
                    self._calm_since = now
                elif now - self._calm_since >= cal.exit_hold_s:
                    self.reset()
            else:
                self._calm_since = None
        if not self.intervening:
            return Command(0.0, False, False)
        k_vy, k_r = self.schedule.gain(vx)
        e_r = math.copysign(max(abs(error_r) - self._deadband, 0.0), error_r)
        e_vy = vy - ref.vy_ref
        mz = -(k_vy * e_vy + k_r * e_r) + cal.feedforward_gain * ref.mz_feedforward
        limit = cal.max_yaw_moment_nm
        mz = max(-limit, min(limit, mz))
        return Command(mz, True, mz * r < 0.0)
