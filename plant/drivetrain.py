"""Engine and driveline: accelerator pedal → engine torque → torque converter → wheels. Pure.

The vehicle file's ``[drivetrain]`` section (:class:`plant.vehicle.Drivetrain`) sets it up:

- **Engine speed** n (rad/s) is a state: ``engine_inertia_kgm2`` (crank, flywheel or
  flexplate and the converter's pump) spun by the engine's torque against the converter's pump
  torque, J_e·ṅ = T_e − T_p(n, ω_t), integrated linearly implicitly in n. An ideal idle
  governor holds n ≥ idle (the engine never stalls).
- **Torque converter** (:mod:`plant.converter`, no lock-up): the launch device between the
  engine and the gearbox; it slips at standstill (stall speed where T_full = T_p, torque ×
  ``converter_stall_torque_ratio``) and couples the engine to the wheels ever more tightly as
  the turbine catches up. Its turbine turns at ω_t = ω_driven × gear × final drive, where
  ω_driven is the mean of the driven axle's two wheels (open differential), and for AWD the
  torque-weighted mean of both axles' means (a planetary centre differential with a fixed split
  turns at s·ω_front + (1 − s)·ω_rear).
- **Driveline inertia**: ``driveline_inertia_kgm2`` (turbine, gearbox input and gears, taken at
  the gearbox input) turns with the driven wheels; at them it weighs J_d·ratio² (ratio = gear ×
  final drive: 0.05 kg·m² is 9 kg·m² in the sedan's first gear). The vehicle model integrates it
  with the driven wheels (:class:`plant.models.state.Driveline`): a spinning wheel also spins up
  this inertia, through the open differential, and the converter's torque falls as it does.
- **Gearbox**: an automatic with ``gear_ratios`` (first gear first). After each step it shifts
  up one gear when the engine turns faster than ``upshift_rpm`` and down one when the turbine
  turns slower than ``downshift_rpm``, at most once per ``SHIFT_INTERVAL_S`` (spinning wheels
  that slow after an upshift do not make it hunt); a shift is instant (no torque interruption)
  and the engaged gear starts as the highest that keeps the turbine above ``downshift_rpm`` at
  the initial wheel speed (first gear from standstill), the engine at that speed (or idle).
- **Full-load torque** T_full(n): from half of ``max_torque_nm`` at idle linearly up to it at
  ``max_torque_from_rpm``, then flat; at most P_max/n; faded linearly to 0 over the last 5 % below
  ``max_rpm`` (the rev limiter).
- **Drag** T_drag(n) ≤ 0 with the pedal released: 0 at idle, linearly to
  −``drag_torque_at_max_rpm_nm`` at ``max_rpm`` (continuous, so a coasting car slowing to idle
  feels no step).
- **Driver's torque** (the pedal map): T_drag + pedal/100 · (T_full − T_drag).
- **Actual torque** follows the target (the driver's torque, or less when the ESP asks for a
  reduction) with a first-order lag ``torque_lag_s``, and never exceeds T_full(n).
- **Wheels**: T_t × gear × final × efficiency into the driveline, split FWD (front 100 %), RWD
  (rear 100 %) or AWD (``awd_front_share`` front), half to each wheel of an axle (open
  differential).
"""

from __future__ import annotations

import math

from espsim.plant.converter import capacity_at_stall, converter
from espsim.plant.models.state import Driveline, Wheels
from espsim.plant.vehicle import Drivetrain as DrivetrainParams

RAD_S_PER_RPM = math.pi / 30.0
"""rad/s in one rpm."""
SHIFT_INTERVAL_S = 1.0
"""s: the gearbox shifts at most once in this time."""
LIMITER_BAND = 0.05
"""Share of ``max_rpm`` over which the full-load torque fades to 0 at the rev limiter."""


class Drivetrain:
    """The engine's state (its torque and speed) and the driveline between it and the wheels."""

    def __init__(self, params: DrivetrainParams) -> None:
        self.params = params
        self.ratios = [g * params.final_drive_ratio for g in params.gear_ratios]
        """Overall ratio (gear × final drive) of each gear."""
        self.gear = 1
        """The engaged gear, 1 = first."""
        self.ratio = self.ratios[0]
        self.wheel_gain = self.ratio * params.efficiency
        """Wheel torque (sum of all wheels) per N·m of turbine torque, in the engaged gear."""
        self.inertia = params.driveline_inertia_kgm2 * self.ratio * self.ratio
        """kg·m²: the driveline's inertia at the driven wheels in the engaged gear."""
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
        f, r = 0.5 * front, 0.5 * (1.0 - front)
        self.shares: Wheels = (f, f, r, r)
        """Each wheel's share of the driveline's torque (open differentials)."""
        self.idle = params.idle_rpm * RAD_S_PER_RPM
        self.full_from = params.max_torque_from_rpm * RAD_S_PER_RPM
        self.limit = params.max_rpm * RAD_S_PER_RPM
        self.fade_from = self.limit * (1.0 - LIMITER_BAND)
        self.max_power = params.max_power_kw * 1000.0
        self.capacity = capacity_at_stall(params.converter_k_factor)
        """C₀, N·m/(rad/s)²."""
        self.torque_nm = 0.0
        """Actual engine torque, N·m (negative: drag)."""
        self.driver_nm = 0.0
        """The driver's requested torque of the last step, N·m."""
        self.speed = self.idle
        """Engine speed, rad/s (a state)."""
        self.turbine_nm = 0.0
        """The converter's turbine torque of the last step, N·m."""
        self.pedal_pct = 0.0
        """Accelerator pedal of the last step, %."""

    # -- the engine's characteristics ------------------------------------------------------
    def driven_speed(self, omega: Wheels) -> float:
        """The driveline's wheel-side speed from the wheel spins (FL FR RL RR), rad/s."""
        s = self.front_share
        return 0.5 * (s * (omega[0] + omega[1]) + (1.0 - s) * (omega[2] + omega[3]))

    def turbine_speed(self, omega: Wheels) -> float:
        """The converter's turbine speed from the wheel spins (FL FR RL RR, rad/s) in the
        engaged gear, rad/s."""
        return self.driven_speed(omega) * self.ratio

    def engage(self, gear: int) -> None:
        """Put the gearbox in ``gear`` (1 = first)."""
        self.gear = min(max(gear, 1), len(self.ratios))
        self.ratio = ratio = self.ratios[self.gear - 1]
        self.wheel_gain = ratio * self.params.efficiency
        self.inertia = self.params.driveline_inertia_kgm2 * ratio * ratio

    def select_gear(self, omega: Wheels) -> None:
        """The gear for the wheel speeds now: the highest one that keeps the turbine above
        ``downshift_rpm`` (first gear when none does); the engine turns with the turbine (at
        least at idle)."""
        driven = self.driven_speed(omega)
        gear = 1
        for i, ratio in enumerate(self.ratios):
            if driven * ratio > self.downshift:
                gear = i + 1
        self.engage(gear)
        self.speed = max(self.idle, driven * self.ratio)

    def _shift(self, engine: float, turbine: float, dt: float) -> None:
        """One gear up or down after a step of ``dt`` s at ``engine`` and ``turbine`` speed
        (rad/s)."""
        self._since_shift += dt
        if self._since_shift < SHIFT_INTERVAL_S:
            return
        if engine > self.upshift and self.gear < len(self.ratios):
            self.engage(self.gear + 1)
            self._since_shift = 0.0
        elif turbine < self.downshift and self.gear > 1:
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
    def step(self, pedal_pct: float, reduction_pct: float, omega: Wheels, dt: float) -> Driveline:
        """Advance the engine by ``dt`` s at the wheel spins ``omega`` (rad/s); returns what
        the driveline puts on the driven wheels for the vehicle model to integrate.

        ``reduction_pct`` (0…100) is the share of a positive driver's torque the ESP asks to
        remove (0: none); drag is never reduced.
        """
        p = self.params
        speed = self.speed
        driver = self.driver_torque_nm(pedal_pct, speed)
        target = driver
        if reduction_pct > 0.0 and driver > 0.0:
            target = driver * (1.0 - 0.01 * min(100.0, reduction_pct))
        decay = math.exp(-dt / p.torque_lag_s)
        torque = target + (self.torque_nm - target) * decay
        torque = min(torque, self.full_load_nm(speed))
        turbine = self.turbine_speed(omega)
        stall, coupling = p.converter_stall_torque_ratio, p.converter_coupling_speed_ratio
        tc = converter(speed, turbine, self.capacity, stall, coupling)
        # J_e ṅ = T_e − T_p(n): linearly implicit in n; the idle governor holds n ≥ idle
        inertia = p.engine_inertia_kgm2
        speed += dt * (torque - tc.pump_nm) / (inertia + dt * tc.pump_slope)
        speed = max(speed, self.idle)
        tc = converter(speed, turbine, self.capacity, stall, coupling)
        self.torque_nm, self.driver_nm, self.speed = torque, driver, speed
        self.turbine_nm = tc.turbine_nm
        self.pedal_pct = pedal_pct
        gain = self.wheel_gain
        drive = Driveline(
            self.shares, tc.turbine_nm * gain, tc.turbine_damping * gain * self.ratio, self.inertia
        )
        self._shift(speed, turbine, dt)
        return drive
