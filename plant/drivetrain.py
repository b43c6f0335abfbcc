"""Engine and driveline: accelerator pedal → engine torque → wheel torques. Pure, plain floats.

The vehicle file's ``[drivetrain]`` section (:class:`plant.vehicle.Drivetrain`) sets it up:

- **Engine speed** n (rad/s) follows the driven wheels: ω_driven × gear × final drive, where
  ω_driven is the mean of the driven axle's two wheels (open differential), and for AWD the
  torque-weighted mean of both axles' means (a planetary centre differential with a fixed split
  turns at s·ω_front + (1 − s)·ω_rear). Below idle the launch clutch slips: n is held at idle and
  the clutch passes only positive (driving) torque. Engine inertia is not modelled (the
  wheels spin up against their own inertia only).
- **Gearbox**: an automatic with ``gear_ratios`` (first gear first). After each step it shifts
  up one gear when n > ``upshift_rpm`` and down one when n < ``downshift_rpm``, at most once per
  ``SHIFT_INTERVAL_S`` (spinning wheels that slow after an upshift do not make it hunt); a shift
  is instant (no torque interruption) and the engaged gear starts as the highest that keeps
  the engine above ``downshift_rpm`` at the initial wheel speed (first gear from standstill).
- **Full-load torque** T_full(n): from half of ``max_torque_nm`` at idle linearly up to it at
  ``max_torque_from_rpm``, then flat; at most P_max/n; faded linearly to 0 over the last 5 % below
  ``max_rpm`` (the rev limiter).
- **Drag** T_drag(n) ≤ 0 with the pedal released: 0 at idle, linearly to
  −``drag_torque_at_max_rpm_nm`` at ``max_rpm`` (continuous, so a coasting car slowing to idle
  feels no step).
- **Driver's torque** (the pedal map): T_drag + pedal/100 · (T_full − T_drag).
- **Actual torque** follows the target (the driver's torque, or less when the ESP asks for a
  reduction) with a first-order lag ``torque_lag_s``, and never exceeds T_full(n).
- **Wheels**: T_engine × gear × final × efficiency, split FWD (front 100 %), RWD (rear 100 %)
  or AWD (``awd_front_share`` front), half to each wheel of an axle (open differential).
"""

from __future__ import annotations

import math

from espsim.plant.models.state import Wheels
from espsim.plant.vehicle import Drivetrain as DrivetrainParams

RAD_S_PER_RPM = math.pi / 30.0
"""rad/s in one rpm."""
SHIFT_INTERVAL_S = 1.0
"""s: the gearbox shifts at most once in this time."""
LIMITER_BAND = 0.05
"""Share of ``max_rpm`` over which the full-load torque fades to 0 at the rev limiter."""


class Drivetrain:
    """The engine's state (its torque) and the fixed driveline between it and the wheels."""

    def __init__(self, params: DrivetrainParams) -> None:
        self.params = params
        self.ratios = [g * params.final_drive_ratio for g in params.gear_ratios]
        """Overall ratio (gear × final drive) of each gear."""
        self.gear = 1
        """The engaged gear, 1 = first."""
        self.ratio = self.ratios[0]
        self.wheel_gain = self.ratio * params.efficiency
        """Wheel torque (sum of all wheels) per N·m of engine torque, in the engaged gear."""
        self._since_shift = SHIFT_INTERVAL_S
        """s since the last shift."""
        self.upshift = params.upshift_rpm * RAD_S_PER_RPM
        self.downshift = params.downshift_rpm * RAD_S_PER_RPM
        if params.layout == "FWD":
            front = 1.0
        elif params.layout == "RWD":
            front = 0.0
        else:
            share = params.awd_front_share
            front = 0.5 if share is None else share
        self.front_share = front
        self.idle = params.idle_rpm * RAD_S_PER_RPM
        self.full_from = params.max_torque_from_rpm * RAD_S_PER_RPM
        self.limit = params.max_rpm * RAD_S_PER_RPM
        self.fade_from = self.limit * (1.0 - LIMITER_BAND)
        self.max_power = params.max_power_kw * 1000.0
        self.torque_nm = 0.0
        """Actual engine torque, N·m (negative: drag)."""
        self.driver_nm = 0.0
        """The driver's requested torque of the last step, N·m."""
        self.speed = self.idle
        """Engine speed of the last step, rad/s."""
        self.pedal_pct = 0.0
        """Accelerator pedal of the last step, %."""

    # -- the engine's characteristics ------------------------------------------------------
    def driven_speed(self, omega: Wheels) -> float:
        """The driveline's wheel-side speed from the wheel spins (FL FR RL RR), rad/s."""
        s = self.front_share
        return 0.5 * (s * (omega[0] + omega[1]) + (1.0 - s) * (omega[2] + omega[3]))

    def engine_speed(self, omega: Wheels) -> float:
        """Engine speed from the wheel spins (FL FR RL RR, rad/s) in the engaged gear, at
        least idle, rad/s."""
        return max(self.idle, self.driven_speed(omega) * self.ratio)

    def engage(self, gear: int) -> None:
        """Put the gearbox in ``gear`` (1 = first)."""
        self.gear = min(max(gear, 1), len(self.ratios))
        self.ratio = self.ratios[self.gear - 1]
        self.wheel_gain = self.ratio * self.params.efficiency

    def select_gear(self, omega: Wheels) -> None:
        """The gear for the wheel speeds now: the highest one that keeps the engine above
        ``downshift_rpm`` (first gear when none does)."""
        driven = self.driven_speed(omega)
        gear = 1
        for i, ratio in enumerate(self.ratios):
            if driven * ratio > self.downshift:
                gear = i + 1
        self.engage(gear)

    def _shift(self, speed: float, dt: float) -> None:
        """One gear up or down after a step of ``dt`` s at engine ``speed`` (rad/s)."""
        self._since_shift += dt
        if self._since_shift < SHIFT_INTERVAL_S:
            return
        if speed > self.upshift and self.gear < len(self.ratios):
            self.engage(self.gear + 1)
            self._since_shift = 0.0
        elif speed < self.downshift and self.gear > 1:
            self.engage(self.gear - 1)
            self._since_shift = 0.0

    def full_load_nm(self, speed: float) -> float:
        """Full-load torque at engine speed ``speed`` (rad/s), N·m."""
        p = self.params
        if speed >= self.limit:
            return 0.0
        rise = (speed - self.idle) / (self.full_from - self.idle)
        torque = p.max_torque_nm * (0.5 + 0.5 * min(1.0, max(0.0, rise)))
        if speed > 0.0:
            torque = min(torque, self.max_power / speed)
        if speed > self.fade_from:
            torque *= (self.limit - speed) / (self.limit - self.fade_from)
        return torque

    def drag_nm(self, speed: float) -> float:
        """Engine drag with the pedal released at ``speed`` (rad/s), N·m (≤ 0)."""
        above = (speed - self.idle) / (self.limit - self.idle)
        return -self.params.drag_torque_at_max_rpm_nm * min(1.0, max(0.0, above))

    def driver_torque_nm(self, pedal_pct: float, speed: float) -> float:
        """The driver's torque: the pedal map between drag (0 %) and full load (100 %), N·m."""
        drag = self.drag_nm(speed)
        pedal = min(100.0, max(0.0, pedal_pct))
        return drag + 0.01 * pedal * (self.full_load_nm(speed) - drag)

    # -- one step ---------------------------------------------------------------------------
    def step(self, pedal_pct: float, reduction_pct: float, omega: Wheels, dt: float) -> Wheels:
        """Advance the engine by ``dt`` s; returns the drive torque per wheel, N·m.

        ``reduction_pct`` (0…100) is the share of a positive driver's torque the ESP asks to
        remove (0: none); drag is never reduced.
        """
        speed = self.engine_speed(omega)
        driver = self.driver_torque_nm(pedal_pct, speed)
        target = driver
        if reduction_pct > 0.0 and driver > 0.0:
            target = driver * (1.0 - 0.01 * min(100.0, reduction_pct))
        decay = math.exp(-dt / self.params.torque_lag_s)
        torque = target + (self.torque_nm - target) * decay
        torque = min(torque, self.full_load_nm(speed))
        self.torque_nm, self.driver_nm, self.speed = torque, driver, speed
        self.pedal_pct = pedal_pct
        drive = self.wheel_torques(torque, speed)
        self._shift(speed, dt)
        return drive

    def wheel_torques(self, engine_nm: float, speed: float) -> Wheels:
        """Drive torque per wheel (FL FR RL RR, N·m) for ``engine_nm`` at engine ``speed``:
        the slipping launch clutch (engine at idle) passes no drag."""
        if engine_nm < 0.0 and speed <= self.idle:
            engine_nm = 0.0
        total = engine_nm * self.wheel_gain
        front = 0.5 * total * self.front_share
        rear = 0.5 * total - front
        return (front, front, rear, rear)
