"""The hydraulic control unit (HCU): valves, return pump, wheel pressures, request watchdog. Pure.

The driver brakes through the master cylinder (``DriverInput.brake_bar``, bar). Per wheel the
HCU has a normally-open inlet valve between the master cylinder and the wheel, a
normally-closed outlet valve from the wheel to the low-pressure accumulator, and (per circuit)
a return pump with an isolation (switch-over) valve that lets it build pressure above the
master cylinder. Valve phases per wheel (:data:`PHASE_NAMES`):

- build: inlet open, outlet closed: the wheel fills from the master cylinder (at most
  ``build_rate_bar_per_s``) and drains back into it when the driver releases (at most
  ``release_rate_bar_per_s``). Every wheel the ESP does not control is here: valves
  de-energised, the driver's pressure passes.
- pump: isolation valve closed, return pump running, inlet open: a controlled wheel rises to an
  ESP target above the master cylinder (at most ``pump_build_rate_bar_per_s``).
- hold: inlet and outlet closed: a controlled wheel stays at its target.
- dump: inlet closed, outlet open: a controlled wheel falls to its target, also below the
  master cylinder (at most ``dump_rate_bar_per_s``).

In every phase the pressure follows its target with the first-order lag ``lag_s`` (line and
caliper compliance) within the phase's rate limit, between 0 and ``max_pressure_bar``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from espsim.plant.models.state import ZERO4, Wheels
from espsim.plant.vehicle import Hydraulics as HydraulicsParams

SETTLED_BAR = 0.05
"""bar: closer than this to its target a wheel pressure is at the target (half the DBC step)."""

TIME_SLACK_S = 1e-9
"""s: float slack in time comparisons, so 0.09 + 0.05 counts as exactly 50 ms later."""

Controlled = tuple[bool, bool, bool, bool]
"""Per wheel (FL FR RL RR): True while the ESP controls that wheel's valves."""

NONE_CONTROLLED: Controlled = (False, False, False, False)

BUILD, HOLD, DUMP, PUMP = 0, 1, 2, 3
"""Valve phases of one wheel (see the module docstring)."""
PHASE_NAMES = ("build", "hold", "dump", "pump")

Phases = tuple[int, int, int, int]


def follow_pressure(pressure: float, target: float, dt: float, params: HydraulicsParams) -> float:
    """One wheel's pressure after ``dt`` through the open inlet valve (build phase): first-order
    lag to ``target`` within the build and release rates.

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
    """All four wheels through their open inlet valves, FL FR RL RR (a wheel at its target
    stays there)."""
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


def valve_phase(pressure: float, master_bar: float, controlled: bool, target: float) -> int:
    """The valve phase of one wheel at ``pressure`` for its command (bar)."""
    if not controlled:
        return BUILD
    if abs(target - pressure) < SETTLED_BAR:
        return HOLD
    if target < pressure:
        return DUMP
    return PUMP if target > master_bar else BUILD


class HydraulicUnit:
    """The four wheel pressures and their valves, stepped by :meth:`step` (bar, s).

    ``dt`` is fixed at construction (the plant's step), so the lag factor and the per-step
    rate limits are worked out once.
    """

    def __init__(self, params: HydraulicsParams, dt: float) -> None:
        self.params = params
        self.pressures: Wheels = ZERO4
        self.master_bar = 0.0
        """The master-cylinder pressure of the last step, bar."""
        self.controlled: Controlled = NONE_CONTROLLED
        self.targets: Wheels = ZERO4
        self._decay = math.exp(-dt / params.lag_s)
        self._build = params.build_rate_bar_per_s * dt
        self._release = -params.release_rate_bar_per_s * dt
        self._pump = params.pump_build_rate_bar_per_s * dt
        self._dump = -params.dump_rate_bar_per_s * dt
        self._p_max = params.max_pressure_bar

    def step(self, master_bar: float, controlled: Controlled, targets: Wheels) -> Wheels:
        """One step: every wheel the ESP controls follows its target (pump above the master
        cylinder, dump below it); every other wheel follows the master cylinder."""
        self.master_bar = master_bar
        self.controlled = controlled
        self.targets = targets
        p = self.pressures
        if controlled == NONE_CONTROLLED and p == (master_bar, master_bar, master_bar, master_bar):
            return p  # every wheel at the driver's pressure: nothing moves (usually all zero)
        self.pressures = p = (
            self._wheel(p[0], master_bar, controlled[0], targets[0]),
            self._wheel(p[1], master_bar, controlled[1], targets[1]),
            self._wheel(p[2], master_bar, controlled[2], targets[2]),
            self._wheel(p[3], master_bar, controlled[3], targets[3]),
        )
        return p

    def _wheel(self, pressure: float, master_bar: float, controlled: bool, target: float) -> float:
        if not controlled:  # inlet open: the master cylinder's pressure
            if pressure == master_bar and 0.0 <= pressure <= self._p_max:
                return pressure
            return _follow(
                pressure, master_bar, self._decay, self._build, self._release, self._p_max
            )
        up = self._pump if target > master_bar else self._build
        return _follow(pressure, target, self._decay, up, self._dump, self._p_max)

    def phases(self) -> Phases:
        """Each wheel's valve phase now (:data:`PHASE_NAMES` indexes), FL FR RL RR."""
        p, c, t, m = self.pressures, self.controlled, self.targets, self.master_bar
        return (
            valve_phase(p[0], m, c[0], t[0]),
            valve_phase(p[1], m, c[1], t[1]),
            valve_phase(p[2], m, c[2], t[2]),
            valve_phase(p[3], m, c[3], t[3]),
        )


@dataclass
class RequestTimeout:
    """When valid requests stop coming: more than ``timeout_s`` (with float slack) after the
    last one. Shared by the HCU's brake watchdog and the EMS's torque-request watchdog."""

    timeout_s: float
    last_valid_s: float | None = None
    expired: bool = False
    """True from the first time past the timeout until the next valid request."""

    def accept(self, now: float) -> None:
        """A request that passed every E2E and range check arrived at ``now``."""
        self.last_valid_s = now
        self.expired = False

    def expires(self, now: float) -> bool:
        """True once: at the first ``now`` past the timeout (``expired`` stays set after it)."""
        last = self.last_valid_s
        if self.expired or last is None or now - last <= self.timeout_s + TIME_SLACK_S:
            return False
        self.expired = True
        return True


class RequestWatchdog:
    """Takes valid brake requests; hands every wheel back to the driver when they stop.

    Call :meth:`accept` for every request that passed the codec's checks, then
    :meth:`command` each step. When no valid request has arrived for longer than
    ``timeout_s`` no wheel is controlled any more (valves de-energised: every wheel gets the
    master-cylinder pressure, nothing the ESP built stays) and the event is recorded.
    """

    def __init__(self, timeout_s: float) -> None:
        self.timer = RequestTimeout(timeout_s)
        self.controlled: Controlled = NONE_CONTROLLED
        self.requested: Wheels = ZERO4
        """The ESP's target per wheel, bar (meaningful only where ``controlled``)."""
        self.events: list[float] = []
        """Times (s) at which the watchdog released the brakes."""

    @property
    def last_valid_s(self) -> float | None:
        return self.timer.last_valid_s

    @property
    def failsafe(self) -> bool:
        """True while the brakes are released because the requests stopped."""
        return self.timer.expired

    def accept(self, now: float, controlled: Controlled, targets: Wheels) -> None:
        """A request that passed every E2E and range check arrived at ``now``."""
        self.timer.accept(now)
        self.controlled = controlled
        self.requested = targets

    def command(self, now: float) -> tuple[Controlled, Wheels]:
        """Which wheels the ESP controls at ``now`` and their targets (bar)."""
        if self.timer.expires(now):
            self.events.append(now)
            self.controlled = NONE_CONTROLLED
            self.requested = ZERO4
        return self.controlled, self.requested
