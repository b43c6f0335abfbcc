"""ABS: per-wheel anti-lock control in the classic Bosch build/hold/dump cycle. Pure, SI units.

In the ECU loop (``EspFunction._anti_lock``; the arbitration lets it limit the other
functions' pressures): :class:`AntiLockBraking` takes wheel speeds and a vehicle reference
speed (m/s), the master-cylinder and wheel pressures (bar) and the yaw-rate error, and returns
which wheels it controls and their target pressures (bar).

Per channel (FL, FR and one rear channel), with the wheel's circumferential acceleration
``a`` (m/s², from the speed difference over one cycle) and its slip
``λ = (v_ref − v_wheel) / max(v_ref, slip_floor_speed_mps)`` (at low speed a slip threshold
becomes a speed difference: a reference a few tenths of a m/s off does not read as deep slip
at 2 m/s), thresholds from :class:`~ecu.calibration.AntiLock`:

1. released (the driver's pressure passes): ``a < −a_thr`` with ``λ > entry_slip`` → hold;
   ``λ > λ1`` alone → dump.
2. hold: ``λ > λ1`` → dump; the wheel recovers by itself (``a > +a``) → slow build.
3. dump (outlet open, the target falls at ``dump_rate``) until ``a > −a_thr`` → hold; it
   goes on while the wheel is still deep (``λ > λ1`` and ``a < +a``).
4. hold after the dump: ``a > +A`` → fast build; once the wheel re-accelerated beyond
   ``+a`` and falls back below it → slow build; ``a < −a_thr``, or deep again → dump.
5. fast build (``fast_build_rate``) while ``a > +A``, then back to 4.
6. slow (pulsed) build (``slow_build_rate``, in proportion to speed below
   ``slow_build_full_speed_mps``) until ``a < −a_thr`` or ``λ > λ1`` → dump
   (no hold: the pressure that locks the wheel is known now); at the driver's pressure for
   ``release_after_s`` → released: the wheel no longer needs control. Entered from 4, the
   build starts with a step to ``reapply_fraction`` of the pressure the last dump started
   at (the wheel's lock pressure), so the wheel spends less time under-braked (μ 0.2: 1.13 →
   1.09 × the ideal distance, split μ 111 → 107 m).

Rear axle: select low, one channel fed by the slower rear wheel, the same target on both
(the high-μ rear keeps its lateral force; an individual rear channel would spend the same
heading budget as the front difference per newton of extra braking, see README "ABS").

Front axle: yaw-moment build-up delay (split μ). From the first front control cycle on, the
harder-braked front wheel's target is kept within an allowed difference of the other front
wheel's pressure (starting at ``yaw_initial_difference_bar``). Without the yaw-rate error it
grows at ``yaw_difference_rate_bar_per_s``. With it (the ESP passes measured − reference yaw
rate) the difference follows the heading the car will have at the stop: the heading error
integrated since the first front cycle plus the error × v/(2·a) still to come (under a
constant moment the yaw rate falls with speed; a from the reference speed, filtered). It grows
at ``yaw_feedback_rate_bar_per_s`` while that prediction is ``yaw_heading_margin_deg`` below
``yaw_heading_budget_deg`` and |error| < ``yaw_error_low_deg_s``, shrinks at that rate (not
below ``yaw_min_difference_bar``) while the prediction is beyond the budget or the car yaws
towards the harder-braked side faster than ``yaw_error_high_deg_s``, and holds between. While
the car yaws *away* from the harder-braked side faster than that, the difference works against
the error (the ESC's, braking in a turn) and is not limited. Below ``min_speed_mps`` or with
the driver off the brake every wheel is released.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from espsim.ecu.allocation import DRIVER_BRAKING_BAR, Flags, Wheels
from espsim.ecu.calibration import AntiLock

RELEASED, HOLD, DUMP, HOLD_AFTER_DUMP, FAST_BUILD, SLOW_BUILD = 0, 1, 2, 3, 4, 5
PHASE_NAMES = ("released", "hold", "dump", "hold-after-dump", "fast-build", "slow-build")

BRAKE_OFF_BAR = DRIVER_BRAKING_BAR
"""bar: a master-cylinder pressure below this is the driver off the brake (sensor noise, as
the arbitration reads it)."""
DECEL_FILTER_S = 0.2
"""s: time constant of the reference speed's derivative (the deceleration the stop is
predicted with)."""
MIN_DECEL_MPS2 = 1.0
"""m/s²: the predicted stop uses at least this deceleration (no horizon blow-up at the onset)."""
MAX_HORIZON_S = 4.0
"""s: the predicted heading looks at most this far ahead (v/(2·a), capped)."""
AT_DRIVER_BAR = 0.5
"""bar: a target this close to the master cylinder is the driver's pressure."""


class AbsCommand(NamedTuple):
    """Which wheels the ABS controls (FL FR RL RR) and their target pressures, bar (the
    master-cylinder pressure where not controlled)."""

    controlled: Flags
    targets_bar: Wheels


class WheelChannel:
    """The build/hold/dump state machine of one wheel (or of the select-low rear axle)."""

    def __init__(self, cal: AntiLock) -> None:
        self.cal = cal
        self.phase = RELEASED
        self.target = 0.0
        self.recovered = False
        self.at_driver_s = 0.0
        self.last_speed = -1.0
        """m/s, −1: no speed yet (no acceleration in the first cycle)."""
        self.acceleration = 0.0
        self.lock_bar = 0.0
        """bar: the pressure at the last dump's start (the wheel's lock pressure); 0: none yet."""

    def release(self, master_bar: float) -> None:
        self.phase = RELEASED
        self.target = master_bar
        self.recovered = False
        self.at_driver_s = 0.0
        self.lock_bar = 0.0

    def step(
        self, dt: float, speed: float, reference: float, master: float, pressure: float
    ) -> float:
        """One cycle; the target pressure (bar). ``phase`` tells whether the wheel is controlled."""
        cal = self.cal
        accel = 0.0 if self.last_speed < 0.0 else (speed - self.last_speed) / dt
        self.last_speed = speed
        self.acceleration = accel
        slip = (reference - speed) / max(reference, cal.slip_floor_speed_mps, 1e-3)
        decel_thr = -cal.decel_threshold_mps2
        phase = self.phase
        if phase == RELEASED:
            if slip > cal.slip_threshold:
                self._enter(DUMP, pressure)
            elif accel < decel_thr and slip > cal.entry_slip:
                self._enter(HOLD, pressure)
            else:
                self.target = master
        elif phase == HOLD:
            if slip > cal.slip_threshold:
                self._enter(DUMP, pressure)
            elif accel > cal.accel_threshold_mps2:
                self._enter(SLOW_BUILD, pressure)
        elif phase == HOLD_AFTER_DUMP:
            if accel > cal.strong_accel_threshold_mps2:
                self._enter(FAST_BUILD, pressure)
            elif accel > cal.accel_threshold_mps2:
                self.recovered = True
            elif self.recovered:
                self._enter(SLOW_BUILD, pressure)
            elif accel < decel_thr or (
                slip > cal.slip_threshold and accel < cal.accel_threshold_mps2
            ):
                self._enter(DUMP, pressure)
        elif phase == FAST_BUILD and accel <= cal.strong_accel_threshold_mps2:
            self.recovered = True
            self._enter(HOLD_AFTER_DUMP, pressure)
        elif phase == SLOW_BUILD and (
            slip > cal.slip_threshold or (accel < decel_thr and slip > cal.entry_slip)
        ):
            self._enter(DUMP, pressure)
        phase = self.phase
        if phase == DUMP:
            deep = (
                slip > cal.slip_threshold and accel < cal.accel_threshold_mps2
            )  # still locking: dump on
            if accel > decel_thr and not deep and self.target < pressure:
                self._enter(HOLD_AFTER_DUMP, pressure)
            else:
                self.target = max(0.0, min(self.target, pressure) - cal.dump_rate_bar_per_s * dt)
        elif phase == FAST_BUILD:
            self.target = max(self.target, pressure) + cal.fast_build_rate_bar_per_s * dt
        elif phase == SLOW_BUILD:  # slower at low speed, where an overshoot locks in a cycle
            scale = min(1.0, reference / cal.slow_build_full_speed_mps)
            self.target += cal.slow_build_rate_bar_per_s * scale * dt
        if phase != RELEASED and self.target >= master - AT_DRIVER_BAR:
            self.target = master
            self.at_driver_s += dt
            if phase == SLOW_BUILD and self.at_driver_s >= cal.release_after_s - 1e-9:
                self.release(master)
        else:
            self.at_driver_s = 0.0
        return self.target

    def _enter(self, phase: int, pressure: float) -> None:
        if phase != HOLD_AFTER_DUMP and phase != FAST_BUILD:
            self.recovered = False
        if phase == DUMP and self.phase != DUMP:
            self.lock_bar = pressure
        self.target = pressure
        if phase == SLOW_BUILD and self.phase == HOLD_AFTER_DUMP:
            # step back towards the pressure that locked the wheel, then build slowly from there
            self.target = max(pressure, self.cal.reapply_fraction * self.lock_bar)
        self.phase = phase

    @property
    def controlled(self) -> bool:
        return self.phase != RELEASED


class AntiLockBraking:
    """The ABS function: call :meth:`step` every cycle (FL FR RL RR; m/s, bar)."""

    def __init__(self, cal: AntiLock) -> None:
        self.cal = cal
        self.front_left = WheelChannel(cal)
        self.front_right = WheelChannel(cal)
        self.rear = WheelChannel(cal)
        self.yaw_allowed_bar = -1.0
        """bar: the front pressure difference allowed now; −1 while no front wheel cycles."""
        self.heading = 0.0
        """rad: the heading error built up since the front wheels started cycling."""
        self.deceleration = 0.0
        """m/s²: the reference speed's filtered fall rate."""
        self.heading_at_stop = 0.0
        """rad: the heading the car will have at the stop if it keeps its yaw-rate error."""
        self._last_reference = -1.0

    def step(
        self,
        dt: float,
        wheel_speeds_mps: Wheels,
        reference_speed_mps: float,
        master_bar: float,
        wheel_pressures_bar: Wheels,
        yaw_rate_error: float | None = None,
    ) -> AbsCommand:
        """One cycle of ``dt`` s: the wheels the ABS controls and their targets (bar).

        ``yaw_rate_error`` (rad/s, measured − the driver's reference; None: not known) lets the
        front pressure difference grow fast while the car holds its course and shrink when it
        yaws towards the harder-braked side (see the module docstring)."""
        cal = self.cal
        fl, fr, rear = self.front_left, self.front_right, self.rear
        v_fl, v_fr, v_rl, v_rr = wheel_speeds_mps
        p_fl, p_fr, p_rl, p_rr = wheel_pressures_bar
        v_rear, p_rear = (v_rl, p_rl) if v_rl <= v_rr else (v_rr, p_rr)  # select low
        if master_bar < BRAKE_OFF_BAR or reference_speed_mps < cal.min_speed_mps:
            for channel, speed in ((fl, v_fl), (fr, v_fr), (rear, v_rear)):
                channel.release(master_bar)
                channel.last_speed = speed
            self.yaw_allowed_bar = -1.0
            self.heading = self.deceleration = self.heading_at_stop = 0.0
            self._last_reference = -1.0
            m = master_bar
            return AbsCommand((False, False, False, False), (m, m, m, m))
        ref = reference_speed_mps
        if self._last_reference >= 0.0:
            decel = (self._last_reference - ref) / dt
            self.deceleration += (decel - self.deceleration) * min(1.0, dt / DECEL_FILTER_S)
        self._last_reference = ref
        t_fl = fl.step(dt, v_fl, ref, master_bar, p_fl)
        t_fr = fr.step(dt, v_fr, ref, master_bar, p_fr)
        t_rear = rear.step(dt, v_rear, ref, master_bar, p_rear)
        c_fl, c_fr = fl.controlled, fr.controlled
        if c_fl or c_fr:
            limit = True
            if self.yaw_allowed_bar < 0.0:
                self.yaw_allowed_bar = cal.yaw_initial_difference_bar
            elif yaw_rate_error is None:
                self.yaw_allowed_bar += cal.yaw_difference_rate_bar_per_s * dt
            else:
                limit = self._follow_course(dt, yaw_rate_error, ref, t_fl >= t_fr)
            allowed = self.yaw_allowed_bar if limit else master_bar
            if t_fl >= t_fr:  # only the harder-braked wheel waits for the other
                if t_fl > p_fr + allowed:
                    t_fl = max(p_fr + allowed, 0.0)
                    c_fl = t_fl < master_bar - AT_DRIVER_BAR
            elif t_fr > p_fl + allowed:
                t_fr = max(p_fl + allowed, 0.0)
                c_fr = t_fr < master_bar - AT_DRIVER_BAR
        c_rear = rear.controlled
        return AbsCommand(
            (c_fl, c_fr, c_rear, c_rear),
            (
                t_fl if c_fl else master_bar,
                t_fr if c_fr else master_bar,
                t_rear if c_rear else master_bar,
                t_rear if c_rear else master_bar,
            ),
        )

    def _follow_course(self, dt: float, error: float, speed: float, left_harder: bool) -> bool:
        """The allowed front difference from the course: the heading the car will have at the
        stop if it keeps its yaw-rate error ``error`` (rad/s) — with the yaw rate falling with
        speed under a constant moment, ψ_stop = ψ + error·v/(2·a) — against the budget.
        False: no limit this cycle (the car yaws away from the harder-braked side, so the
        difference — the ESC's, in a turn — works against the yaw error)."""
        cal = self.cal
        self.heading += error * dt
        decel = max(self.deceleration, MIN_DECEL_MPS2)
        horizon = min(speed / (2.0 * decel), MAX_HORIZON_S)
        self.heading_at_stop = self.heading + error * horizon
        sign = 1.0 if left_harder else -1.0  # braking the left harder yaws the car left (+)
        towards_stop = sign * self.heading_at_stop
        towards_rate = sign * error
        budget = math.radians(cal.yaw_heading_budget_deg)
        step = cal.yaw_feedback_rate_bar_per_s * dt
        if towards_stop > budget or towards_rate > math.radians(cal.yaw_error_high_deg_s):
            self.yaw_allowed_bar = max(cal.yaw_min_difference_bar, self.yaw_allowed_bar - step)
        elif towards_stop < budget - math.radians(cal.yaw_heading_margin_deg) and abs(
            error
        ) < math.radians(cal.yaw_error_low_deg_s):
            self.yaw_allowed_bar += step
        return towards_rate > -math.radians(cal.yaw_error_high_deg_s)
