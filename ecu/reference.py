"""Reference model: the yaw rate and side slip the driver asks for, within the friction limit.

The steady-state target is r_des = vx·δ / (L + Kus·vx²), bounded by |r| ≤ k·μ·g / vx and
|β| ≤ atan(c·μ·g). :class:`ReferenceModel` lets the reference approach it with the nominal
car's own dynamics (the linear bicycle driven by δ), so the controller does not see the normal
lag of a real car's yaw response as an error.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from espsim.dbc.units import GRAVITY
from espsim.ecu.calibration import Reference as ReferenceCal
from espsim.ecu.model import Bicycle, discretise


def desired_yaw_rate(vx: float, delta: float, wheelbase: float, kus: float) -> float:
    """r_des = vx·δ / (L + Kus·vx²), rad/s (steady-state yaw rate of the nominal car)."""
    return vx * delta / (wheelbase + kus * vx * vx)


def yaw_rate_limit(mu: float, vx: float, factor: float) -> float:
    """|r| ≤ k·μ·g / vx, rad/s: what the road can carry at this speed."""
    return factor * mu * GRAVITY / max(vx, 1.0)


def side_slip_limit(mu: float, gain: float) -> float:
    """|β| ≤ atan(c·μ·g), rad."""
    return math.atan(gain * mu * GRAVITY)


class Target(NamedTuple):
    """What the controller tracks."""

    r_des: float
    """rad/s, unbounded steady-state yaw rate"""
    r_ref: float
    """rad/s, bounded by the friction limit"""
    vy_ref: float
    """m/s, steady-state lateral velocity at r_ref, bounded by the side-slip limit"""
    beta_max: float
    """rad"""
    mz_feedforward: float
    """N·m that holds r_ref in the nominal model's steady state"""


def target(model: Bicycle, vx: float, delta: float, mu: float, cal: ReferenceCal) -> Target:
    """The bounded reference at speed ``vx`` (m/s) and road-wheel angle ``delta`` (rad)."""
    r_des = desired_yaw_rate(vx, delta, model.a + model.b, model.understeer_gradient)
    limit = yaw_rate_limit(mu, vx, cal.friction_limit_factor)
    r_ref = max(-limit, min(limit, r_des))
    beta_max = side_slip_limit(mu, cal.side_slip_gain)
    vy_ref, mz_ff = model.steady_state(vx, delta, r_ref)
    vy_max = vx * math.tan(beta_max)
    vy_ref = max(-vy_max, min(vy_max, vy_ref))
    return Target(r_des, r_ref, vy_ref, beta_max, mz_ff)


class ReferenceModel:
    """The nominal linear bicycle driven by δ, its state held inside the friction bounds."""

    def __init__(self, model: Bicycle, cal: ReferenceCal) -> None:
        self.model = model
        self.cal = cal
        self.vy = 0.0
        self.r = 0.0

    def reset(self) -> None:
        self.vy = self.r = 0.0

    def step(self, dt: float, vx: float, delta: float, mu: float) -> Target:
        """Advance the reference by ``dt`` at speed ``vx`` (m/s) and road-wheel angle δ (rad)."""
        steady = target(self.model, vx, delta, mu, self.cal)
        a, b_delta, _ = self.model.matrices(vx)
        (f1, f2), (g,) = discretise(a, (b_delta,), dt)
        vy = f1[0] * self.vy + f1[1] * self.r + g[0] * delta
        r = f2[0] * self.vy + f2[1] * self.r + g[1] * delta
        limit = yaw_rate_limit(mu, vx, self.cal.friction_limit_factor)
        vy_max = vx * math.tan(steady.beta_max)
        bounded = abs(r) > limit
        r = max(-limit, min(limit, r))
        vy = max(-vy_max, min(vy_max, vy))
        self.vy, self.r = vy, r
        mz_ff = self.model.steady_state(vx, delta, r)[1] if bounded else 0.0
        return Target(steady.r_des, r, vy, steady.beta_max, mz_ff)
