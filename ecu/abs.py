"""ABS: per-wheel anti-lock control in the classic Bosch build/hold/dump cycle. Pure, SI units.

Not yet wired into the ECU node: :class:`AntiLockBraking` takes wheel speeds and a vehicle
reference speed (m/s), the master-cylinder and wheel pressures (bar) and returns which wheels
it controls and their target pressures (bar), the form of ``PlantSimulation.request``.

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
   ``release_after_s`` → released: the wheel no longer needs control.

Rear axle: select low, one channel fed by the slower rear wheel, the same target on both.
Front axle: yaw-moment build-up delay (split μ). From the first front control cycle on, a
front wheel's target is kept within ``yaw_initial_difference_bar`` of the other front wheel's
pressure, and that allowed difference grows at ``yaw_difference_rate_bar_per_s``: the
high-μ front wheel's pressure rises slowly, so the yaw moment builds up at a rate a driver
can follow. With the yaw-rate error given (the ESP passes measured − reference yaw rate) the
allowed difference follows the car's course instead (the error plus the heading error it has
integrated since the first front cycle over ``HEADING_TIME_S``): it grows at
``yaw_feedback_rate_bar_per_s`` while |error| < ``yaw_error_low_deg_s``, shrinks at that rate
(not below the initial difference) while the car yaws towards the harder-braked side faster
than ``yaw_error_high_deg_s``, and holds between. Below ``min_speed_mps`` or with the driver
off the brake every wheel is released.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from espsim.ecu.calibration import AntiLock

Flags4 = tuple[bool, bool, bool, bool]
Floats4 = tuple[float, float, float, float]

RELEASED, HOLD, DUMP, HOLD_AFTER_DUMP, FAST_BUILD, SLOW_BUILD = 0, 1, 2, 3, 4, 5
PHASE_NAMES = ("released", "hold", "dump", "hold-after-dump", "fast-build", "slow-build")

BRAKE_OFF_BAR = 0.5
"""bar: a master-cylinder pressure below this is the driver off the brake."""
HEADING_TIME_S = 2.0
"""s: a heading error counts in the course error as this much yaw rate per radian (1/s)."""
AT_DRIVER_BAR = 0.5
"""bar: a target this close to the master cylinder is the driver's pressure."""


class AbsCommand(NamedTuple):
    """Which wheels the ABS controls (FL FR RL RR) and their target pressures, bar (the
    master-cylinder pressure where not controlled)."""

    controlled: Flags4
    targets_bar: Floats4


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

    def release(self, master_bar: float) -> None:
        self.phase = RELEASED
        self.target = master_bar
        self.recovered = False
        self.at_driver_s = 0.0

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
        self.phase = phase
        self.target = pressure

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

    def step(
        self,
        dt: float,
        wheel_speeds_mps: Floats4,
        reference_speed_mps: float,
        master_bar: float,
        wheel_pressures_bar: Floats4,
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
            self.heading = 0.0
            m = master_bar
            return AbsCommand((False, False, False, False), (m, m, m, m))
        ref = reference_speed_mps
        t_fl = fl.step(dt, v_fl, ref, master_bar, p_fl)
        t_fr = fr.step(dt, v_fr, ref, master_bar, p_fr)
        t_rear = rear.step(dt, v_rear, ref, master_bar, p_rear)
        c_fl, c_fr = fl.controlled, fr.controlled
        if c_fl or c_fr:
            if self.yaw_allowed_bar < 0.0:
                self.yaw_allowed_bar = cal.yaw_initial_difference_bar
            elif yaw_rate_error is None:
                self.yaw_allowed_bar += cal.yaw_difference_rate_bar_per_s * dt
            else:
                # the course: the yaw rate plus the heading it has built since the first cycle
                self.heading += yaw_rate_error * dt
                course = yaw_rate_error + self.heading / HEADING_TIME_S
                towards = course if p_fl >= p_fr else -course
                fast = cal.yaw_feedback_rate_bar_per_s * dt
                if towards > math.radians(cal.yaw_error_high_deg_s):
                    self.yaw_allowed_bar = max(
                        cal.yaw_initial_difference_bar, self.yaw_allowed_bar - fast
                    )
                elif abs(course) < math.radians(cal.yaw_error_low_deg_s):
                    self.yaw_allowed_bar += fast
            allowed = self.yaw_allowed_bar
            if t_fl > p_fr + allowed:
                t_fl = max(p_fr + allowed, 0.0)
                c_fl = t_fl < master_bar - AT_DRIVER_BAR
            if t_fr > p_fl + allowed:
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
