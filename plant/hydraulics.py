"""The hydraulic control unit (HCU): wheel pressures and the brake-request watchdog. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from espsim.plant.models.state import ZERO4, Wheels
from espsim.plant.vehicle import Hydraulics as HydraulicsParams

SETTLED_BAR = 0.05
"""bar: closer than this to its target a wheel pressure is at the target (half the DBC step)."""

TIME_SLACK_S = 1e-9
"""s: float slack in time comparisons, so 0.09 + 0.05 counts as exactly 50 ms later."""


def follow_pressure(pressure: float, target: float, dt: float, params: HydraulicsParams) -> float:
    """One wheel's pressure after ``dt``: first-order lag to ``target`` within the rate limits.

    The lag is applied exactly (exponential), then the change is limited to the build or
    release rate, then the result to [0, max pressure]. Within ``SETTLED_BAR`` of the target
    the target is reached (an exponential alone never gets there). Units: bar, s.
    """
    return _follow(
        pressure,
        target,
        math.exp(-dt / params.lag_s),
        params.build_rate_bar_per_s * dt,
        -params.release_rate_bar_per_s * dt,
        params.max_pressure_bar,
    )


def _follow(
    pressure: float, target: float, decay: float, up: float, down: float, p_max: float
) -> float:
    """:func:`follow_pressure` with its constants worked out: e^(−dt/lag), the largest rise and
    the largest (negative) fall in one step, the maximum pressure."""
    target = min(max(target, 0.0), p_max)
    lagged = target + (pressure - target) * decay
    if abs(lagged - target) < SETTLED_BAR:
        lagged = target
    change = lagged - pressure
    change = min(change, up)
    change = max(change, down)
    return min(max(pressure + change, 0.0), p_max)


def follow_pressures(
    pressures: Wheels, targets: Wheels, dt: float, params: HydraulicsParams
) -> Wheels:
    """All four wheels, FL FR RL RR (a wheel at its target stays there)."""
    if pressures == targets:  # nothing to do (most of the time: all zero)
        return pressures
    decay = math.exp(-dt / params.lag_s)
    up = params.build_rate_bar_per_s * dt
    down = -params.release_rate_bar_per_s * dt
    p_max = params.max_pressure_bar
    p0, p1, p2, p3 = pressures
    t0, t1, t2, t3 = targets
    return (
        p0 if p0 == t0 and 0.0 <= p0 <= p_max else _follow(p0, t0, decay, up, down, p_max),
        p1 if p1 == t1 and 0.0 <= p1 <= p_max else _follow(p1, t1, decay, up, down, p_max),
        p2 if p2 == t2 and 0.0 <= p2 <= p_max else _follow(p2, t2, decay, up, down, p_max),
        p3 if p3 == t3 and 0.0 <= p3 <= p_max else _follow(p3, t3, decay, up, down, p_max),
    )


@dataclass
class RequestWatchdog:
    """Takes valid brake requests; releases everything when they stop.

    Call :meth:`accept` for every request that passed the codec's checks, then
    :meth:`targets` each step. When no valid request has arrived for longer than
    ``timeout_s`` the active pressure targets drop to zero and the event is recorded
    (the driver's own pressure still passes: the hydraulics never block the driver).
    """

    timeout_s: float
    last_valid_s: float | None = None
    requested: Wheels = ZERO4
    failsafe: bool = False
    events: list[float] = field(default_factory=list)
    """Times (s) at which the watchdog released the brakes."""

    def accept(self, now: float, active: bool, pressures: Wheels) -> None:
        """A request that passed every E2E and range check arrived at ``now``."""
        self.last_valid_s = now
        self.requested = pressures if active else ZERO4
        self.failsafe = False

    def targets(self, now: float, driver_bar: float = 0.0) -> Wheels:
        """Wheel pressure targets at ``now``, bar: max(driver, ESP request)."""
        if (
            self.last_valid_s is not None
            and now - self.last_valid_s > self.timeout_s + TIME_SLACK_S
        ):
            if not self.failsafe:
                self.failsafe = True
                self.events.append(now)
            self.requested = ZERO4
        r = self.requested
        d = driver_bar
        if r is ZERO4 and d == 0.0:  # no request, no driver braking: the usual case
            return ZERO4
        return (max(d, r[0]), max(d, r[1]), max(d, r[2]), max(d, r[3]))
