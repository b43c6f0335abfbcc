"""The ``launch`` manoeuvre: full throttle from standstill (or a low speed), straight ahead, on
one friction or split μ. Its parameters, its driver and its evaluation (the registry entry is
in :mod:`~espsim.hil.scenarios.maneuvers`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from espsim.dbc.paramfile import above_below, between, non_negative, param, positive
from espsim.dbc.units import KPH_PER_MPS
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios.evaluation import first_index
from espsim.hil.scenarios.kind import entry_speed_mps, ramp, road_mu
from espsim.plant.driver import DriverInput, SplitMu
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.hil.scenarios.scenario import Scenario

WHEELS = ("FL", "FR", "RL", "RR")
DRIVEN = {"FWD": ("FL", "FR"), "RWD": ("RL", "RR"), "AWD": WHEELS}


@dataclass(frozen=True)
class LaunchParams:
    throttle_pct: float = param(between(0.0, 100.0), "%", "accelerator pedal (100: full)")
    throttle_start_s: float = param(non_negative, "s", "when the driver presses the pedal")
    throttle_ramp_s: float = param(positive, "s", "time the pedal takes to get there")
    target_speed_kph: float = param(positive, "km/h", "the acceleration is also given up to it")
    mu_left: float | None = param(
        above_below(0.0, 2.0),
        "-",
        "split μ: left wheels (with mu_right; checked on loading)",
        default=None,
    )
    mu_right: float | None = param(
        above_below(0.0, 2.0), "-", "split μ: right wheels (with mu_left)", default=None
    )


def driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: LaunchParams = s.params

    throttle = ramp(p.throttle_pct, p.throttle_start_s, p.throttle_ramp_s)
    mu: Any = road_mu(s)
    if p.mu_left is not None and p.mu_right is not None:
        mu = SplitMu(p.mu_left, p.mu_right)
    return DriverInput(s.name, entry_speed_mps(s), s.duration_s, mu=mu, throttle_pct=throttle)


SLIP_SPEED_FLOOR_MPS = 0.5
"""m/s: slips divide by the car's speed, but at least this (as the plant's tires do)."""
SETTLE_S = 0.5
"""s after the throttle from which the slip is judged (issue 14 §5)."""
MAX_SLIP = 0.15
"""the driven wheels' slip allowed after ``SETTLE_S`` (the verdict)."""


def launch_metrics(
    t: np.ndarray,
    vx: np.ndarray,
    psi: np.ndarray,
    start_s: float,
    target_kph: float,
    wheel_t: np.ndarray,
    driven_kph: list[np.ndarray],
    imu_t: np.ndarray,
    yaw_rate: np.ndarray,
) -> dict[str, Any]:
    """A launch from ``start_s`` (throttle applied): the driven wheels' slip
    (ω·R − vx)/max(vx, 0.5 m/s) from their reported speeds against the true speed (max and
    mean over the wheels and the run after the start), the mean acceleration over the run and
    up to ``target_kph`` (m/s², None when not reached), the largest slip from ``SETTLE_S``
    after the start on (``driven_slip_max_after_0_5s``), the yaw-rate peak (deg/s, CAN) and the
    heading change (deg, truth)."""
    start = first_index(t >= start_s)
    if start is None:
        return {"reason": "the run ended before the throttle"}
    after = wheel_t >= start_s
    speed = np.interp(wheel_t[after], t, vx)
    slips = [
        (w[after] / KPH_PER_MPS - speed) / np.maximum(speed, SLIP_SPEED_FLOOR_MPS)
        for w in driven_kph
    ]
    slip = np.concatenate(slips) if slips else np.zeros(1)
    settled = wheel_t[after] >= start_s + SETTLE_S
    late = np.concatenate([x[settled] for x in slips]) if slips and settled.any() else None
    elapsed = float(t[-1] - t[start])
    target = target_kph / KPH_PER_MPS
    reached = first_index((t >= start_s) & (vx >= target))
    to_target = float(t[reached] - t[start]) if reached is not None else None
    gain_to_target = float(vx[reached] - vx[start]) if reached is not None else 0.0
    yaw = np.abs(yaw_rate[imu_t >= start_s])
    return {
        "driven_slip_max": float(slip.max()),
        "driven_slip_mean": float(slip.mean()),
        "driven_slip_max_after_0_5s": float(late.max()) if late is not None else None,
        "mean_acceleration_mps2": float(vx[-1] - vx[start]) / elapsed if elapsed > 0 else None,
        "time_to_target_s": to_target,
        "mean_acceleration_to_target_mps2": gain_to_target / to_target if to_target else None,
        "final_speed_kph": float(vx[-1] * KPH_PER_MPS),
        "yaw_rate_peak_deg_s": float(yaw.max()) if yaw.size else 0.0,
        "heading_change_deg": math.degrees(float(psi[-1] - psi[start])),
    }


def evaluate(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    if truth is None:
        return {"verdict": None, "reason": "needs the plant's speed"}
    p: LaunchParams = s.params
    driven = DRIVEN[v.drivetrain.layout]
    wheels = [trace.signal("WSS_WheelSpeeds", f"WSS_Speed{w}") for w in driven]
    imu_t, yaw = trace.signal("IMU_YawRateAccel", "IMU_YawRate")
    result = launch_metrics(
        truth.array("t"),
        truth.array("vx"),
        truth.array("psi"),
        p.throttle_start_s,
        p.target_speed_kph,
        wheels[0][0],
        [values for _, values in wheels],
        imu_t,
        yaw,
    )
    late = result.get("driven_slip_max_after_0_5s")
    verdict = None if late is None else ("pass" if late <= MAX_SLIP else "fail")
    return {**result, "driven_wheels": "+".join(driven), "verdict": verdict}
