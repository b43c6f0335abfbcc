"""The second packaged ECU (``--ecu pd``): seed 001's PD yaw-rate controller in place of the
LQR, on the same estimators, reference, allocation, ABS, TCS and arbitration. Pure.

The seed's law is ``Mz = Kp·(r_ref − r) − Kd·r`` clipped to ±Mz_max, with Kp = 4500 N·m/(rad/s)
and Kd = 700 N·m/(rad/s) on the article car. Two of its parts are not carried over: its
reference ``r_ref = vx·δ/L`` (which ignores understeer and the friction limit; the ECU's
:class:`~espsim.ecu.reference.ReferenceModel` is used instead), and the damping on the yaw rate
itself (−Kd·r brakes against every steady turn); here the derivative acts on the yaw-rate error:

    Mz = −(Kp·e_r + Kd·ė_r),  e_r = r − r_ref beyond the deadband,

ė_r from the error's change per cycle through a first-order filter (``DERIVATIVE_TAU_S``), the
moment clipped to ``max_yaw_moment_nm``. Entry, exit and hysteresis are the LQR's
(:class:`~espsim.ecu.control.Intervention`); gains are ``[controller] pd_kp_nm_per_rad_s`` and
``pd_kd_nm_per_rad_s2``. No side-slip term: the PD law sees only the yaw rate.
"""

from __future__ import annotations

import dataclasses
import math

from espsim.ecu.calibration import Calibration
from espsim.ecu.control import Command, Intervention
from espsim.ecu.esp import EspFunction
from espsim.ecu.model import Bicycle
from espsim.ecu.reference import Target

DERIVATIVE_TAU_S = 0.05
"""s: time constant of the filter on the yaw-rate error's rate."""


class PdYawController:
    """The ``pd`` yaw controller (``[controller] yaw_controller = "pd"``)."""

    def __init__(self, calibration: Calibration, model: Bicycle | None = None) -> None:
        cal = self.cal = calibration.controller
        self.logic = Intervention(cal)
        self.kp = cal.pd_kp_nm_per_rad_s
        self.kd = cal.pd_kd_nm_per_rad_s2
        self._deadband = math.radians(cal.deadband_yaw_rate_deg_s)
        self._last: tuple[float, float] | None = None
        """(time, error) of the last intervening cycle."""
        self.error_rate = 0.0
        """The filtered yaw-rate error rate, rad/s²."""

    @property
    def intervening(self) -> bool:
        return self.logic.intervening

    def reset(self) -> None:
        self.logic.reset()
        self._last = None
        self.error_rate = 0.0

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
        """Yaw moment for the yaw rate ``r`` (rad/s) against ``ref``; 0 unless intervening."""
        error_r = r - ref.r_ref
        if not self.logic.update(now, vx, error_r, abs(beta) - ref.beta_max, allowed, may_enter):
            self._last = None
            self.error_rate = 0.0
            return Command(0.0, False, False)
        e_r = math.copysign(max(abs(error_r) - self._deadband, 0.0), error_r)
        if self._last is not None and now > self._last[0]:
            dt = now - self._last[0]
            raw = (e_r - self._last[1]) / dt
            self.error_rate += (raw - self.error_rate) * min(1.0, dt / DERIVATIVE_TAU_S)
        self._last = (now, e_r)
        mz = -(self.kp * e_r + self.kd * self.error_rate)
        limit = self.cal.max_yaw_moment_nm
        mz = max(-limit, min(limit, mz))
        return Command(mz, True, mz * r < 0.0)


def pd_ecu(calibration: Calibration, *, enabled: bool = True) -> EspFunction:
    """The packaged ``pd`` ECU: espsim's ESP function with the PD yaw controller."""
    controller = dataclasses.replace(calibration.controller, yaw_controller="pd")
    return EspFunction(dataclasses.replace(calibration, controller=controller), enabled=enabled)
