"""TCS: traction control on the driven wheels, engine torque and brake. Pure, SI units.

Called by ``ecu/esp.py`` (``_traction``): :class:`TractionControl` takes the wheel speeds at
the CG and the vehicle reference speed (m/s) and the master-cylinder pressure (bar) and returns
which wheels it brakes, their target pressures (bar) and the share of the driver's engine
torque to remove (%, ``ESP_EngineRequest.EngReq_TorqueReduction``).

A driven wheel's slip is ``λ = (v_wheel − v_ref) / max(v_ref, v_min)``: finite at a launch from
standstill. Below ``brake_max_speed_mps`` ``v_ref`` is at most the undriven wheels' mean: the
ECU's reference speed trusts no wheel while (and 0.5 s after) the TCS brakes and drifts up on
the accelerometer (0.12 m/s against 0.08 true in the μ 0.2 launch), which read as negative slip
and gave all the torque back. The brake compares the wheels of an axle over
``max(v_ref, brake_min_reference_speed_mps)``. Thresholds and gains from
:class:`~ecu.calibration.Traction`.

The wheel speeds are tracked first (:class:`SpeedTracker`, critically damped alpha-beta
filters: the driven wheels over ``wheel_speed_filter_s``, the undriven wheels' mean, the
reference, over ``free_speed_filter_s``): the sensors' 0.1 km/h noise is 0.05 slip at 0.6 m/s,
and the fast cut and the brake's entry took it for spin (issue 14 §5, branch tcs4).

- **Engine**: a PI controller on the driven wheels' mean slip against a target that starts
  at ``target_slip`` (below a slippery tire's peak: past it the wheel spins up within a cycle)
  and grows with the car's acceleration, a measure of the grip (``target_slip_per_mps2`` × the
  reference speed's filtered derivative, at most ``max_target_slip``); the integrator never
  goes below 0, so the reduction falls back to nothing once the wheels grip. The PI sees the
  mean slip low-passed over ``engine_slip_filter_s`` and gives torque back at
  ``engine_release_share`` of its rate (at its full rate while a wheel is braked); a brake
  target (with the HCU model: the built pressure) above ``engine_brake_limit_bar`` counts as
  slip error too (split μ: the differential
  would pass the gripping wheel more than it holds).
  Fast cut: while the mean slip exceeds ``fast_cut_slip`` the integrator is raised to the
  proportional cut, so a large spin removes torque at once and the cut stays when the slip
  falls (the integrator then gives it back at its own rate). A wheel the brake controls counts
  in the mean at most at its partner's slip plus the brake's target difference: its excess is
  the brake's job (split μ), not the engine's, and a braked wheel below the car counts as 0.
- **Brake** (one driven wheel spinning, the other gripping: split μ): per driven axle, a wheel
  whose slip exceeds its partner's and the vehicle's by ``brake_entry_slip_difference`` is
  braked by a PI controller on ``λ_wheel − λ_partner`` against
  ``brake_target_slip_difference``, so the open differential passes the torque the spinning
  wheel cannot to the gripping one (and the engine is not pulled into the limiter), and on its
  own slip against ``brake_target_slip`` (the larger error counts: held only next to a
  gripping wheel that slips 3 %, an ice tire sits past its peak and runs away); the
  integrator releases at ``brake_release_share`` of its build rate (at its full rate while
  the car accelerates less than ``brake_stall_acceleration_mps2``: the brake then only eats
  the drive torque). Anti-windup against the HCU: the channel models the wheel's pressure
  from its targets at ``brake_build_rate_bar_per_s`` / ``brake_dump_rate_bar_per_s`` and its
  integrator runs no further ahead of it than one cycle's build; the engine's brake limit
  compares this built pressure, not the target running ahead of it. The wheel
  is released when the controller's pressure is back at 0; no brake above
  ``brake_max_speed_mps``.

- **Axle brake**: while the engine's cut is at ``max_reduction_pct`` and the mean slip is above
  ``axle_brake_slip`` (a torque converter's creep torque can hold a spin on ice), both driven
  wheels are braked alike by a PI (``axle_brake_gain_bar``, ``axle_brake_integral_bar_per_s``;
  0: off) that releases at its full rate.

Everything is released while the driver brakes (master cylinder above ``driver_brake_bar``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from espsim.ecu.allocation import Flags, Wheels
from espsim.ecu.calibration import Traction

UNDRIVEN: dict[str, tuple[int, ...]] = {"front": (2, 3), "rear": (0, 1), "all": ()}
"""The undriven wheels per ``Traction.driven_axle`` (they roll with the car)."""

AXLES: dict[str, tuple[tuple[int, int], ...]] = {
    "front": ((0, 1),),
    "rear": ((2, 3),),
    "all": ((0, 1), (2, 3)),
}
"""The driven axles' wheel pairs (indexes into FL FR RL RR) per ``Traction.driven_axle``."""


class TcsCommand(NamedTuple):
    """Which wheels the TCS brakes (FL FR RL RR), their target pressures (bar; the
    master-cylinder pressure where not controlled) and the torque reduction (% of the
    driver's torque, 0: none)."""

    controlled: Flags
    targets_bar: Wheels
    torque_reduction_pct: float


class SpeedTracker:
    """A critically damped alpha-beta (g-h) tracker of one speed (m/s) and its rate (m/s²):
    white sensor noise is smoothed without the lag a low-pass has on a ramp (a launching
    car, a wheel spinning up). ``time_constant_s`` is 1/ω of the tracker (0: the raw
    speed passes)."""

    def __init__(self, time_constant_s: float) -> None:
        self.time_constant_s = time_constant_s
        self.speed = 0.0
        """m/s: the tracked speed."""
        self.rate = 0.0
        """m/s²: the tracked rate of change."""
        self.started = False
        self._dt = -1.0
        self._g = 1.0
        self._h = 0.0

    def reset(self) -> None:
        self.started = False
        self.rate = 0.0

    def update(self, dt: float, measured: float) -> float:
        """The tracked speed after the measurement ``measured`` (m/s), ``dt`` s after the
        previous one."""
        tau = self.time_constant_s
        if tau <= 0.0:
            self.speed = measured
            return measured
        if not self.started:
            self.started = True
            self.speed = measured
            self.rate = 0.0
            return measured
        if dt != self._dt:  # g = 1 − θ², h = (1 − θ)², θ = e^(−dt/τ) (fading memory)
            theta = math.exp(-dt / tau)
            self._dt = dt
            self._g = 1.0 - theta * theta
            self._h = (1.0 - theta) * (1.0 - theta)
        predicted = self.speed + self.rate * dt
        residual = measured - predicted
        self.speed = predicted + self._g * residual
        self.rate += self._h * residual / dt
        return self.speed


class BrakeChannel:
    """The brake-slip controller of one driven wheel against the other wheel of its axle."""

    def __init__(self, cal: Traction) -> None:
        self.cal = cal
        self.active = False
        self.integral = 0.0
        """bar: the integrator of the PI controller."""
        self.target = 0.0
        """bar: the target pressure of the last cycle (0 while released)."""
        self.pressure = 0.0
        """bar: the wheel's pressure as the HCU's build and dump rates let it follow the
        targets (a model; 0 while released or without ``brake_build_rate_bar_per_s``)."""

    def release(self) -> None:
        self.active = False
        self.integral = 0.0
        self.target = 0.0
        self.pressure = 0.0

    def step(
        self,
        dt: float,
        slip: float,
        partner_slip: float,
        partner_braked: bool,
        accelerating: bool = True,
    ) -> float:
        """One cycle; the target pressure (bar), 0 while the wheel is not braked. A wheel
        whose partner is braked is not (one spinning wheel per axle). ``accelerating``: the
        car gains speed (the gripping wheel drives it)."""
        cal = self.cal
        difference = slip - partner_slip
        if not self.active:
            entry = cal.brake_entry_slip_difference
            if partner_braked or difference <= entry or slip <= entry:
                return 0.0
            self.active = True
            self.integral = 0.0
        error = difference - cal.brake_target_slip_difference
        own = slip - cal.brake_target_slip
        rate = cal.brake_integral_bar_per_s
        stalled = False
        if cal.brake_target_slip > 0.0:
            # its own slip too: next to a gripping wheel that slips a few %, an ice tire held
            # by the difference alone would sit past its peak, where it runs away
            error = max(error, own)
            # below its targets while the car does not accelerate: the brake only eats the
            # drive torque (uniform low μ), so it is released at its full rate
            stalled = error < 0.0 and not accelerating
        if error < 0.0 and not stalled:
            rate *= cal.brake_release_share
        limit = cal.max_brake_bar
        integral = self.integral + rate * error * dt
        build = cal.brake_build_rate_bar_per_s * dt
        if build > 0.0 and error > 0.0:
            # anti-windup against the HCU's build rate: the integrator runs no further ahead
            # of the pressure the valves can have built by the next cycle
            integral = min(integral, max(self.integral, self.pressure + build))
        integral = min(limit, max(0.0, integral))
        self.integral = integral
        target = min(limit, max(0.0, cal.brake_gain_bar * error + integral))
        if target <= 0.0 and integral <= 0.0:
            self.release()
            return 0.0
        self.target = target
        if build > 0.0:
            dump = cal.brake_dump_rate_bar_per_s * dt
            self.pressure += min(build, max(-dump, target - self.pressure))
        return target


class TractionControl:
    """The TCS function: call :meth:`step` every cycle (FL FR RL RR; m/s, bar)."""

    def __init__(self, cal: Traction) -> None:
        self.cal = cal
        self.axles = AXLES[cal.driven_axle]
        self.undriven = UNDRIVEN[cal.driven_axle]
        self.channels = [BrakeChannel(cal) for _ in range(4)]
        self.integral = 0.0
        """%: the engine controller's integrator."""
        self.axle_integral = 0.0
        """bar: the axle brake's integrator."""
        self.filtered_slip = 0.0
        """The engine PI's low-passed mean slip, −."""
        self.axle_bar = 0.0
        """bar: the axle brake's pressure of the last cycle (0: released)."""
        pairs = [w for pair in self.axles for w in pair]
        self.driven: Flags = (0 in pairs, 1 in pairs, 2 in pairs, 3 in pairs)
        """The driven wheels (FL FR RL RR)."""
        self.reduction_pct = 0.0
        """%: the torque reduction of the last cycle."""
        self.slips: Wheels = (0.0, 0.0, 0.0, 0.0)
        """The wheels' slips of the last cycle, −."""
        self.engine_slip = 0.0
        """The mean driven slip the engine controller saw in the last cycle, −."""
        self.reference = 0.0
        """m/s: the speed the slips were taken against in the last cycle."""
        self.last_reference = -1.0
        """m/s: the reference speed of the last cycle (−1: none yet)."""
        self.acceleration = 0.0
        """m/s²: the reference speed's derivative, low-pass filtered (≥ 0 used)."""
        self.target_slip = cal.target_slip
        """The engine controller's slip target of the last cycle, −."""
        self.wheel_trackers = [SpeedTracker(cal.wheel_speed_filter_s) for _ in range(4)]
        """The driven wheels' speed trackers (FL FR RL RR; the undriven ones unused)."""
        self.free_tracker = SpeedTracker(cal.free_speed_filter_s)
        """The undriven wheels' mean speed tracker."""

    def reset(self) -> None:
        """Release every wheel and give the driver's torque back."""
        for channel in self.channels:
            channel.release()
        self.integral = self.axle_integral = self.axle_bar = 0.0
        self.reduction_pct = 0.0

    def step(
        self,
        dt: float,
        wheel_speeds_mps: Wheels,
        reference_speed_mps: float,
        master_cylinder_bar: float,
    ) -> TcsCommand:
        """One cycle of ``dt`` s: the wheels the TCS brakes, their targets (bar) and the torque
        reduction (%)."""
        cal = self.cal
        v_ref = reference_speed_mps
        undriven = self.undriven
        if undriven:
            free = self.free_tracker.update(
                dt, sum(wheel_speeds_mps[i] for i in undriven) / len(undriven)
            )
            if v_ref <= cal.brake_max_speed_mps:
                # the reference speed drifts up while the TCS brakes (it then trusts no
                # wheel): the undriven wheels roll with the car (the brake works only here)
                v_ref = min(v_ref, free)
        trackers = self.wheel_trackers
        driven = self.driven
        wheel_speeds_mps = (
            trackers[0].update(dt, wheel_speeds_mps[0]) if driven[0] else wheel_speeds_mps[0],
            trackers[1].update(dt, wheel_speeds_mps[1]) if driven[1] else wheel_speeds_mps[1],
            trackers[2].update(dt, wheel_speeds_mps[2]) if driven[2] else wheel_speeds_mps[2],
            trackers[3].update(dt, wheel_speeds_mps[3]) if driven[3] else wheel_speeds_mps[3],
        )
        self.reference = v_ref
        if self.last_reference >= 0.0:
            rate = (v_ref - self.last_reference) / dt
            weight = min(1.0, dt / cal.acceleration_filter_s)
            self.acceleration += (rate - self.acceleration) * weight
        self.last_reference = v_ref
        scale = 1.0 / max(v_ref, cal.min_reference_speed_mps)
        v_fl, v_fr, v_rl, v_rr = wheel_speeds_mps
        slips = [(v_fl - v_ref) * scale, (v_fr - v_ref) * scale]
        slips += [(v_rl - v_ref) * scale, (v_rr - v_ref) * scale]
        self.slips = (slips[0], slips[1], slips[2], slips[3])
        # the brake compares the wheels of an axle over a larger floor: near standstill a few
        # cm/s between two spinning wheels are noise, not split friction
        brake_scale = 1.0 / max(v_ref, cal.brake_min_reference_speed_mps)
        brake_slips = [(v - v_ref) * brake_scale for v in wheel_speeds_mps]
        master = master_cylinder_bar
        if master > cal.driver_brake_bar:
            self.reset()
            return TcsCommand((False, False, False, False), (master, master, master, master), 0.0)
        channels = self.channels
        targets = [0.0, 0.0, 0.0, 0.0]
        brake_allowed = v_ref <= cal.brake_max_speed_mps
        accelerating = self.acceleration > cal.brake_stall_acceleration_mps2
        counted = 0.0  # the driven slips as the engine controller sees them, summed
        for left, right in self.axles:
            for wheel, other_wheel in ((left, right), (right, left)):
                channel = channels[wheel]
                other = channels[other_wheel]
                if brake_allowed:
                    targets[wheel] = channel.step(
                        dt, brake_slips[wheel], brake_slips[other_wheel], other.active, accelerating
                    )
                elif channel.active:
                    channel.release()
                slip = slips[wheel]
                if channel.active:
                    slip = min(slip, slips[other_wheel] + cal.brake_target_slip_difference)
                counted += max(0.0, slip) if channel.active else slip  # braked: no torque back
        mean = counted / (2.0 * len(self.axles))
        self.engine_slip = mean
        braking = any(channel.active for channel in channels)
        brake_bar = max(targets)
        if cal.brake_build_rate_bar_per_s > 0.0:
            # the pressure the valves have built, not the target running ahead of it: the
            # engine keeps the gripping wheel's torque while the brake is still building
            brake_bar = max(channel.pressure for channel in channels)
        self.reduction_pct = self._engine(dt, mean, braking, brake_bar)
        axle = self._axle_brake(dt, mean) if brake_allowed else self._axle_release()
        if axle > 0.0:
            for left, right in self.axles:
                targets[left] = max(targets[left], axle)
                targets[right] = max(targets[right], axle)
        c = (channels[0].active, channels[1].active, channels[2].active, channels[3].active)
        if axle > 0.0:
            driven = self.driven
            c = (c[0] or driven[0], c[1] or driven[1], c[2] or driven[2], c[3] or driven[3])
        return TcsCommand(
            c,
            (
                targets[0] if c[0] else master,
                targets[1] if c[1] else master,
                targets[2] if c[2] else master,
                targets[3] if c[3] else master,
            ),
            self.reduction_pct,
        )

    def _engine(self, dt: float, mean_slip: float, braking: bool, brake_bar: float) -> float:
        """The engine controller's torque reduction (%) for the mean driven slip."""
        cal = self.cal
        limit = cal.max_reduction_pct
        target = cal.target_slip + cal.target_slip_per_mps2 * max(0.0, self.acceleration)
        self.target_slip = target = min(target, cal.max_target_slip)
        slip = mean_slip
        if cal.engine_slip_filter_s > 0.0:
            weight = min(1.0, dt / cal.engine_slip_filter_s)
            self.filtered_slip = slip = (
                self.filtered_slip + (mean_slip - self.filtered_slip) * weight
            )
        error = slip - target
        if brake_bar > cal.engine_brake_limit_bar:
            error = max(error, (brake_bar - cal.engine_brake_limit_bar) / cal.max_brake_bar)
        proportional = cal.engine_gain_pct * error
        rate = cal.engine_integral_pct_per_s
        if error < 0.0 and not braking:  # the brake holds a single spinning wheel (split μ)
            rate *= cal.engine_release_share
        integral = self.integral + rate * error * dt
        if mean_slip > cal.fast_cut_slip:
            integral = max(integral, proportional)
        integral = min(limit, max(0.0, integral))
        self.integral = integral
        return min(limit, max(0.0, proportional + integral))

    def _axle_brake(self, dt: float, mean_slip: float) -> float:
        """The axle brake's pressure on every driven wheel (bar; 0: released): a PI on the mean
        slip above ``axle_brake_slip`` that builds only while the engine's cut is at its limit
        (the converter's creep torque can hold a spin on ice) and releases at its full rate
        (held on, it would eat the creep torque and stop the car)."""
        cal = self.cal
        error = mean_slip - cal.axle_brake_slip
        rate = cal.axle_brake_integral_bar_per_s
        if error >= 0.0 and self.reduction_pct < cal.max_reduction_pct:
            rate = 0.0  # the engine still has authority
        integral = min(cal.max_brake_bar, max(0.0, self.axle_integral + rate * error * dt))
        self.axle_integral = integral
        if integral <= 0.0:
            self.axle_bar = 0.0
            return 0.0
        self.axle_bar = min(cal.max_brake_bar, max(0.0, cal.axle_brake_gain_bar * error + integral))
        return self.axle_bar

    def _axle_release(self) -> float:
        self.axle_integral = self.axle_bar = 0.0
        return 0.0

    @property
    def engine_active(self) -> bool:
        """True while the TCS asks the engine for a reduction."""
        return self.reduction_pct > 0.0
