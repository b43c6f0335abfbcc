"""The ESP function: one 10 ms cycle from decoded inputs to brake requests and status. Pure.

Inputs → vehicle speed → friction → state estimate (Kalman filter) → plausibility and DTCs →
reference → LQR yaw moment → brake allocation → rate-limited pressure requests. Time is passed
in; the node (:mod:`ecu.node`) turns frames into :class:`EspInputs` and outputs into frames.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

from mypy_extensions import mypyc_attr

from espsim.dbc.units import GRAVITY, KPH_PER_MPS
from espsim.ecu.allocation import (
    NO_WHEEL,
    ZERO4,
    Flags,
    Wheels,
    allocate,
    brake_request,
    brake_yaw_moment,
    rate_limit,
)
from espsim.ecu.calibration import Calibration
from espsim.ecu.control import YawController
from espsim.ecu.diagnostics import Debounce, DtcMemory
from espsim.ecu.estimator import Estimate, make_estimator
from espsim.ecu.gains import GainSchedule
from espsim.ecu.model import Bicycle
from espsim.ecu.reference import FrictionEstimate, ReferenceModel, Target, desired_yaw_rate
from espsim.ecu.reference_speed import ReferenceSpeed

TIME_SLACK_S = 1e-6
STEER_LEAK_PER_S = 0.05
"""1/s: how fast the angle-vs-speed mismatch of the steering sensor is forgotten."""


class EspState(enum.IntEnum):
    """Values of the ESP_State signal."""

    INIT = 0
    READY = 1
    INTERVENING = 2
    DEGRADED = 3
    FAULT = 4
    OFF = 5


class InputHealth(NamedTuple):
    """How fresh one input message is: age of its last usable frame and its timeout, s."""

    age_s: float | None
    timeout_s: float

    def lost(self, now: float, init_timeout_s: float) -> bool:
        if self.age_s is None:
            return now > init_timeout_s
        return self.age_s > self.timeout_s + TIME_SLACK_S


class EspInputs(NamedTuple):
    """One cycle's inputs; a value is None when its message is not usable this cycle."""

    steering_wheel_deg: float | None
    steering_wheel_rate_deg_s: float | None
    yaw_rate_deg_s: float | None
    lat_accel: float | None
    long_accel: float | None
    wheel_kph: tuple[float | None, float | None, float | None, float | None] | None
    pressures_bar: Wheels | None
    sas: InputHealth
    imu: InputHealth
    wss: InputHealth
    hcu: InputHealth
    master_cylinder_bar: float | None = None
    """The driver's master-cylinder pressure (HCU_MasterCylinderPressure), bar."""
    ems: InputHealth | None = None
    """The engine ECU's frames (EMS_EngineTorque); None where the ECU runs without one."""


class EspOutputs(NamedTuple):
    state: EspState
    warning_lamp: bool
    request_active: bool
    """True while the ESP controls at least one wheel."""
    pressures_bar: Wheels
    """The ESP's own pressure per wheel (what it adds for its yaw moment), bar."""
    side_slip_rad: float
    yaw_rate_ref_rad_s: float
    yaw_moment_nm: float
    speed_mps: float
    active_dtcs: int
    torque_reduction_pct: float
    controlled: Flags = NO_WHEEL
    """Per wheel: the ESP controls its valves (it brakes that wheel)."""
    targets_bar: Wheels = ZERO4
    """Per wheel: the target pressure sent to the HCU, max(master cylinder, ``pressures_bar``)
    where controlled, else 0 (the wheel gets the driver's pressure)."""


@mypyc_attr(allow_interpreted_subclasses=True)
class EspFunction:
    """The ESP algorithm with its state between cycles (filter, hysteresis, DTC memory).

    May be subclassed (also when compiled), e.g. to try a changed algorithm in the loop.
    """

    def __init__(self, calibration: Calibration, enabled: bool = True) -> None:
        cal = self.cal = calibration
        self.enabled = enabled
        self.model = Bicycle.nominal(cal.vehicle)
        self._wheelbase = cal.vehicle.wheelbase_m
        self._kus = cal.vehicle.understeer_gradient
        self.schedule = GainSchedule.build(cal.vehicle, cal.controller)
        self.estimator = make_estimator(cal.vehicle, cal.estimator)
        self.controller = YawController(cal.controller, self.schedule)
        self.reference_model = ReferenceModel(self.model, cal.reference)
        self.friction = FrictionEstimate(cal.reference)
        self.speed = ReferenceSpeed(cal.vehicle.track_width_m)
        self.dtcs = DtcMemory(cal.diagnostics.confirm_s)
        d = cal.diagnostics
        self._yaw_check = Debounce(d.yaw_plausibility_s)
        self._steer_check = Debounce(d.steering_plausibility_s)
        self._master_check = Debounce(d.master_cylinder_plausibility_s)
        self._controlled: Flags = NO_WHEEL
        """The wheels the last cycle's request put under the ESP's control."""
        self._recovered = Debounce(d.recovery_debounce_s)
        self.state = EspState.INIT if enabled else EspState.OFF
        self.requested: Wheels = ZERO4
        self._release_from: Wheels | None = None
        self._last_now: float | None = None
        self._delta = 0.0
        self._last_swa: tuple[float, float] | None = None
        self._last_r: tuple[float, float] | None = None
        self._yaw_accel = 0.0
        self._swa_mismatch = 0.0
        self.estimate = Estimate(0.0, 0.0, 0.0, 0.0, 0.0)
        self.reference: Target | None = None
        self.mu = cal.reference.mu

    # -- one cycle -------------------------------------------------------------------------
    def step(self, now: float, inp: EspInputs) -> EspOutputs:
        cal = self.cal
        dt = 0.01 if self._last_now is None else max(1e-4, now - self._last_now)
        self._last_now = now

        # 1. inputs: physical units, road-wheel angle
        if inp.steering_wheel_deg is not None:
            self._delta = math.radians(inp.steering_wheel_deg) / cal.vehicle.steering_ratio
        delta = self._delta
        yaw = None if inp.yaw_rate_deg_s is None else math.radians(inp.yaw_rate_deg_s)
        wheels = None
        if inp.wheel_kph is not None:
            wheels = tuple(None if v is None else v / KPH_PER_MPS for v in inp.wheel_kph)
        vx = self.speed.step(
            dt,
            wheels,  # type: ignore[arg-type]
            inp.pressures_bar,
            yaw,
            inp.long_accel,
            inp.lat_accel,
            delta,
            self.estimate.vy,
        )
        speed = vx or 0.0
        self.mu = mu = self.friction.update(dt, inp.lat_accel, inp.long_accel)

        # 2. state estimate, with the yaw moment the measured pressures make
        mz_brake = brake_yaw_moment(inp.pressures_bar or ZERO4, delta, cal.vehicle)
        est = self.estimator.step(dt, speed, delta, mz_brake, yaw, inp.lat_accel, mu)
        self.estimate = est

        # 3. diagnostics
        d = cal.diagnostics
        for key, health in (
            ("sas_lost", inp.sas),
            ("imu_lost", inp.imu),
            ("wss_lost", inp.wss),
            ("hcu_lost", inp.hcu),
        ):
            self.dtcs.report(key, health.lost(now, d.init_timeout_s), now)
        if inp.ems is not None:
            self.dtcs.report("ems_lost", inp.ems.lost(now, d.init_timeout_s), now)
        self.dtcs.report(
            "master_cylinder_implausible",
            self._master_cylinder_implausible(now, inp.master_cylinder_bar, inp.pressures_bar),
            now,
        )
        r_wheels = self._wheel_yaw_rate(wheels, delta, inp.pressures_bar)
        self.dtcs.report(
            "yaw_implausible",
            self._yaw_implausible(now, speed, yaw, r_wheels, inp.lat_accel, est),
            now,
        )
        self.dtcs.report(
            "steering_implausible",
            self._steering_implausible(now, speed, delta, yaw, inp, est, mu),
            now,
        )
        active_dtcs = len(self.dtcs.active())
        degraded = active_dtcs > 0

        # 4. reference and controller
        can_control = (
            self.enabled
            and not degraded
            and self.state is not EspState.INIT
            and vx is not None
            and yaw is not None
        )
        ref = self.reference_model.step(dt, max(speed, 1.0), delta, mu)
        self.reference = ref
        may_enter = self._gyro_consistent(speed, yaw, r_wheels, inp.lat_accel)
        command = self.controller.step(
            now, speed, est.vy, est.r, est.beta, ref, can_control, may_enter
        )

        # 5. state machine
        self._update_state(now, inp, degraded, command.intervening)

        # 6. allocation and pressure requests
        if self.state is EspState.DEGRADED or self.state is EspState.OFF:
            self._ramp_down(dt)
        else:
            self._release_from = None
            goal = allocate(
                command.mz,
                command.oversteer,
                delta,
                inp.long_accel or 0.0,
                inp.lat_accel or 0.0,
                mu,
                cal.vehicle,
                cal.allocation,
            )
            a = cal.allocation
            self.requested = rate_limit(
                self.requested, goal, dt, a.build_rate_bar_per_s, a.release_rate_bar_per_s
            )
        active = max(self.requested) > 0.0  # pressures are never negative
        controlled, targets = brake_request(self.requested, inp.master_cylinder_bar)
        self._controlled = controlled
        torque = 0.0
        if command.intervening:
            raw = cal.allocation.torque_reduction_per_nm * abs(command.mz)
            torque = min(100.0, round(raw / 5.0) * 5.0)
        return EspOutputs(
            state=self.state,
            warning_lamp=self.state in (EspState.DEGRADED, EspState.FAULT, EspState.OFF)
            or command.intervening,
            request_active=active,
            pressures_bar=self.requested,
            side_slip_rad=est.beta,
            yaw_rate_ref_rad_s=ref.r_ref,
            yaw_moment_nm=command.mz,
            speed_mps=speed,
            active_dtcs=active_dtcs,
            torque_reduction_pct=torque,
            controlled=controlled,
            targets_bar=targets,
        )

    # -- pieces ----------------------------------------------------------------------------
    def _update_state(self, now: float, inp: EspInputs, degraded: bool, intervening: bool) -> None:
        if not self.enabled:
            self.state = EspState.OFF
            return
        if degraded:
            self._recovered.update(False, now)
            self.state = EspState.DEGRADED
            return
        if self.state is EspState.INIT:
            healthy = all(h.age_s is not None for h in (inp.sas, inp.imu, inp.wss, inp.hcu))
            if healthy:
                self.state = EspState.READY
            return
        if self.state is EspState.DEGRADED and not self._recovered.update(True, now):
            return
        self.state = EspState.INTERVENING if intervening else EspState.READY

    def _ramp_down(self, dt: float) -> None:
        """Brake requests fall linearly to zero within ``degraded_release_s``."""
        if self._release_from is None:
            self._release_from = self.requested
        step = dt / self.cal.diagnostics.degraded_release_s
        self.requested = tuple(  # type: ignore[assignment]
            max(0.0, p - p0 * step)
            for p, p0 in zip(self.requested, self._release_from, strict=True)
        )
        self.controller.reset()

    def _master_cylinder_implausible(
        self, now: float, master_bar: float | None, pressures: Wheels | None
    ) -> bool:
        """True once a wheel the ESP does not control has read other than the master cylinder
        (by more than the mismatch, or 30 % of the pressure) for the plausibility time: the
        open inlet valve passes the driver's pressure, so one of the two sensors is wrong."""
        if master_bar is None or pressures is None:
            return self._master_check.update(False, now)
        allowed = max(self.cal.diagnostics.master_cylinder_mismatch_bar, 0.3 * master_bar)
        worst = 0.0
        for i in range(4):
            if not self._controlled[i]:
                worst = max(worst, abs(pressures[i] - master_bar))
        return self._master_check.update(worst > allowed, now)

    def _wheel_yaw_rate(
        self, wheels: tuple[float | None, ...] | None, delta: float, pressures: Wheels | None
    ) -> float | None:
        """Yaw rate from the speed difference of an unbraked axle (rear first), rad/s."""
        if wheels is None:
            return None
        t_w = self.cal.vehicle.track_width_m
        for left, right, scale in ((2, 3, 1.0), (0, 1, math.cos(delta))):
            wl, wr = wheels[left], wheels[right]
            braked = pressures is not None and max(pressures[left], pressures[right]) >= 2.0
            if wl is not None and wr is not None and not braked and scale > 0.5:
                return (wr - wl) / (t_w * scale)
        return None

    def _gyro_consistent(
        self, vx: float, yaw: float | None, r_wheels: float | None, ay: float | None
    ) -> bool:
        """The gyro agrees with the wheel speeds or with ay / vx (the ESP may start braking)."""
        if yaw is None:
            return False
        limit = math.radians(self.cal.diagnostics.yaw_plausibility_deg_s)
        if r_wheels is not None and abs(yaw - r_wheels) <= limit:
            return True
        return ay is not None and vx > 5.0 and abs(yaw - ay / vx) <= limit

    def _yaw_implausible(
        self,
        now: float,
        vx: float,
        yaw: float | None,
        r_wheels: float | None,
        ay: float | None,
        est: Estimate,
    ) -> bool:
        """The gyro disagrees with the wheel-speed yaw rate and with ay / vx (or the filter's
        innovations are far too large), persistently. Needs an unbraked axle and vx > 5 m/s."""
        if yaw is None or r_wheels is None or vx <= 5.0:
            return self._yaw_check.update(False, now)
        limit = math.radians(self.cal.diagnostics.yaw_plausibility_deg_s)
        disagrees_wheels = abs(yaw - r_wheels) > limit
        disagrees_model = abs(yaw - (ay or 0.0) / vx) > limit or est.nis > 30.0
        return self._yaw_check.update(disagrees_wheels and disagrees_model, now)

    def _steering_implausible(
        self,
        now: float,
        vx: float,
        delta: float,
        yaw: float | None,
        inp: EspInputs,
        est: Estimate,
        mu: float,
    ) -> bool:
        """The angle does not move the way its own speed signal says, or the car does not
        turn the way the angle says while driving steadily in the linear range."""
        d = self.cal.diagnostics
        swa, rate = inp.steering_wheel_deg, inp.steering_wheel_rate_deg_s
        suspicious = False
        if swa is not None and rate is not None and self._last_swa is not None:
            t0, swa0 = self._last_swa
            step = now - t0
            if 0.0 < step < 0.1:
                # the speed signal, integrated, must move the angle by as much as it moved
                self._swa_mismatch += rate * step - (swa - swa0)
                self._swa_mismatch -= self._swa_mismatch * min(1.0, STEER_LEAK_PER_S * step)
            suspicious = abs(self._swa_mismatch) > d.steering_integral_mismatch_deg
        if swa is not None:
            self._last_swa = (now, swa)
        steady = False
        r_hat = est.r
        if self._last_r is not None and now > self._last_r[0]:
            raw = (r_hat - self._last_r[1]) / (now - self._last_r[0])
            # low-pass (0.2 s) so gyro noise does not hide a steady turn
            self._yaw_accel += (raw - self._yaw_accel) * min(1.0, (now - self._last_r[0]) / 0.2)
            steady = abs(self._yaw_accel) < math.radians(3.0)
        self._last_r = (now, r_hat)
        linear = abs(inp.lat_accel or 0.0) < 0.5 * mu * GRAVITY
        if (
            swa is not None
            and yaw is not None
            and steady
            and linear
            and vx > 10.0
            and not self.controller.intervening
            and self.reference is not None
            and abs(est.beta) < self.reference.beta_max
        ):
            r_model = desired_yaw_rate(vx, delta, self._wheelbase, self._kus)  # unbounded
            if abs(yaw - r_model) > math.radians(d.steering_model_error_deg_s):
                suspicious = True
        return self._steer_check.update(suspicious, now)
