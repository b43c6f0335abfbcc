"""ESC, the yaw-stability function: reference → yaw-moment controller → brake allocation →
rate-limited pressure wishes, plus its engine-torque wish. Pure, SI units (bar for pressure).

Its pressures are what it *adds* to the driver's; :mod:`espsim.ecu.arbitration` merges them
with the ABS's and TCS's wishes into the one request the hydraulic unit gets.
"""

from __future__ import annotations

from typing import NamedTuple

from espsim.ecu.allocation import ZERO4, Wheels, allocate, rate_limit
from espsim.ecu.calibration import Calibration
from espsim.ecu.interface import YawControl, YawControlFactory
from espsim.ecu.model import Bicycle
from espsim.ecu.plugins import YAW_CONTROLLERS, load
from espsim.ecu.reference import ReferenceModel, Target


class EscWish(NamedTuple):
    pressures_bar: Wheels
    """The ESC's own pressure per wheel (what it adds for its yaw moment), bar."""
    yaw_moment_nm: float
    intervening: bool
    torque_reduction_pct: float
    """Share of the driver's engine torque the ESC wants removed, % (5 % steps)."""
    reference: Target


class StabilityControl:
    """``step`` once per cycle; keeps the reference filter, the controller's hysteresis and
    the pressure ramps between cycles."""

    def __init__(self, cal: Calibration, model: Bicycle) -> None:
        self.cal = cal
        make: YawControlFactory = load(YAW_CONTROLLERS, cal.controller.yaw_controller)
        self.controller: YawControl = make(cal, model)
        self.reference_model = ReferenceModel(model, cal.reference)
        self.requested: Wheels = ZERO4
        self._release_from: Wheels | None = None

    @property
    def intervening(self) -> bool:
        return self.controller.intervening

    def step(
        self,
        now: float,
        dt: float,
        vx: float,
        vy: float,
        r: float,
        beta: float,
        delta: float,
        ax: float,
        ay: float,
        mu: float,
        allowed: bool,
        may_enter: bool,
        release: bool = False,
    ) -> EscWish:
        """One cycle from the estimates (m/s, rad/s, rad, m/s², friction μ).

        ``allowed`` False (degraded, off, not initialised, no yaw rate) ends any intervention;
        ``may_enter`` False (the yaw rate is not confirmed by a second source) only blocks a
        new one; ``release`` (degraded or off) lets the pressures fall to zero within
        ``degraded_release_s`` instead of at the release rate.
        """
        cal = self.cal
        ref = self.reference_model.step(dt, max(vx, 1.0), delta, mu)
        command = self.controller.step(now, vx, vy, r, beta, ref, allowed, may_enter)
        if release:
            self._ramp_down(dt)
        else:
            self._release_from = None
            goal = allocate(
                command.mz, command.oversteer, delta, ax, ay, mu, cal.vehicle, cal.allocation
            )
            a = cal.allocation
            self.requested = rate_limit(
                self.requested, goal, dt, a.build_rate_bar_per_s, a.release_rate_bar_per_s
            )
        torque = 0.0
        if command.intervening:
            raw = cal.allocation.torque_reduction_per_nm * abs(command.mz)
            torque = min(100.0, round(raw / 5.0) * 5.0)
        return EscWish(self.requested, command.mz, command.intervening, torque, ref)

    def _ramp_down(self, dt: float) -> None:
        """The pressures fall linearly to zero within ``degraded_release_s``."""
        if self._release_from is None:
            self._release_from = self.requested
        step = dt / self.cal.diagnostics.degraded_release_s
        self.requested = tuple(  # type: ignore[assignment]
            max(0.0, p - p0 * step)
            for p, p0 in zip(self.requested, self._release_from, strict=True)
        )
        self.controller.reset()
