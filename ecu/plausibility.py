"""Plausibility checks of the ESP's sensors, each debounced into one DTC condition. Pure.

Every check is a question asked once per cycle with SI inputs (rad, rad/s, m/s, m/s², bar)
and answered True once the sensor has disagreed with a second source for the calibrated time
(:class:`~espsim.ecu.diagnostics.Debounce`): the yaw-rate sensor against the wheel speeds and
ay / vx, the steering angle against its own speed signal and the car's response, the
master-cylinder pressure against the wheels the ESP leaves to the driver.
"""

from __future__ import annotations

import math

from espsim.dbc.units import GRAVITY
from espsim.ecu.allocation import NO_WHEEL, Flags, Wheels
from espsim.ecu.calibration import Calibration
from espsim.ecu.diagnostics import Debounce
from espsim.ecu.reference import desired_yaw_rate

STEER_LEAK_PER_S = 0.05
"""1/s: how fast the angle-vs-speed mismatch of the steering sensor is forgotten."""
WHEEL_BRAKED_BAR = 2.0
"""bar: an axle with this much pressure on a wheel does not measure the yaw rate."""
MIN_SPEED_MPS = 5.0
"""m/s: below this the yaw-rate checks do not judge (ay / vx and wheel speeds too coarse)."""
MAX_NIS = 30.0
"""the filter's normalised innovation squared beyond which the model disagrees with the gyro."""


class Plausibility:
    """The debounced checks and their state between cycles."""

    def __init__(self, cal: Calibration) -> None:
        d = self.diag = cal.diagnostics
        self.track_width_m = cal.vehicle.track_width_m
        self.wheelbase_m = cal.vehicle.wheelbase_m
        self.understeer_gradient = cal.vehicle.understeer_gradient
        self._yaw_limit = math.radians(d.yaw_plausibility_deg_s)
        self._yaw_check = Debounce(d.yaw_plausibility_s)
        self._steer_check = Debounce(d.steering_plausibility_s)
        self._master_check = Debounce(d.master_cylinder_plausibility_s)
        self._last_swa: tuple[float, float] | None = None
        self._last_r: tuple[float, float] | None = None
        self._yaw_accel = 0.0
        self._swa_mismatch = 0.0

    def wheel_yaw_rate(
        self, wheels: tuple[float | None, ...] | None, delta: float, pressures: Wheels | None
    ) -> float | None:
        """Yaw rate from the speed difference of an unbraked axle (rear first), rad/s."""
        if wheels is None:
            return None
        t_w = self.track_width_m
        for left, right, scale in ((2, 3, 1.0), (0, 1, math.cos(delta))):
            wl, wr = wheels[left], wheels[right]
            braked = pressures is not None and max(pressures[left], pressures[right]) >= (
                WHEEL_BRAKED_BAR
            )
            if wl is not None and wr is not None and not braked and scale > 0.5:
                return (wr - wl) / (t_w * scale)
        return None

    def gyro_consistent(
        self, vx: float, yaw: float | None, r_wheels: float | None, ay: float | None
    ) -> bool:
        """The gyro agrees with the wheel speeds or with ay / vx (the ESP may start braking)."""
        if yaw is None:
            return False
        limit = self._yaw_limit
        if r_wheels is not None and abs(yaw - r_wheels) <= limit:
            return True
        return ay is not None and vx > MIN_SPEED_MPS and abs(yaw - ay / vx) <= limit

    def yaw_implausible(
        self,
        now: float,
        vx: float,
        yaw: float | None,
        r_wheels: float | None,
        ay: float | None,
        nis: float,
    ) -> bool:
        """The gyro disagrees with the wheel-speed yaw rate and with ay / vx (or the filter's
        innovations ``nis`` are far too large), persistently. Needs an unbraked axle and
        vx > 5 m/s."""
        if yaw is None or r_wheels is None or vx <= MIN_SPEED_MPS:
            return self._yaw_check.update(False, now)
        limit = self._yaw_limit
        disagrees_wheels = abs(yaw - r_wheels) > limit
        disagrees_model = abs(yaw - (ay or 0.0) / vx) > limit or nis > MAX_NIS
        return self._yaw_check.update(disagrees_wheels and disagrees_model, now)

    def steering_implausible(
        self,
        now: float,
        vx: float,
        swa: float | None,
        swa_rate: float | None,
        delta: float,
        yaw: float | None,
        r_filtered: float,
        ay: float | None,
        mu: float,
        judge_model: bool,
    ) -> bool:
        """The angle ``swa`` (rad at the steering wheel) does not move the way its own speed
        signal ``swa_rate`` (rad/s) says, or the car does not turn the way the road-wheel angle
        ``delta`` says while driving steadily in the linear range. ``judge_model`` False (the
        ESP intervenes, or the car slides) skips the second test."""
        d = self.diag
        suspicious = False
        if swa is not None and swa_rate is not None and self._last_swa is not None:
            t0, swa0 = self._last_swa
            step = now - t0
            if 0.0 < step < 0.1:
                # the speed signal, integrated, must move the angle by as much as it moved
                self._swa_mismatch += swa_rate * step - (swa - swa0)
                self._swa_mismatch -= self._swa_mismatch * min(1.0, STEER_LEAK_PER_S * step)
            suspicious = abs(self._swa_mismatch) > math.radians(d.steering_integral_mismatch_deg)
        if swa is not None:
            self._last_swa = (now, swa)
        steady = False
        if self._last_r is not None and now > self._last_r[0]:
            raw = (r_filtered - self._last_r[1]) / (now - self._last_r[0])
            # low-pass (0.2 s) so gyro noise does not hide a steady turn
            self._yaw_accel += (raw - self._yaw_accel) * min(1.0, (now - self._last_r[0]) / 0.2)
            steady = abs(self._yaw_accel) < math.radians(3.0)
        self._last_r = (now, r_filtered)
        linear = abs(ay or 0.0) < 0.5 * mu * GRAVITY
        if swa is not None and yaw is not None and steady and linear and vx > 10.0 and judge_model:
            r_model = desired_yaw_rate(vx, delta, self.wheelbase_m, self.understeer_gradient)
            if abs(yaw - r_model) > math.radians(d.steering_model_error_deg_s):
                suspicious = True
        return self._steer_check.update(suspicious, now)

    def master_cylinder_implausible(
        self,
        now: float,
        master_bar: float | None,
        pressures: Wheels | None,
        controlled: Flags = NO_WHEEL,
    ) -> bool:
        """True once a wheel the ESP does not control (``controlled``: last cycle's request)
        has read other than the master cylinder (by more than the mismatch, or 30 % of the
        pressure) for the plausibility time: the open inlet valve passes the driver's pressure,
        so one of the two sensors is wrong."""
        if master_bar is None or pressures is None:
            return self._master_check.update(False, now)
        allowed = max(self.diag.master_cylinder_mismatch_bar, 0.3 * master_bar)
        worst = 0.0
        for i in range(4):
            if not controlled[i]:
                worst = max(worst, abs(pressures[i] - master_bar))
        return self._master_check.update(worst > allowed, now)
