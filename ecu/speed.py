"""Vehicle speed from the four wheel speeds and the longitudinal acceleration.

Each wheel speed is moved to the CG (:func:`wheel_speeds_at_cg`: a front wheel rolls along its
heading, so its speed projected onto the body x axis is v_wheel·cos δ; then yaw rate × half
track). Wheels with
brake pressure are left out, and the median of the others resists one spinning wheel. With every
wheel braked the estimate follows the integrated longitudinal acceleration, never dropping below
the fastest wheel. A complementary filter blends the wheel speed with the integrated acceleration.
"""

from __future__ import annotations

import math
import statistics

BRAKED_BAR = 2.0
"""bar: a wheel with more pressure than this is considered braked."""


def wheel_speeds_at_cg(
    wheel_mps: tuple[float | None, float | None, float | None, float | None],
    yaw_rate: float,
    delta: float,
    half_track_m: float,
) -> list[float | None]:
    """Each wheel's speed moved to the CG along the body x axis, m/s (None stays None).

    Front wheels (FL, FR) are projected by cos δ (δ: road-wheel angle, rad); every wheel then
    gets r·y added (y = +half track on the left, ISO 8855: v_cg = v_wheel,x + r·y).
    """
    r_t = yaw_rate * half_track_m
    cos_d = math.cos(delta)
    out: list[float | None] = []
    for i, v in enumerate(wheel_mps):
        if v is None:
            out.append(None)
            continue
        along_x = v * cos_d if i < 2 else v
        out.append(along_x + (r_t if i % 2 == 0 else -r_t))
    return out


class SpeedEstimator:
    def __init__(self, track_width_m: float, blend: float = 0.3) -> None:
        self.half_track = track_width_m / 2.0
        self.blend = blend
        self.vx: float | None = None

    def step(
        self,
        dt: float,
        wheel_mps: tuple[float | None, float | None, float | None, float | None] | None,
        pressures: tuple[float, float, float, float] | None,
        yaw_rate: float | None,
        ax: float | None,
        delta: float,
    ) -> float | None:
        """Speed estimate, m/s; None until wheel speeds have been seen."""
        predicted = None if self.vx is None else max(0.0, self.vx + (ax or 0.0) * dt)
        if wheel_mps is None:
            self.vx = predicted
            return self.vx
        at_cg = []
        free = []
        for i, corrected in enumerate(
            wheel_speeds_at_cg(wheel_mps, yaw_rate or 0.0, delta, self.half_track)
        ):
            if corrected is None:
                continue
            at_cg.append(corrected)
            if pressures is None or pressures[i] < BRAKED_BAR:
                free.append(corrected)
        if not at_cg:
            self.vx = predicted
            return self.vx
        if free:
            measured = statistics.median(free)
            self.vx = (
                measured if predicted is None else (predicted + self.blend * (measured - predicted))
            )
        else:
            fastest = max(at_cg)
            self.vx = fastest if predicted is None else max(predicted, fastest)
        return self.vx
