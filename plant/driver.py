"""Driver inputs over time: what the plant node takes from a scenario. Pure functions of t.

Angles here are steering-wheel angles in degrees (positive = left, counter-clockwise), as the
steering-angle sensor reports them; the plant divides by the steering ratio.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from espsim.plant.models.state import VehicleState, Wheels

Profile = Callable[[float], float]


def no_input(t: float) -> float:
    return 0.0


def road_default(t: float) -> Wheels | None:
    """The vehicle's own road friction."""
    return None


Steering = Callable[[float, VehicleState], float]
"""A closed-loop driver: steering-wheel angle (deg) from the time and the car's state."""


@dataclass(frozen=True)
class DriverInput:
    """Initial speed, steering-wheel angle, driver brake pressure and road friction over time,
    on a plane road of constant grade and bank.

    ``brake_bar`` is the master-cylinder pressure the driver applies with the pedal, bar: the
    HCU passes it to every wheel the ESP does not control.

    ``steering_wheel_deg`` is an open-loop profile of time; ``follower``, when given, steers from
    the car's state instead (a path-following driver) and takes precedence. ``throttle_pct``
    is the accelerator pedal (0…100 %); None (the default) leaves the drivetrain disengaged
    (clutch open, engine idling): no drive and no engine drag, the car coasts freely. A
    profile, even a constant 0, engages it, so lifting off brakes with the engine's drag.
    """

    name: str
    initial_speed_mps: float
    duration_s: float
    steering_wheel_deg: Profile = no_input
    brake_bar: Profile = no_input
    mu: Callable[[float], Wheels | None] = field(default=road_default)
    follower: Steering | None = None
    throttle_pct: Profile | None = None
    pedal_follower: Steering | None = None
    """A closed-loop accelerator (pedal % from the time and the car's state, e.g.
    :class:`SpeedHold`); takes precedence over ``throttle_pct`` and engages the drivetrain."""
    grade: float = 0.0
    """Road slope along the start heading (world X), rise over run; + uphill."""
    bank: float = 0.0
    """Road cross slope (world Y), rise over run; + the left side higher."""


@dataclass(frozen=True)
class Constant:
    """A constant steering-wheel angle from ``start_s`` on, deg."""

    angle_deg: float
    start_s: float = 0.0

    def __call__(self, t: float) -> float:
        return self.angle_deg if t >= self.start_s else 0.0


@dataclass(frozen=True)
class StepSteer:
    """ISO 7401 step: from 0 to ``angle_deg`` at ``rate_deg_s``, starting at ``start_s``."""

    angle_deg: float
    start_s: float = 1.0
    rate_deg_s: float = 500.0

    def __call__(self, t: float) -> float:
        if t <= self.start_s:
            return 0.0
        ramp = (t - self.start_s) * self.rate_deg_s
        return math.copysign(min(ramp, abs(self.angle_deg)), self.angle_deg)


@dataclass(frozen=True)
class SineSteer:
    """``cycles`` full sine periods of ``amplitude_deg`` at ``frequency_hz`` from ``start_s``
    (one cycle is a single lane change)."""

    amplitude_deg: float
    frequency_hz: float = 0.5
    cycles: float = 1.0
    start_s: float = 1.0

    def __call__(self, t: float) -> float:
        tau = t - self.start_s
        if tau <= 0.0 or tau >= self.cycles / self.frequency_hz:
            return 0.0
        return self.amplitude_deg * math.sin(2.0 * math.pi * self.frequency_hz * tau)


@dataclass(frozen=True)
class SineWithDwell:
    """FMVSS 126 sine with dwell: 0.7 Hz sine, held for 500 ms at its second peak.

    Starts at ``start_s`` (beginning of steer, BOS). Positive ``amplitude_deg`` steers left
    first. The steer completes (COS) at ``start_s + 1/f + dwell``.
    """

    amplitude_deg: float
    frequency_hz: float = 0.7
    dwell_s: float = 0.5
    start_s: float = 1.0

    @property
    def completion_s(self) -> float:
        """Time of the completion of steer (COS), s."""
        return self.start_s + 1.0 / self.frequency_hz + self.dwell_s

    def __call__(self, t: float) -> float:
        tau = t - self.start_s
        if tau <= 0.0:
            return 0.0
        quarter3 = 0.75 / self.frequency_hz
        if tau <= quarter3:
            phase = tau
        elif tau <= quarter3 + self.dwell_s:
            return -self.amplitude_deg
        elif tau <= 1.0 / self.frequency_hz + self.dwell_s:
            phase = tau - self.dwell_s
        else:
            return 0.0
        return self.amplitude_deg * math.sin(2.0 * math.pi * self.frequency_hz * phase)


@dataclass(frozen=True)
class SplitMu:
    """Different friction on the left and right wheels (FL, RL on the left)."""

    left: float
    right: float
    start_s: float = 0.0

    def __call__(self, t: float) -> Wheels | None:
        if t < self.start_s:
            return None
        return (self.left, self.right, self.left, self.right)


@dataclass(frozen=True)
class MuChange:
    """All wheels change from ``before`` to ``after`` friction at ``at_s``."""

    before: float
    after: float
    at_s: float

    def __call__(self, t: float) -> Wheels | None:
        mu = self.before if t < self.at_s else self.after
        return (mu, mu, mu, mu)


def pursuit_steering_deg(
    alpha: float, distance_m: float, wheelbase_m: float, steering_ratio: float, max_deg: float
) -> float:
    """Pure pursuit's steering law: road-wheel angle δ = atan(2·L·sin(α)/d) towards a point at
    angle ``alpha`` (rad, from the heading) and ``distance_m``; the steering-wheel angle
    δ × ratio (deg), limited to ±``max_deg``."""
    delta = math.atan2(2.0 * wheelbase_m * math.sin(alpha), distance_m)
    angle = math.degrees(delta) * steering_ratio
    return max(-max_deg, min(max_deg, angle))


@dataclass(frozen=True)
class PathFollower:
    """Pure-pursuit driver: steers towards the point ``preview_s`` ahead on a path y(x).

    ``path`` maps world X (m) to the desired world Y (m). Road-wheel angle
    δ = atan(2·L·sin(α)/d) with α the angle to the preview point and d its distance; the
    steering-wheel angle is δ × ratio, limited to ``max_deg``.
    """

    path: Callable[[float], float]
    wheelbase_m: float
    steering_ratio: float
    preview_s: float = 0.6
    min_preview_m: float = 5.0
    max_deg: float = 500.0

    def __call__(self, t: float, s: VehicleState) -> float:
        d = max(self.min_preview_m, s.vx * self.preview_s)
        x_ahead = s.x + d * math.cos(s.psi)
        target_y = self.path(x_ahead)
        alpha = math.atan2(target_y - s.y, x_ahead - s.x) - s.psi
        return pursuit_steering_deg(alpha, d, self.wheelbase_m, self.steering_ratio, self.max_deg)


@dataclass(frozen=True)
class CircleFollower:
    """Pure-pursuit driver on a circle of ``radius_m`` through the origin, tangent to +X and
    turning left (``sign`` +1) or right (−1): aims at the point ``preview_s`` ahead along the
    circle (any number of laps), with :class:`PathFollower`'s steering law."""

    radius_m: float
    wheelbase_m: float
    steering_ratio: float
    sign: float = 1.0
    preview_s: float = 1.0
    min_preview_m: float = 5.0
    max_deg: float = 500.0

    def __call__(self, t: float, s: VehicleState) -> float:
        radius, sign = self.radius_m, self.sign
        d = max(self.min_preview_m, abs(s.vx) * self.preview_s)
        cy = sign * radius  # the centre is at (0, cy)
        around = math.atan2(s.y - cy, s.x) + sign * d / radius
        tx, ty = radius * math.cos(around), cy + radius * math.sin(around)
        alpha = math.atan2(ty - s.y, tx - s.x) - s.psi
        distance = math.hypot(tx - s.x, ty - s.y)
        return pursuit_steering_deg(
            alpha, distance, self.wheelbase_m, self.steering_ratio, self.max_deg
        )


@dataclass
class SpeedHold:
    """A driver who holds ``speed_mps`` with the accelerator (PI on the ground speed, pedal
    0…100 %) until ``until_s``, then lifts off (pedal 0: engine drag)."""

    speed_mps: float
    until_s: float
    gain_pct_per_mps: float = 30.0
    integral_pct_per_m: float = 20.0
    _integral: float = 0.0
    _last_t: float = 0.0

    def __call__(self, t: float, s: VehicleState) -> float:
        if t >= self.until_s:
            return 0.0
        error = self.speed_mps - math.hypot(s.vx, s.vy)
        pedal = self.gain_pct_per_mps * error + self._integral
        if 0.0 < pedal < 100.0 or (pedal <= 0.0) != (error <= 0.0):  # no wind-up at the stops
            self._integral += self.integral_pct_per_m * error * max(0.0, t - self._last_t)
        self._last_t = t
        return min(100.0, max(0.0, pedal))


@dataclass
class HeldAfter:
    """A closed-loop driver who holds the steering wheel still from ``hold_s`` on (ISO 7975:
    the wheel is fixed when braking starts): before it ``follower`` steers, after it the angle
    of the last step before ``hold_s`` stays."""

    follower: Steering
    hold_s: float
    _held: float = 0.0

    def __call__(self, t: float, s: VehicleState) -> float:
        if t < self.hold_s:
            self._held = self.follower(t, s)
        return self._held
