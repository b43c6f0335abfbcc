"""A small yaw-rate ECU law in plain Python (no espsim): the same code runs as an espsim
plug-in (``YawLawEcu`` in tests/support/fmu_ecus.py) and inside an FMU built with pythonfmu
(``yaw_law_fmu.py``)."""

from __future__ import annotations

WHEELBASE_M = 2.7
STEERING_RATIO = 16.0
DEADBAND_RAD_S = 0.03
GAIN_BAR_PER_RAD_S = 150.0
MAX_BAR = 60.0
MIN_SPEED_MPS = 5.0


def law(
    swa_rad: float | None, yaw_rad_s: float | None, speed_mps: float | None
) -> tuple[int, tuple[bool, bool, bool, bool], tuple[float, float, float, float], float]:
    """(state 1 Ready / 2 Intervening, controlled FL FR RL RR, targets bar, yaw-rate reference
    rad/s) from the steering-wheel angle, the yaw rate and the speed (None: not usable)."""
    if swa_rad is None or yaw_rad_s is None or speed_mps is None:
        return 1, (False, False, False, False), (0.0, 0.0, 0.0, 0.0), 0.0
    ref = speed_mps * (swa_rad / STEERING_RATIO) / WHEELBASE_M
    error = yaw_rad_s - ref
    if speed_mps < MIN_SPEED_MPS or abs(error) < DEADBAND_RAD_S:
        return 1, (False, False, False, False), (0.0, 0.0, 0.0, 0.0), ref
    bar = min(GAIN_BAR_PER_RAD_S * (abs(error) - DEADBAND_RAD_S), MAX_BAR)
    if error > 0:  # turning left more than asked: brake the front right (outer) wheel
        return 2, (False, True, False, False), (0.0, bar, 0.0, 0.0), ref
    return 2, (True, False, False, False), (bar, 0.0, 0.0, 0.0), ref
