"""``ramp-and-hold``: the steering wheel ramped to an angle and held at the friction limit
(issue 14 §3: the article car at μ 0.35, 90°). Judges the ESP at the limit: side slip bound,
a yaw moment that is not pinned at its limit while the yaw rate is on target, and how much of
the car's lateral displacement the ESP keeps."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from espsim.dbc.paramfile import non_negative, param, positive
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios.kind import Maneuver, entry_speed_mps, road_mu
from espsim.plant.driver import DriverInput, StepSteer
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.hil.scenarios.scenario import Scenario

PINNED_SHARE = 0.98
"""A yaw moment within this share of the largest the run requested counts as at its limit."""


@dataclass(frozen=True)
class RampAndHoldParams:
    angle_deg: float = param(doc="steering-wheel angle ramped to and held, deg (positive left)")
    ramp_deg_s: float = param(positive, "deg/s", "how fast the driver turns the wheel")
    start_s: float = param(non_negative, "s", "when the ramp starts")
    max_side_slip_deg: float = param(positive, "deg", "the verdict's bound on |β| (issue 14: 3)")
    exit_yaw_rate_error_deg_s: float = param(
        positive,
        "deg/s",
        "within this yaw-rate error the moment must not sit at its limit (the ESP's exit "
        "threshold)",
    )


def _driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: RampAndHoldParams = s.params
    steer = StepSteer(p.angle_deg, p.start_s, p.ramp_deg_s)
    return DriverInput(s.name, entry_speed_mps(s), s.duration_s, steer, mu=road_mu(s))


def ramp_and_hold_metrics(
    t: np.ndarray,
    y: np.ndarray,
    beta_rad: np.ndarray,
    esp_t: np.ndarray,
    moment_nm: np.ndarray,
    yaw_ref_deg_s: np.ndarray,
    imu_t: np.ndarray,
    yaw_deg_s: np.ndarray,
    start_s: float,
    exit_error_deg_s: float,
) -> dict[str, Any]:
    """|β| max after the ramp starts (truth), the lateral displacement at the end (truth, m),
    and the time the ESP's requested moment sat at its largest magnitude while the measured
    yaw rate was within ``exit_error_deg_s`` of the reference (CAN, s)."""
    after = t >= start_s
    pinned_s = 0.0
    if esp_t.size > 1 and np.abs(moment_nm).max() > 0.0:
        limit = PINNED_SHARE * np.abs(moment_nm).max()
        error = np.abs(np.interp(esp_t, imu_t, yaw_deg_s) - yaw_ref_deg_s)
        pinned = (np.abs(moment_nm) >= limit) & (error < exit_error_deg_s) & (esp_t >= start_s)
        pinned_s = float(np.count_nonzero(pinned) * np.median(np.diff(esp_t)))
    return {
        "max_side_slip_deg": float(np.degrees(np.abs(beta_rad[after]).max())),
        "lateral_displacement_m": float(abs(y[-1] - y[0])),
        "yaw_moment_pinned_s": pinned_s,
        "largest_yaw_moment_nm": float(np.abs(moment_nm).max()) if moment_nm.size else 0.0,
    }


def _evaluate(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    if truth is None:
        return {"verdict": None, "reason": "needs the plant's side slip and path"}
    p: RampAndHoldParams = s.params
    t0 = trace.start
    esp_t, moment = trace.signal("ESP_Status", "ESP_YawMomentReq")
    _, yaw_ref = trace.signal("ESP_Status", "ESP_YawRateRef")
    imu_t, yaw = trace.signal("IMU_YawRateAccel", "IMU_YawRate")
    m = ramp_and_hold_metrics(
        truth.array("t"),
        truth.array("y"),
        truth.array("beta"),
        esp_t - t0,
        moment,
        yaw_ref,
        imu_t - t0,
        yaw,
        p.start_s,
        p.exit_yaw_rate_error_deg_s,
    )
    ok = m["max_side_slip_deg"] <= p.max_side_slip_deg and m["yaw_moment_pinned_s"] == 0.0
    return {**m, "verdict": "pass" if ok and math.isfinite(m["max_side_slip_deg"]) else "fail"}


RAMP_AND_HOLD = Maneuver(
    RampAndHoldParams,
    _driver,
    _evaluate,
    "steering ramped to an angle and held at the limit: side slip, pinned yaw moment, displacement",
)
