"""Vehicle reference speed through hard braking: the fastest plausible wheel plus bounded
integration of the accelerometer. Pure; one call per ECU cycle.

Rules (issue 14 §2; limit.md "the vehicle reference speed comes from the wheels between dumps
plus ax integration"):

- Every wheel speed is moved to the CG along the body x axis
  (:func:`espsim.ecu.speed.wheel_speeds_at_cg`).
- Prediction: v + a·dt. While at least one wheel still rolls (within ``LOCKED_RATIO`` of the
  estimate) a = ax + r·vy (vy from the side-slip estimate, 0 if not given) clipped to
  ±``MAX_DECEL``; with every wheel locked the tires slide and their
  force opposes the velocity, so the speed falls at the magnitude of the horizontal specific
  force, a = −min(hypot(ax, ay), ``MAX_DECEL``) (also right for a spinning car, where ax alone
  turns positive). The estimate never goes below 0.
- No wheel braked (pressure ≤ ``speed.BRAKED_BAR``): the median of the wheels, blended into
  the prediction (as :class:`~espsim.ecu.speed.SpeedEstimator`); with the driven wheels
  given (``driven``) the mean of the undriven ones, which cannot spin (all driven: the
  slowest wheel).
- Any wheel braked now or in the last ``RELEASED_S`` (a wheel just dumped to 0 bar is still
  spinning up): a braked wheel runs slower than the car, and wheels spin back up to it after
  a pressure dump, so the fastest plausible wheel lifts the prediction, but by at most
  ``CATCH_UP`` m/s² (a wheel spinning up overshoots the car's speed for a few tens of ms);
  plausible = not more than ``JUMP_MPS`` above the last estimate (a sensor spike or a driven
  wheel spinning is not followed), and a wheel changing speed by more than ``WHEEL_ACCEL`` in
  one cycle is spinning up or locking, not rolling with the car. Wheels never pull the
  estimate down while braking (they all run below the car): an ax that reads too little
  deceleration drifts it up until the brakes are released; one that reads too much is caught
  by the wheels at ``CATCH_UP``. Only when all four wheels are steady and within
  ``AGREE_SHARE`` of each other and none locked, and the car decelerates less than
  ``PULL_DOWN_MAX_DECEL`` (lightly braked, as at the end of an ABS stop, they all roll with the
  car), do they pull an estimate above them down, at ``PULL_DOWN``.
- Accelerometer offset: the accelerometer reads the specific force, so on a grade θ it reads
  ``g·sin θ`` more than the car's acceleration along the road (and a bias shifts it the same
  way). While the wheels roll freely the offset is learned as the difference between
  ax + r·vy integrated and the wheels' speed change, over the time they have rolled freely
  (a window that forgets at ``OFFSET_TIME_S``; ``OFFSET_PRIOR_S`` of zero offset weigh
  against a short window's wheel-speed noise; ``OFFSET_DEADBAND`` of it ignored; bounded by
  ``MAX_OFFSET``) and taken off every
  prediction, so braking uphill does not read the car
  too fast (8 % grade: 1.96 m/s too fast without it, the ABS dumping for a slip it did not
  have).
- Standstill: every wheel reads below ``STILL_WHEEL`` and the filtered |a| is below
  ``STILL_ACCEL`` for ``STILL_S``: the estimate is 0, and stays 0 while every wheel stays
  below ``STILL_WHEEL`` (locked wheels sliding read 0 too, but decelerate the car).

Units: m/s, m/s², s, rad, bar.
"""

from __future__ import annotations

import math

from espsim.dbc.units import GRAVITY
from espsim.ecu.speed import BRAKED_BAR, wheel_speeds_at_cg

MAX_DECEL = 1.2 * GRAVITY
"""m/s²: the largest plausible deceleration (and acceleration) magnitude integrated."""
LOCKED_RATIO = 0.5
"""a wheel slower than this share of the estimate is locked (does not roll)."""
JUMP_MPS = 0.5
"""m/s: a wheel more than this above the last estimate is not plausible for one cycle."""
STILL_ACCEL = 0.4
"""m/s²: below this filtered |a|, with every wheel at 0, the car stands."""
STILL_WHEEL = 0.1
"""m/s: a wheel slower than this reads as standing (0.36 km/h; the sensor's floor is 0.1 km/h)."""
STILL_S = 0.3
"""s: how long both must hold before the estimate is set to 0."""
CATCH_UP = 1.0
"""m/s²: how fast the fastest wheel may lift the estimate above the prediction while braking."""
WHEEL_ACCEL = 0.5 * GRAVITY
"""m/s²: a wheel changing speed faster than this is spinning up or locking, not rolling with
the car, and does not lift the estimate."""
AGREE_SHARE = 0.02
"""four steady wheels within this share of each other roll with the car, braked or not."""
PULL_DOWN = 2.0
"""m/s²: how fast four agreeing, steady wheels pull an estimate above them down."""
PULL_DOWN_MAX_DECEL = 0.35 * GRAVITY
"""m/s²: ... only while the car decelerates less than this (lightly braked wheels roll with the
car; four wheels that agree under hard braking may all be slipping alike). 0.35 g keeps the
rule for an ABS stop on μ 0.3 (about 2.9 m/s²; at 0.2 g its over-slip time rose from 0.10 to
0.19 s) and out of one on a dry road (7–8 m/s²)."""
RELEASED_S = 0.5
"""s: how long after the last braked wheel the wheels are trusted as rolling freely."""
OFFSET_TIME_S = 5.0
"""s: how fast the accelerometer-offset estimate (grade, bias) forgets old driving."""
OFFSET_PRIOR_S = 0.1
"""s: weight of the prior (zero offset) against the free-rolling window."""
OFFSET_DEADBAND = 0.1
"""m/s²: a learned offset is used only beyond this (≈ 1 % grade; 0.5 s of noisy wheel speeds
learn up to ≈ 0.07 m/s², which over a 20 s locked-wheel slide would be 1.4 m/s)."""
MAX_OFFSET = 0.35 * GRAVITY
"""m/s²: the largest offset learned (a 35 % grade)."""
ACCEL_FILTER_S = 0.1
"""s: time constant of the |a| low-pass used by the standstill test."""


class ReferenceSpeed:
    """The vehicle's reference speed, m/s (body x at the CG); None until wheels were seen."""

    def __init__(
        self, track_width_m: float, blend: float = 0.3, driven: tuple[int, ...] = ()
    ) -> None:
        self.half_track = track_width_m / 2.0
        self.driven = driven
        """indices (FL FR RL RR = 0..3) of the driven wheels: while nothing brakes they may spin,
        so the free-rolling speed comes from the others (all driven: the slowest wheel)"""
        self.blend = blend
        self.vx: float | None = None
        self._accel = 0.0
        self._still_s = 0.0
        self._released_s = RELEASED_S
        self._wheels: list[float] = []
        """the wheel speeds at the CG of the last cycle, m/s"""
        self.wheels_at_cg: tuple[float, float, float, float] | None = None
        """the last cycle's four wheel speeds moved to the CG (FL FR RL RR, m/s); None unless
        all four were valid (for the functions that judge each wheel's slip against vx)"""
        self.offset = 0.0
        """m/s²: what the accelerometer reads beyond the car's acceleration (grade, bias)"""
        self._free_speed: float | None = None
        """the median free-rolling wheel of the last cycle, m/s (None: not free then)"""
        self._offset_sums = (0.0, 0.0)
        """(∫(ax + r·vy) − Δv_wheels, ∫dt) over the forgetting window, (m/s, s)"""

    def step(
        self,
        dt: float,
        wheel_mps: tuple[float | None, float | None, float | None, float | None] | None,
        pressures_bar: tuple[float, float, float, float] | None,
        yaw_rate: float | None,
        ax: float | None,
        ay: float | None,
        delta: float,
        vy: float = 0.0,
    ) -> float | None:
        """One cycle of ``dt`` s: the speed estimate, m/s. ``vy`` (m/s, e.g. from
        :class:`~espsim.ecu.side_slip.SideSlipEstimator`) adds the r·vy term of v̇x = ax + r·vy,
        which matters in a skid (r·vy of 8 m/s² in a spinning sedan)."""
        a_x = (ax or 0.0) - self.offset
        a_mag = math.hypot(a_x, ay or 0.0)
        self._accel += (a_mag - self._accel) * min(1.0, dt / ACCEL_FILTER_S)
        at_cg: list[float] = []
        free: list[float] = []
        if wheel_mps is not None:
            corrected = wheel_speeds_at_cg(wheel_mps, yaw_rate or 0.0, delta, self.half_track)
            for i, v in enumerate(corrected):
                if v is None:
                    continue
                at_cg.append(v)
                if pressures_bar is None or pressures_bar[i] < BRAKED_BAR:
                    free.append(v)
        previous_wheels = self._wheels
        self._wheels = at_cg
        self.wheels_at_cg = (at_cg[0], at_cg[1], at_cg[2], at_cg[3]) if len(at_cg) == 4 else None
        last = self.vx
        if last is None:
            if at_cg:
                self.vx = max(0.0, max(at_cg))
            return self.vx
        rolling = any(v > LOCKED_RATIO * last for v in at_cg)
        if rolling:
            accel = min(MAX_DECEL, max(-MAX_DECEL, a_x + (yaw_rate or 0.0) * vy))
        else:
            accel = -min(a_mag, MAX_DECEL)
        predicted = max(0.0, last + accel * dt)
        v_new = predicted
        self._released_s = self._released_s + dt if len(free) == len(at_cg) else 0.0
        if self._released_s < RELEASED_S or not at_cg:
            self._free_speed = None
        if not at_cg:
            pass
        elif self._released_s >= RELEASED_S:
            measured = self._free_rolling(free, at_cg)
            v_new = predicted + self.blend * (measured - predicted)
            if self._free_speed is not None and ax is not None:
                keep = 1.0 - min(1.0, dt / OFFSET_TIME_S)
                excess, window = self._offset_sums
                excess = excess * keep + (ax + (yaw_rate or 0.0) * vy) * dt
                excess -= measured - self._free_speed
                window = window * keep + dt
                self._offset_sums = (excess, window)
                learned = excess / (window + OFFSET_PRIOR_S)
                # what a short window's wheel noise makes up is not taken for a grade
                offset = math.copysign(max(0.0, abs(learned) - OFFSET_DEADBAND), learned)
                self.offset = min(MAX_OFFSET, max(-MAX_OFFSET, offset))
            self._free_speed = measured
        else:
            previous = previous_wheels
            plausible = [
                v
                for i, v in enumerate(at_cg)
                if v <= last + JUMP_MPS
                and (i >= len(previous) or abs(v - previous[i]) <= WHEEL_ACCEL * dt)
            ]
            fastest = max(plausible) if plausible else predicted
            v_new = max(predicted, min(fastest, predicted + CATCH_UP * dt))
            if (
                len(plausible) == len(at_cg) == 4
                and abs(a_x) < PULL_DOWN_MAX_DECEL
                and LOCKED_RATIO * last < fastest < v_new
                and fastest - min(plausible) <= AGREE_SHARE * fastest
            ):
                # every wheel rolls with the others, steadily: together they are the car
                v_new = max(fastest, v_new - PULL_DOWN * dt)
        if wheel_mps is not None and all(v is not None and v < STILL_WHEEL for v in wheel_mps):
            if self._accel < STILL_ACCEL or self._still_s >= STILL_S:  # once still, latched
                self._still_s += dt
            else:
                self._still_s = 0.0
        else:
            self._still_s = 0.0
        if self._still_s >= STILL_S:
            v_new = 0.0
        self.vx = max(0.0, v_new)
        return self.vx

    def _free_rolling(self, free: list[float], at_cg: list[float]) -> float:
        """The speed of the free-rolling wheels, m/s: the median, or with driven wheels known
        (and all four valid) the mean of the undriven ones, or the slowest when all are driven."""
        if self.driven and len(at_cg) == 4:
            undriven = [v for i, v in enumerate(at_cg) if i not in self.driven]
            return sum(undriven) / len(undriven) if undriven else min(at_cg)
        return sorted(free)[len(free) // 2] if len(free) % 2 else _median_even(free)


def _median_even(values: list[float]) -> float:
    ordered = sorted(values)
    mid = len(ordered) // 2
    return 0.5 * (ordered[mid - 1] + ordered[mid])
