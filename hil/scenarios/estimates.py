"""How far the ECU's reported estimates were from the plant's truth: run metrics the ECU cannot
see (issue 14 §2: side slip and vehicle speed errors)."""

from __future__ import annotations

from typing import Any

import numpy as np

from espsim.dbc.units import KPH_PER_MPS

ESTIMATE_FROM_MPS = 5.0
"""m/s: side slip is compared only while the car moves faster than this (β of a slow car is
not defined well enough to judge an estimate)."""


def estimation_errors(
    t: np.ndarray,
    speed_mps: np.ndarray,
    beta_rad: np.ndarray,
    esp_t: np.ndarray,
    esp_speed_kph: np.ndarray,
    esp_beta_deg: np.ndarray,
) -> dict[str, Any]:
    """The ECU's reported estimates (ESP_Status: side slip, vehicle speed) against the plant's
    truth at the same times: ``side_slip_error_rms_deg`` and ``side_slip_error_max_deg`` while
    the car is faster than ``ESTIMATE_FROM_MPS``, ``speed_error_max_mps`` over the whole run
    (from the first recorded true state on).
    None where there is nothing to compare."""
    if esp_t.size == 0 or t.size == 0:
        return {
            "side_slip_error_rms_deg": None,
            "side_slip_error_max_deg": None,
            "speed_error_max_mps": None,
        }
    inside = (esp_t >= t[0]) & (esp_t <= t[-1])
    at = esp_t[inside]
    true_speed = np.interp(at, t, speed_mps)
    true_beta = np.degrees(np.interp(at, t, np.unwrap(beta_rad)))
    true_beta = (true_beta + 180.0) % 360.0 - 180.0
    speed_error = np.abs(esp_speed_kph[inside] / KPH_PER_MPS - true_speed)
    moving = true_speed > ESTIMATE_FROM_MPS
    beta_error = esp_beta_deg[inside][moving] - true_beta[moving]
    beta_error = (beta_error + 180.0) % 360.0 - 180.0
    return {
        "side_slip_error_rms_deg": float(np.sqrt(np.mean(beta_error**2)))
        if beta_error.size
        else None,
        "side_slip_error_max_deg": float(np.abs(beta_error).max()) if beta_error.size else None,
        "speed_error_max_mps": float(speed_error.max()) if speed_error.size else None,
    }
