"""Test-manoeuvre evaluations on recorded signals (numpy arrays in, metrics out). No I/O.

Steering-wheel angle in degrees (positive left), yaw rate in deg/s, accelerations in m/s²,
time in seconds — the units the CAN signals carry, so these run on logged traffic.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from espsim.dbc.units import GRAVITY, KPH_PER_MPS

FMVSS126_BOS_DEG = 5.0
FMVSS126_YAW_RATIO_1S = 0.35
FMVSS126_YAW_RATIO_175S = 0.20
FMVSS126_DISPLACEMENT_M = 1.83
FMVSS126_DISPLACEMENT_AT_S = 1.07
MIN_STEP_DEG = 1.0
"""deg: a steering step smaller than this is sensor noise, not a step."""


def value_at(t: np.ndarray, v: np.ndarray, when: float) -> float:
    """``v(t)`` at ``when``, linearly interpolated."""
    return float(np.interp(when, t, v))


def first_index(condition: np.ndarray) -> int | None:
    """The first index where ``condition`` holds; None if it never does."""
    idx = np.flatnonzero(condition)
    return int(idx[0]) if idx.size else None


def fmvss126(
    t: np.ndarray,
    swa: np.ndarray,
    yaw_rate: np.ndarray,
    ay_t: np.ndarray,
    ay: np.ndarray,
    amplitude_deg: float,
    reference_amplitude_deg: float | None,
) -> dict[str, Any]:
    """FMVSS 126 S7.11 sine-with-dwell evaluation.

    BOS: first time |SWA| reaches 5° in the initial steer direction. COS: the steering wheel
    back at zero after the second peak. Peak yaw rate: the largest yaw rate of the second
    lobe's sign after the steering changed sign. Yaw-rate ratios at COS + 1.0 s (≤ 35 %) and
    COS + 1.75 s (≤ 20 %). Lateral displacement: ay double-integrated from BOS, at BOS + 1.07 s
    (≥ 1.83 m, required when the amplitude is at least 5 A).
    """
    out: dict[str, Any] = {
        "amplitude_deg": amplitude_deg,
        "reference_amplitude_deg": reference_amplitude_deg,
    }
    i_bos = first_index(np.abs(swa) >= FMVSS126_BOS_DEG)
    if i_bos is None:
        out.update(verdict="invalid", reason="the steering never reached 5 degrees")
        return out
    direction = 1.0 if swa[i_bos] > 0 else -1.0
    bos = float(t[i_bos])
    i_peak2 = i_bos + int(np.argmin(direction * swa[i_bos:]))
    after = np.flatnonzero(direction * swa[i_peak2:] >= -0.05)
    if after.size == 0:
        out.update(verdict="invalid", reason="the steering did not return to zero")
        return out
    cos = float(t[i_peak2 + int(after[0])])
    crossing = first_index(direction * swa[i_bos:] < 0.0)
    if crossing is None:
        out.update(verdict="invalid", reason="the steering never changed sign")
        return out
    i_cross = i_bos + crossing
    window = (t >= t[i_cross]) & (t <= cos + 1.75)
    second = -direction * yaw_rate[window]
    peak = float(second.max()) if second.size else 0.0
    r1 = -direction * value_at(t, yaw_rate, cos + 1.0)
    r175 = -direction * value_at(t, yaw_rate, cos + 1.75)
    ratio1 = r1 / peak if peak > 0 else math.inf
    ratio175 = r175 / peak if peak > 0 else math.inf
    # lateral displacement: ∫∫ ay dt² from BOS, in the initial steer direction
    mask = (ay_t >= bos) & (ay_t <= bos + FMVSS126_DISPLACEMENT_AT_S + 0.05)
    tt, aa = ay_t[mask], direction * ay[mask]
    displacement = 0.0
    if tt.size > 2:
        vel = np.concatenate(([0.0], np.cumsum(0.5 * (aa[1:] + aa[:-1]) * np.diff(tt))))
        pos = np.concatenate(([0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * np.diff(tt))))
        displacement = float(np.interp(bos + FMVSS126_DISPLACEMENT_AT_S, tt, pos))
    needs_displacement = (
        reference_amplitude_deg is not None
        and amplitude_deg >= 5.0 * reference_amplitude_deg - 1e-6
    )
    stable = ratio1 <= FMVSS126_YAW_RATIO_1S and ratio175 <= FMVSS126_YAW_RATIO_175S
    responsive = (not needs_displacement) or displacement >= FMVSS126_DISPLACEMENT_M
    out.update(
        bos_s=bos,
        cos_s=cos,
        peak_yaw_rate_deg_s=peak,
        yaw_rate_ratio_1s=ratio1,
        yaw_rate_ratio_1_75s=ratio175,
        lateral_displacement_m=displacement,
        displacement_required=needs_displacement,
        verdict="pass" if stable and responsive else "fail",
    )
    return out


def reference_amplitude(
    t: np.ndarray, swa: np.ndarray, ay_t: np.ndarray, ay: np.ndarray
) -> dict[str, Any]:
    """FMVSS 126 S7.6 slowly increasing steer: the steering-wheel angle A at 0.3 g.

    A linear regression of |SWA| on |ay| between 0.1 g and 0.375 g, evaluated at 0.3 g.
    """
    swa_at = np.interp(ay_t, t, np.abs(swa))
    a = np.abs(ay)
    mask = (a >= 0.1 * GRAVITY) & (a <= 0.375 * GRAVITY)
    if mask.sum() < 10:
        return {
            "reference_amplitude_deg": None,
            "max_lat_accel_m_s2": float(a.max()),
            "reason": "lateral acceleration never covered 0.1 g to 0.375 g",
        }
    slope, intercept = np.polyfit(a[mask], swa_at[mask], 1)
    return {
        "reference_amplitude_deg": float(slope * 0.3 * GRAVITY + intercept),
        "max_lat_accel_m_s2": float(a.max()),
    }


def step_response(
    t: np.ndarray, swa: np.ndarray, yaw_rate: np.ndarray, ay_t: np.ndarray, ay: np.ndarray
) -> dict[str, Any]:
    """ISO 7401 step-steer metrics: response times (50 % steer → 90 % steady state), peak
    response time, overshoot; steady state = mean of the last second."""
    if not t.size:
        return {"reason": "no steering-angle frames"}
    final_swa = float(np.mean(swa[t >= t[-1] - 1.0]))
    i50 = first_index(np.abs(swa) >= 0.5 * abs(final_swa))
    if i50 is None or abs(final_swa) < MIN_STEP_DEG:
        return {"reason": "no steering step"}
    t50 = float(t[i50])

    def metrics(tt: np.ndarray, v: np.ndarray, name: str) -> dict[str, float]:
        steady = float(np.mean(v[tt >= tt[-1] - 1.0]))
        sign = 1.0 if steady >= 0 else -1.0
        after = tt >= t50
        i90 = first_index(after & (sign * v >= 0.9 * abs(steady)))
        ipk = int(np.argmax(np.where(after, sign * v, -np.inf)))
        return {
            f"{name}_steady": steady,
            f"{name}_response_time_s": float(tt[i90]) - t50 if i90 is not None else math.nan,
            f"{name}_peak_response_time_s": float(tt[ipk]) - t50,
            f"{name}_overshoot_pct": (sign * float(v[ipk]) / abs(steady) - 1.0) * 100.0
            if steady
            else math.nan,
        }

    return {
        "steering_deg": final_swa,
        **metrics(t, yaw_rate, "yaw_rate"),
        **metrics(ay_t, ay, "lat_accel"),
    }


def lane_keeping(
    x: np.ndarray,
    y: np.ndarray,
    centre: np.ndarray,
    half_width: np.ndarray,
    vehicle_half_width: float,
    end_x: float,
) -> dict[str, Any]:
    """Double lane change: how far the car's sides leave the cone lanes (positive = outside)."""
    error = np.abs(y - centre) + vehicle_half_width - half_width
    inside = half_width > 0
    if not x.size or x.max() < end_x:
        reached = float(x.max()) if x.size else 0.0
        return {
            "verdict": "invalid",
            "reason": f"the car did not pass the last lane (it reached x = {reached:.1f} m)",
        }
    worst = float(error[inside].max())
    return {
        "max_lane_excursion_m": worst,
        "max_lateral_error_m": float(np.abs(y - centre)[inside].max()) if inside.any() else 0.0,
        "verdict": "pass" if worst <= 0.0 else "fail",
    }


STOPPED_BELOW_MPS = 0.1
"""m/s: a car slower than this over the ground, in any direction, and ..."""
STOPPED_YAW_BELOW_RAD_S = 0.02
"""rad/s: ... turning slower than this (≈ 1.1 °/s) has stopped."""


def _stopped(vx: np.ndarray, vy: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Where the car is at rest: ground speed and yaw rate both near zero."""
    stopped: np.ndarray = (np.hypot(vx, vy) < STOPPED_BELOW_MPS) & (
        np.abs(r) < STOPPED_YAW_BELOW_RAD_S
    )
    return stopped


def _path_length(x: np.ndarray, y: np.ndarray) -> float:
    """Distance travelled along the path, m."""
    return float(np.hypot(np.diff(x), np.diff(y)).sum())


def split_mu_braking(
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    psi: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    r: np.ndarray,
) -> dict[str, Any]:
    """Split-μ straight-line braking: stopping time (s of the run), distance travelled (m,
    along the path, also when the car spins), heading and lateral deviation at the stop."""
    stop = first_index(_stopped(vx, vy, r))
    end = stop if stop is not None else len(t) - 1
    return {
        "stopped": stop is not None,
        "stopping_time_s": float(t[end]) if stop is not None else None,
        "stopping_distance_m": _path_length(x[: end + 1], y[: end + 1]),
        "max_heading_deviation_deg": float(np.degrees(np.abs(psi[: end + 1]).max())),
        "lateral_deviation_m": float(y[end] - y[0]),
    }


LOCKED_BELOW_KPH = 0.5
"""km/h: a wheel that reports less than this while the car still moves is locked."""
MOVING_ABOVE_MPS = 0.5
"""m/s: the car still moves (a wheel at rest then is locked, not parked)."""
SLIP_LIMIT = 0.3
"""a wheel beyond this longitudinal slip (reported speed against the true ground speed) is
deep in the slide (issue 14 §4)."""
SLIP_FROM_S = 0.3
"""s after the brake start from which slip is judged (the first ABS cycle may lock briefly)."""


def straight_braking(
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    r: np.ndarray,
    brake_start_s: float,
    wheel_t: np.ndarray,
    wheel_kph: list[np.ndarray],
) -> dict[str, Any]:
    """Straight-line braking from ``brake_start_s``: stopping time (s from the brake start),
    distance (m), mean deceleration (m/s²), each wheel's time locked (s, from its
    reported wheel speed while the car moved; FL FR RL RR), and ``over_slip_s``: how long any
    wheel was beyond ``SLIP_LIMIT`` slip from ``SLIP_FROM_S`` after the brake start on."""
    start = first_index(t >= brake_start_s)
    if start is None:
        return {"stopped": False, "reason": "the run ended before the brake"}
    stop = first_index((t > t[start]) & _stopped(vx, vy, r))
    end = stop if stop is not None else len(t) - 1
    elapsed = float(t[end] - t[start])
    ground = np.interp(wheel_t, t, np.hypot(vx, vy))
    moving = ground > MOVING_ABOVE_MPS
    judged = moving & (wheel_t >= brake_start_s + SLIP_FROM_S)
    speed = np.maximum(ground, MOVING_ABOVE_MPS)
    deep = np.zeros(wheel_t.shape, dtype=bool)
    for w in wheel_kph:
        deep |= (speed - w / KPH_PER_MPS) / speed > SLIP_LIMIT
    cycle = float(np.median(np.diff(wheel_t))) if wheel_t.size > 1 else 0.0
    locked = {
        f"locked_{name}_s": float(np.count_nonzero(moving & (w < LOCKED_BELOW_KPH)) * cycle)
        for name, w in zip(("fl", "fr", "rl", "rr"), wheel_kph, strict=True)
    }
    return {
        "stopped": stop is not None,
        "stopping_time_s": elapsed if stop is not None else None,
        "stopping_distance_m": _path_length(x[start : end + 1], y[start : end + 1]),
        "mean_deceleration_mps2": (
            float(np.hypot(vx[start], vy[start]) - np.hypot(vx[end], vy[end])) / elapsed
            if elapsed > 0
            else None
        ),
        "speed_at_brake_kph": float(vx[start] * KPH_PER_MPS),
        "over_slip_s": float(np.count_nonzero(judged & deep) * cycle),
        **locked,
    }


def mu_jump(
    t: np.ndarray,
    side_slip_rad: np.ndarray,
    imu_t: np.ndarray,
    yaw_rate: np.ndarray,
    ay: np.ndarray,
    at_s: float,
    window_s: float = 0.5,
) -> dict[str, Any]:
    """The road friction changes at ``at_s``: yaw rate (deg/s) and ay (m/s²) over ``window_s``
    before it (CAN), their peaks after it, and the side slip (deg, truth) before it against the
    largest after it."""
    before = (imu_t >= at_s - window_s) & (imu_t < at_s)
    after = imu_t >= at_s
    if not before.any() or not after.any():
        return {"reason": "the run does not span the friction change"}
    truth_after = t >= at_s
    truth_before = (t >= at_s - window_s) & (t < at_s)
    return {
        "side_slip_before_deg": float(np.degrees(np.abs(side_slip_rad[truth_before]).mean())),
        "yaw_rate_before_deg_s": float(yaw_rate[before].mean()),
        "yaw_rate_peak_after_deg_s": float(yaw_rate[after][np.abs(yaw_rate[after]).argmax()]),
        "lat_accel_before_mps2": float(ay[before].mean()),
        "lat_accel_end_mps2": float(ay[-max(1, int(before.sum())) :].mean()),
        "max_side_slip_after_deg": float(np.degrees(np.abs(side_slip_rad[truth_after]).max())),
    }
