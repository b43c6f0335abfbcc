"""The ECU's shared estimators, run once per cycle before any function: vehicle speed,
friction, the yaw-rate / lateral-velocity filter and the side slip. Pure, SI units.

- speed: :class:`~espsim.ecu.reference_speed.ReferenceSpeed` (wheels moved to the CG, the
  free-rolling or fastest plausible wheel, ax between them; zero at standstill);
- friction: :class:`FrictionEstimate` (the friction the car shows; drops to what the car
  uses while a function works at the limit);
- yaw rate and vy: the calibration's filter (:func:`~espsim.ecu.estimator.make_estimator`);
- side slip: with ``[estimator] side_slip = "kinematic"`` the kinematic/model blend of
  :class:`~espsim.ecu.side_slip.SideSlipEstimator`, with ``"filter"`` the filter's vy, else the
  plug-in it names (:mod:`espsim.ecu.plugins`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from espsim.dbc.units import GRAVITY
from espsim.ecu.allocation import ZERO4, Wheels, brake_yaw_moment
from espsim.ecu.calibration import Calibration
from espsim.ecu.calibration import Reference as ReferenceCal
from espsim.ecu.estimator import make_estimator
from espsim.ecu.interface import SideSlipEstimate, SideSlipFactory
from espsim.ecu.model import Bicycle
from espsim.ecu.plugins import SIDE_SLIP_ESTIMATORS, load
from espsim.ecu.reference_speed import ReferenceSpeed

Speeds4 = tuple[float | None, float | None, float | None, float | None]


class Estimates(NamedTuple):
    vx: float | None
    """vehicle speed at the CG, m/s (None before the first wheel speeds)"""
    vy: float
    """lateral velocity at the CG, m/s"""
    r: float
    """filtered yaw rate, rad/s"""
    beta: float
    """side slip atan2(vy, vx), rad"""
    mu: float
    """friction estimate"""
    nis: float
    """the filter's normalised innovation squared (0 when no update)"""


class FrictionEstimate:
    """μ for the reference: from the calibration (``mu_mode = "calibration"``), or the
    friction the car has shown, |a|/g: peak-held and decaying at ``decay_per_s`` while the car
    drives within its limit, but set to what the car uses (low-passed, ``LIMIT_TIME_S``) while
    it is *at* the limit (``at_limit``: a function works there, or the car slides), so a
    sudden drop of the road's friction shows within a few tenths of a second. Never below the
    calibration's floor ``mu`` nor above ``mu_max``."""

    LIMIT_TIME_S = 0.15
    """s: time constant of the fall to the used friction at the limit."""

    def __init__(self, cal: ReferenceCal, decay_per_s: float = 0.05) -> None:
        self.cal = cal
        self.decay_per_s = decay_per_s
        self.mu = cal.mu

    def update(
        self, dt: float, ay: float | None, ax: float | None, at_limit: bool = False
    ) -> float:
        cal = self.cal
        if cal.mu_mode == "calibration":
            return cal.mu
        shown = math.hypot(ay or 0.0, ax or 0.0) / GRAVITY
        if at_limit and shown < self.mu:
            held = self.mu + (shown - self.mu) * min(1.0, dt / self.LIMIT_TIME_S)
        else:
            held = max(shown, self.mu - self.decay_per_s * dt)
        self.mu = min(cal.mu_max, max(cal.mu, held))
        return self.mu


class VehicleEstimators:
    """All the estimators and their state between cycles."""

    def __init__(self, cal: Calibration, model: Bicycle) -> None:
        self.cal = cal
        driven = {"front": (0, 1), "rear": (2, 3), "all": (0, 1, 2, 3)}[cal.tcs.driven_axle]
        self.speed = ReferenceSpeed(cal.vehicle.track_width_m, driven=driven)
        self.friction = FrictionEstimate(cal.reference)
        self.filter = make_estimator(cal.vehicle, cal.estimator)
        make: SideSlipFactory | None = load(SIDE_SLIP_ESTIMATORS, cal.estimator.side_slip)
        self.side_slip: SideSlipEstimate | None = None if make is None else make(model)
        self.last = Estimates(None, 0.0, 0.0, 0.0, cal.reference.mu, 0.0)

    def reset(self, vy: float, r: float) -> None:
        """Put the filter (and the side slip) at lateral velocity ``vy`` (m/s) and yaw rate
        ``r`` (rad/s), e.g. to test how fast a wrong start is forgotten."""
        self.filter.reset(vy, r)
        if self.side_slip is not None:
            self.side_slip.vy = vy

    def step(
        self,
        dt: float,
        wheels: Speeds4 | None,
        pressures: Wheels | None,
        yaw: float | None,
        ax: float | None,
        ay: float | None,
        delta: float,
        at_limit: bool,
    ) -> Estimates:
        """One cycle: wheel speeds (m/s), wheel pressures (bar), yaw rate (rad/s), ax and ay
        (m/s²), road-wheel angle (rad); ``at_limit`` from the last cycle's functions (the side
        slip's last weight, trusting only the kinematics, also counts as at the limit)."""
        cal = self.cal
        vx = self.speed.step(dt, wheels, pressures, yaw, ax, ay, delta, self.last.vy)
        speed = vx or 0.0
        sliding = self.side_slip is not None and self.side_slip.weight >= 1.0
        mu = self.friction.update(dt, ay, ax, at_limit or sliding)
        mz_brake = brake_yaw_moment(pressures or ZERO4, delta, cal.vehicle)
        est = self.filter.step(dt, speed, delta, mz_brake, yaw, ay, mu)
        vy, beta = est.vy, est.beta
        if self.side_slip is not None:
            r_meas = est.r if yaw is None else yaw
            beta = self.side_slip.step(dt, speed, delta, r_meas, ay or 0.0, mu)
            vy = self.side_slip.vy
        self.last = Estimates(vx, vy, est.r, beta, mu, est.nis)
        return self.last
