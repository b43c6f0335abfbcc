"""``braking-in-turn`` (ISO 7975 style): a steady circle, then the driver brakes with the
steering wheel held where it was.

ISO 7975 defines the test and its measures (yaw-rate and lateral-acceleration ratios, the
heading deviation, at the characteristic time t0 + 1 s), not a pass mark; issue 14 §4 asks that
the ESP+ABS keep the yaw rate within its bound. The bounds are the reference model's
(ecu/reference.py) for the held steering, computed plant-side from the vehicle file and the
road: r_bound(v) = min(|v·δ| / (L + Kus·v²), μ·g/v) — the steady yaw rate the held steering
asks for at the speed the car has slowed to, no more than the road can carry — and
|β| ≤ atan(``SIDE_SLIP_GAIN_S2_PER_M``·μ·g). The run passes when, at t0 + ``after_s`` (ISO's
characteristic time), the true yaw rate exceeds r_bound by at most
``YAW_RATE_TOLERANCE_DEG_S``, and |β| stays within its bound from the brake until the car is
slower than ``JUDGED_ABOVE_MPS``: a car that tucks in (turns in under braking), spins, or
slides with locked wheels fails; one that runs wide (r below the bound) passes. The largest
excess over r_bound in that time is reported too (``max_yaw_rate_excess_deg_s``: the tuck-in
transient before the ESC has built its moment)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from espsim.dbc.paramfile import between, non_negative, param, positive
from espsim.dbc.units import GRAVITY, KPH_PER_MPS
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios.evaluation import value_at
from espsim.hil.scenarios.kind import Maneuver, entry_speed_mps, ramp, road_mu
from espsim.plant.driver import CircleFollower, DriverInput, HeldAfter, SpeedHold
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.hil.scenarios.scenario import Scenario

YAW_RATE_TOLERANCE_DEG_S = 4.0
"""deg/s: how far the yaw rate may exceed its bound (a yaw-rate error an ESC lets pass before
it intervenes: the sedan calibration enters at 4 deg/s)."""
SIDE_SLIP_GAIN_S2_PER_M = 0.02
"""s²/m: c in the side-slip bound atan(c·μ·g) (the sedan's and the article car's reference
calibration: 10° at μ 0.9)."""
JUDGED_ABOVE_MPS = 3.0
"""m/s: the yaw rate is judged while the car is faster than this (μ·g/v grows without bound
towards the stop)."""


def yaw_rate_bound(
    speed: np.ndarray, delta: float, wheelbase: float, kus: float, mu: float
) -> np.ndarray:
    """r_bound = min(|v·δ| / (L + Kus·v²), μ·g/v), rad/s, at each speed ``speed`` (m/s) for
    the held road-wheel angle ``delta`` (rad)."""
    v = np.maximum(speed, 1.0)
    bound: np.ndarray = np.minimum(np.abs(v * delta) / (wheelbase + kus * v * v), mu * GRAVITY / v)
    return bound


@dataclass(frozen=True)
class BrakingInTurnParams:
    radius_m: float = param(between(10.0, 1000.0), "m", "the circle (ISO 7975: 100)")
    brake_bar: float = param(positive, "bar", "the driver's master-cylinder pressure")
    brake_start_s: float = param(positive, "s", "when the driver brakes (steady on the circle)")
    brake_ramp_s: float = param(positive, "s", "time to reach the pressure")
    direction: Literal["left", "right"] = param(doc="which way the circle turns", default="left")
    preview_s: float = param(positive, "s", "the driver's preview on the circle", default=1.0)
    after_s: float = param(non_negative, "s", "when after the brake the car is judged", 1.0)
    hold_speed: bool = param(
        doc="the driver holds the entry speed with the accelerator until the brake (then lifts "
        "off); false: the car coasts on the circle",
        default=True,
    )


def _driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: BrakingInTurnParams = s.params
    sign = 1.0 if p.direction == "left" else -1.0
    follower = CircleFollower(p.radius_m, v.wheelbase_m, v.body.steering_ratio, sign, p.preview_s)
    return DriverInput(
        s.name,
        entry_speed_mps(s),
        s.duration_s,
        brake_bar=ramp(p.brake_bar, p.brake_start_s, p.brake_ramp_s),
        mu=road_mu(s),
        follower=HeldAfter(follower, p.brake_start_s),
        pedal_follower=SpeedHold(entry_speed_mps(s), p.brake_start_s) if p.hold_speed else None,
    )


def braking_in_turn(
    t: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    r: np.ndarray,
    psi: np.ndarray,
    beta: np.ndarray,
    imu_t: np.ndarray,
    yaw_rate_deg_s: np.ndarray,
    ay: np.ndarray,
    brake_start_s: float,
    after_s: float = 1.0,
    window_s: float = 0.2,
) -> dict[str, Any]:
    """ISO 7975 braking in a turn: the steady state before the brake (yaw rate and ay from the
    IMU averaged over ``window_s``; speed and the path's radius, speed over the rate of the
    course angle ψ + β, from the truth) against the car
    ``after_s`` later: yaw-rate and ay ratios, mean deceleration, and the heading deviation
    ψ(t0 + Δt) − ψ(t0) − r(t0)·Δt (positive: the car turned in more than it was turning)."""
    t0, t1 = brake_start_s, brake_start_s + after_s
    if t[-1] < t1:
        return {"reason": f"the run ended before {t1:g} s"}
    before = (imu_t >= t0 - window_s) & (imu_t < t0)
    r0 = float(yaw_rate_deg_s[before].mean())
    ay0 = float(ay[before].mean())
    r1 = value_at(imu_t, yaw_rate_deg_s, t1)
    ay1 = value_at(imu_t, ay, t1)
    speed = np.hypot(vx, vy)
    v0, v1 = value_at(t, speed, t0), value_at(t, speed, t1)
    psi0, psi1 = value_at(t, psi, t0), value_at(t, psi, t1)
    course = psi + beta
    course_rate = (value_at(t, course, t0) - value_at(t, course, t0 - window_s)) / window_s
    after = t >= t0
    return {
        "speed_at_brake_kph": v0 * KPH_PER_MPS,
        "yaw_rate_before_deg_s": r0,
        "lat_accel_before_mps2": ay0,
        "radius_before_m": v0 / abs(course_rate) if course_rate else None,
        "mean_deceleration_mps2": (v0 - v1) / after_s,
        "yaw_rate_ratio": r1 / r0 if r0 else None,
        "lat_accel_ratio": ay1 / ay0 if ay0 else None,
        "heading_deviation_deg": math.degrees(psi1 - psi0) - r0 * after_s,
        "max_side_slip_after_deg": float(np.degrees(np.abs(beta[after]).max())),
    }


def _evaluate(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    if truth is None:
        return {"verdict": None, "reason": "needs the plant's speed and heading"}
    p: BrakingInTurnParams = s.params
    imu_t, yaw = trace.signal("IMU_YawRateAccel", "IMU_YawRate")
    _, ay = trace.signal("IMU_YawRateAccel", "IMU_LatAccel")
    t, vx, vy, r, psi, beta = (truth.array(k) for k in ("t", "vx", "vy", "r", "psi", "beta"))
    result = braking_in_turn(
        t,
        vx,
        vy,
        r,
        psi,
        beta,
        imu_t - trace.start,
        yaw,
        ay,
        p.brake_start_s,
        p.after_s,
    )
    if "reason" in result:
        return {**result, "verdict": None}
    swa = truth.array("swa")
    delta = math.radians(value_at(t, swa, p.brake_start_s)) / v.body.steering_ratio
    mu = s.mu if s.mu is not None else v.road.mu
    speed = np.hypot(vx, vy)
    judged = (t >= p.brake_start_s) & (speed > JUDGED_ABOVE_MPS)
    bound = yaw_rate_bound(speed, delta, v.wheelbase_m, v.understeer_gradient, mu)
    excess = np.degrees(np.abs(r) - bound)[judged]
    t1 = p.brake_start_s + p.after_s
    r_bound, r_after = (math.degrees(value_at(t, x, t1)) for x in (bound, np.abs(r)))
    beta_bound = math.degrees(math.atan(SIDE_SLIP_GAIN_S2_PER_M * mu * GRAVITY))
    beta_max = float(np.degrees(np.abs(beta[judged]).max())) if judged.any() else 0.0
    result.update(
        yaw_rate_bound_after_deg_s=r_bound,
        yaw_rate_after_deg_s=r_after,
        max_yaw_rate_excess_deg_s=float(excess.max()) if excess.size else 0.0,
        side_slip_bound_deg=beta_bound,
        max_side_slip_braking_deg=beta_max,
    )
    good = r_after <= r_bound + YAW_RATE_TOLERANCE_DEG_S and beta_max <= beta_bound
    return {**result, "verdict": "pass" if good else "fail"}


BRAKING_IN_TURN = Maneuver(
    BrakingInTurnParams,
    _driver,
    _evaluate,
    "ISO 7975 braking in a turn: steady circle, then braking with the steering held",
)
