"""The ESP module's 10 ms cycle, from decoded inputs to one brake and engine request. Pure.

Structured like a brake-system ECU: inputs (SI units, converted once by the node) → shared
estimators (:mod:`~espsim.ecu.estimates`: speed, friction, yaw rate and side slip) →
plausibility checks and DTCs (:mod:`~espsim.ecu.plausibility`, :mod:`~espsim.ecu.diagnostics`)
→ the functions ESC (:mod:`~espsim.ecu.esc`), ABS (:mod:`~espsim.ecu.abs`) and TCS → the
arbitration (:mod:`~espsim.ecu.arbitration`) → per-wheel valve/pressure request and engine
torque request, with the ESP state machine beside them. Time is passed in; the node
(:mod:`ecu.node`) turns frames into :class:`EspInputs` and outputs into frames.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

from mypy_extensions import mypyc_attr

from espsim.ecu.abs import AntiLockBraking
from espsim.ecu.allocation import NO_WHEEL, ZERO4, Flags, Wheels
from espsim.ecu.arbitration import NOTHING, Request, WheelWish, arbitrate
from espsim.ecu.calibration import Calibration
from espsim.ecu.diagnostics import Debounce, DtcMemory, Snapshot
from espsim.ecu.esc import StabilityControl
from espsim.ecu.estimates import Estimates, Speeds4, VehicleEstimators
from espsim.ecu.model import Bicycle
from espsim.ecu.plausibility import Plausibility
from espsim.ecu.reference import Target
from espsim.ecu.tcs import TractionControl

TIME_SLACK_S = 1e-6
STANDSTILL_MPS = 0.3
"""m/s: below this vehicle-speed estimate the car is at standstill (UDS actuator test)."""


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
    """One cycle's inputs in SI units (pressures in bar); a value is None when its message is
    not usable this cycle."""

    steering_wheel_rad: float | None
    """steering-wheel angle, rad (positive left)"""
    steering_wheel_rate_rad_s: float | None
    yaw_rate_rad_s: float | None
    lat_accel_mps2: float | None
    long_accel_mps2: float | None
    wheel_speeds_mps: Speeds4 | None
    """FL FR RL RR, m/s; one None: that wheel's speed is invalid"""
    pressures_bar: Wheels | None
    sas: InputHealth
    imu: InputHealth
    wss: InputHealth
    hcu: InputHealth
    master_cylinder_bar: float | None = None
    """The driver's master-cylinder pressure (HCU_MasterCylinderPressure), bar."""
    ems: InputHealth | None = None
    """The engine ECU's frames (EMS_EngineTorque); None where the ECU runs without one."""


class ActuatorTest(NamedTuple):
    """A workshop actuator test (UDS RoutineControl): ``pressure_bar`` on ``wheel`` (0..3,
    FL FR RL RR) until ``end_s`` (the ECU's clock, s), only at standstill."""

    wheel: int
    pressure_bar: float
    end_s: float


class EspOutputs(NamedTuple):
    state: EspState
    warning_lamp: bool
    request_active: bool
    """True while the ESP controls at least one wheel."""
    pressures_bar: Wheels
    """The ESC's own pressure per wheel (what it adds for its yaw moment), bar."""
    side_slip_rad: float
    yaw_rate_ref_rad_s: float
    yaw_moment_nm: float
    speed_mps: float
    active_dtcs: int
    torque_reduction_pct: float
    controlled: Flags = NO_WHEEL
    """Per wheel: the ECU controls its valves (ESC, ABS or TCS)."""
    targets_bar: Wheels = ZERO4
    """Per wheel: the target pressure sent to the HCU where controlled, else 0 (the wheel gets
    the driver's pressure)."""
    abs_controlled: Flags = NO_WHEEL
    """Per wheel: the ABS limits its pressure this cycle."""
    tcs_active: bool = False
    """The TCS brakes a wheel or reduces the engine torque this cycle."""
    mu: float = 0.0
    """The friction estimate."""


@mypyc_attr(allow_interpreted_subclasses=True)
class EspFunction:
    """The ESP module's algorithm with its state between cycles (estimators, functions,
    hysteresis, DTC memory).

    May be subclassed (also when compiled), e.g. to try a changed algorithm in the loop.
    """

    def __init__(self, calibration: Calibration, enabled: bool = True) -> None:
        cal = self.cal = calibration
        self.enabled = enabled
        model = Bicycle.nominal(cal.vehicle)
        self.estimators = VehicleEstimators(cal, model)
        self.esc = StabilityControl(cal, model)
        self.anti_lock = AntiLockBraking(cal.abs) if cal.abs.enabled else None
        self.traction = TractionControl(cal.tcs) if cal.tcs.enabled else None
        self.plausibility = Plausibility(cal)
        self.dtcs = DtcMemory(cal.diagnostics.confirm_s)
        self._recovered = Debounce(cal.diagnostics.recovery_debounce_s)
        self._controlled: Flags = NO_WHEEL
        """The wheels the last cycle's request controlled."""
        self._at_limit = False
        self.state = EspState.INIT if enabled else EspState.OFF
        self._last_now: float | None = None
        self._delta = 0.0
        self.reference: Target | None = None
        self.actuator_test: ActuatorTest | None = None
        """Set by the diagnostics (UDS); the step clears it when it ends or the car moves."""

    @property
    def estimate(self) -> Estimates:
        """The last cycle's estimates (vx, vy, r, β, μ)."""
        return self.estimators.last

    # -- one cycle -------------------------------------------------------------------------
    def step(self, now: float, inp: EspInputs) -> EspOutputs:
        cal = self.cal
        dt = 0.01 if self._last_now is None else max(1e-4, now - self._last_now)
        self._last_now = now

        # 1. inputs: the road-wheel angle (held while the sensor is not usable)
        if inp.steering_wheel_rad is not None:
            self._delta = inp.steering_wheel_rad / cal.vehicle.steering_ratio
        delta = self._delta
        yaw = inp.yaw_rate_rad_s
        ay, ax = inp.lat_accel_mps2, inp.long_accel_mps2
        wheels = inp.wheel_speeds_mps

        # 2. shared estimators
        est = self.estimators.step(
            dt, wheels, inp.pressures_bar, yaw, ax, ay, delta, self._at_limit
        )
        speed = est.vx or 0.0
        mu = est.mu

        # 3. plausibility and DTCs
        p = self.plausibility
        r_wheels = p.wheel_yaw_rate(wheels, delta, inp.pressures_bar)
        degraded = self._diagnose(now, inp, speed, delta, r_wheels, est)

        # 4. functions
        can_control = (
            self.enabled
            and not degraded
            and self.state is not EspState.INIT
            and est.vx is not None
            and yaw is not None
        )
        esc = self.esc.step(
            now,
            dt,
            speed,
            est.vy,
            est.r,
            est.beta,
            delta,
            ax or 0.0,
            ay or 0.0,
            mu,
            can_control,
            p.gyro_consistent(speed, yaw, r_wheels, ay),
            release=degraded or not self.enabled,
        )
        self.reference = esc.reference
        at_cg = self.estimators.speed.wheels_at_cg
        anti_lock = self._anti_lock(dt, can_control, speed, at_cg, inp)
        traction, tcs_torque = self._traction(dt, can_control, speed, at_cg, inp)

        # 5. state machine
        self._update_state(now, inp, degraded, esc.intervening)

        # 6. arbitration
        request = arbitrate(
            esc.pressures_bar,
            inp.master_cylinder_bar,
            anti_lock,
            traction,
            esc.torque_reduction_pct,
            tcs_torque,
        )
        if self.actuator_test is not None:
            request = self._actuator_test(now, speed, est.vx is not None, request)
        self._controlled = request.controlled
        tcs_active = tcs_torque > 0.0 or traction.controlled != NO_WHEEL
        self._at_limit = esc.intervening or anti_lock.controlled != NO_WHEEL or tcs_active
        return EspOutputs(
            state=self.state,
            warning_lamp=self.state in (EspState.DEGRADED, EspState.FAULT, EspState.OFF)
            or esc.intervening,
            request_active=request.controlled != NO_WHEEL,
            pressures_bar=esc.pressures_bar,
            side_slip_rad=est.beta,
            yaw_rate_ref_rad_s=esc.reference.r_ref,
            yaw_moment_nm=esc.yaw_moment_nm,
            speed_mps=speed,
            active_dtcs=len(self.dtcs.active()),
            torque_reduction_pct=request.torque_reduction_pct,
            controlled=request.controlled,
            targets_bar=request.targets_bar,
            abs_controlled=anti_lock.controlled,
            tcs_active=tcs_active,
            mu=mu,
        )

    # -- pieces ----------------------------------------------------------------------------
    def _diagnose(
        self,
        now: float,
        inp: EspInputs,
        speed: float,
        delta: float,
        r_wheels: float | None,
        est: Estimates,
    ) -> bool:
        """Report every DTC condition of this cycle (``r_wheels``: the wheel-speed yaw rate,
        rad/s); True while any DTC is active (not recording: while a test fails)."""
        d = self.cal.diagnostics
        dtcs, p = self.dtcs, self.plausibility
        # built as the tuple it is (a NamedTuple's own __new__ is interpreted)
        environment: Snapshot = tuple.__new__(
            Snapshot, (speed, inp.yaw_rate_rad_s or 0.0, inp.lat_accel_mps2 or 0.0, int(self.state))
        )
        dtcs.environment = environment
        for key, health in (
            ("sas_lost", inp.sas),
            ("imu_lost", inp.imu),
            ("wss_lost", inp.wss),
            ("hcu_lost", inp.hcu),
        ):
            dtcs.report(key, health.lost(now, d.init_timeout_s), now)
        if inp.ems is not None:
            dtcs.report("ems_lost", inp.ems.lost(now, d.init_timeout_s), now)
        dtcs.report(
            "master_cylinder_implausible",
            p.master_cylinder_implausible(
                now, inp.master_cylinder_bar, inp.pressures_bar, self._controlled
            ),
            now,
        )
        yaw, ay = inp.yaw_rate_rad_s, inp.lat_accel_mps2
        dtcs.report(
            "yaw_implausible", p.yaw_implausible(now, speed, yaw, r_wheels, ay, est.nis), now
        )
        ref = self.reference
        judge_model = not self.esc.intervening and ref is not None and abs(est.beta) < ref.beta_max
        dtcs.report(
            "steering_implausible",
            p.steering_implausible(
                now,
                speed,
                inp.steering_wheel_rad,
                inp.steering_wheel_rate_rad_s,
                delta,
                yaw,
                est.r,
                ay,
                est.mu,
                judge_model,
            ),
            now,
        )
        return dtcs.any_failing()

    def _actuator_test(self, now: float, speed: float, known: bool, request: Request) -> Request:
        """The actuator test's request in place of the functions' (its wheel only), while it
        runs and the car stands (``known``: the speed estimate exists); else it ends."""
        test = self.actuator_test
        assert test is not None
        if now >= test.end_s - TIME_SLACK_S or not known or abs(speed) >= STANDSTILL_MPS:
            self.actuator_test = None
            return request
        controlled = [False, False, False, False]
        targets = [0.0, 0.0, 0.0, 0.0]
        controlled[test.wheel] = True
        targets[test.wheel] = test.pressure_bar
        return Request(
            (controlled[0], controlled[1], controlled[2], controlled[3]),
            (targets[0], targets[1], targets[2], targets[3]),
            request.torque_reduction_pct,
        )

    def _anti_lock(
        self,
        dt: float,
        allowed: bool,
        speed: float,
        at_cg: Wheels | None,
        inp: EspInputs,
    ) -> WheelWish:
        """The ABS's wish; nothing without ABS, while not allowed, or without usable wheel
        speeds, pressures or master-cylinder reading."""
        abs_fn = self.anti_lock
        master, pressures = inp.master_cylinder_bar, inp.pressures_bar
        if abs_fn is None or not allowed or at_cg is None or master is None or pressures is None:
            return NOTHING
        yaw = inp.yaw_rate_rad_s
        ref = self.reference
        error = None if yaw is None or ref is None else yaw - ref.r_ref
        command = abs_fn.step(dt, at_cg, speed, master, pressures, error)
        return WheelWish(command.controlled, command.targets_bar)

    def _traction(
        self,
        dt: float,
        allowed: bool,
        speed: float,
        at_cg: Wheels | None,
        inp: EspInputs,
    ) -> tuple[WheelWish, float]:
        """The TCS's brake wish and torque reduction (%); nothing without TCS, while not
        allowed, or without usable wheel speeds (a missing master cylinder reads as the driver
        off the brake: the TCS then may brake a spinning wheel)."""
        tcs = self.traction
        if tcs is None or not allowed or at_cg is None:
            if tcs is not None:
                tcs.reset()
            return NOTHING, 0.0
        command = tcs.step(dt, at_cg, speed, inp.master_cylinder_bar or 0.0)
        return WheelWish(command.controlled, command.targets_bar), command.torque_reduction_pct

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
            usable = (  # this cycle: a first frame (E2E INITIAL) is seen but not yet used
                inp.steering_wheel_rad is not None
                and inp.yaw_rate_rad_s is not None
                and inp.wheel_speeds_mps is not None
                and inp.pressures_bar is not None
            )
            if healthy and usable:  # Ready only with an estimate to report
                self.state = EspState.READY
            return
        if self.state is EspState.DEGRADED and not self._recovered.update(True, now):
            return
        self.state = EspState.INTERVENING if intervening else EspState.READY
