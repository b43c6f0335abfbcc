"""``soak``: an endurance run: one driving cycle repeated for hours, faults at seeded random
times, and a verdict on drift (estimator errors, frame counters, DTC memory).

The cycle (``cycle_s``, the phases at fixed shares of it): steady driving at ``speed_kph``
held with the accelerator, a lane change (one steering sine), steady again, a braking
(``brake_bar`` for ``brake_s``), the speed regained, a stretch of low friction (``mu_low``)
with a lane change on it, dry again. The run streams
(:class:`~espsim.hil.report.stream.StreamTrace`): its memory does not grow with its length.
Faults from the fault vocabulary (:mod:`espsim.hil.testing.faults`), one at a time, each
``fault_duration_s`` long, start every ``fault_every_s`` on average (seeded by the run's
seed); each is written ``"kind target key=value ..."``, e.g. ``"drop SAS_SteeringAngle"``,
``"bus_off HCU"``, ``"value IMU_YawRateAccel signal=IMU_YawRate value=0"``.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from espsim.dbc.paramfile import between, number_or_text, param, positive
from espsim.dbc.units import KPH_PER_MPS
from espsim.hil.scenarios.kind import Maneuver
from espsim.plant.driver import DriverInput, SpeedHold
from espsim.plant.models.state import VehicleState, Wheels
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.hil.report.trace import Trace, TruthTrace
    from espsim.hil.scenarios.scenario import Scenario
    from espsim.hil.testing.faults import Fault

LANE_CHANGE = (0.17, 0.72)
"""Shares of the cycle where the lane changes start (dry, then on the low friction)."""
BRAKING = 0.38
LOW_MU = (0.66, 0.83)
"""Shares of the cycle: the braking starts; the low friction starts and ends."""
LANE_CHANGE_S = 4.0
"""s: one lane change, a full steering sine."""


def fault_spec_problem(specs: tuple[str, ...]) -> str | None:
    """Why a list of fault specs cannot be read (see the module), or None."""
    for spec in specs:
        try:
            parse_fault(spec, 0.0, 1.0)
        except (ValueError, TypeError) as exc:
            return f"{spec!r}: {exc}"
    return None


@dataclass(frozen=True)
class SoakParams:
    cycle_s: float = param(between(30.0, 3600.0), "s", "one driving cycle, repeated")
    speed_kph: float = param(between(10.0, 200.0), "km/h", "the speed the driver holds")
    lane_change_deg: float = param(between(0.0, 180.0), "deg", "steering sine amplitude")
    brake_bar: float = param(between(0.0, 150.0), "bar", "driver's brake in each cycle")
    brake_s: float = param(between(0.0, 20.0), "s", "how long the driver brakes")
    mu_low: float = param(between(0.05, 2.0), "-", "the low-friction stretch of each cycle")
    faults: tuple[str, ...] = param(
        fault_spec_problem, doc="the faults to draw from ('kind target key=value ...')"
    )
    fault_every_s: float = param(positive, "s", "a fault starts this often on average")
    fault_duration_s: float = param(between(0.01, 600.0), "s", "how long each fault lasts")
    settle_s: float = param(between(0.0, 600.0), "s", "after a fault, not yet counted clean")
    epoch_s: float = param(between(10.0, 86400.0), "s", "running statistics per epoch")
    max_speed_error_mps: float = param(positive, "m/s", "verdict: clean |speed error|")
    max_yaw_rate_error_deg_s: float = param(positive, "deg/s", "verdict: clean |IMU yaw error|")
    max_side_slip_error_deg: float = param(positive, "deg", "verdict: clean |side-slip error|")
    max_drift: float = param(
        positive, "-", "verdict: last epoch's RMS error at most this × the first's (+ 0.05)"
    )


def parse_fault(spec: str, start_s: float, duration_s: float) -> Fault:
    """One fault from ``"kind target key=value ..."`` (target: a message, a node for
    ``bus_off``), acting from ``start_s`` for ``duration_s``."""
    from espsim.hil.testing.faults import make_fault

    words = spec.split()
    if len(words) < 2:
        raise ValueError("give a kind and a target, e.g. 'drop SAS_SteeringAngle'")
    kind, target, *rest = words
    fields: dict[str, Any] = {"node" if kind == "bus_off" else "message": target}
    for item in rest:
        key, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"{item!r} is not key=value")
        fields[key] = number_or_text(text)
    return make_fault(kind, start_s=start_s, duration_s=duration_s, **fields)


def fault_plan(p: SoakParams, duration_s: float, seed: int) -> list[Fault]:
    """The run's faults: one at a time, gaps drawn (seeded) around ``fault_every_s``, none
    in the first cycle nor so late that it cannot settle before the end."""
    rng = random.Random(seed)
    plan: list[Fault] = []
    t = p.cycle_s
    while p.faults:
        t += rng.uniform(0.5, 1.5) * p.fault_every_s
        if t + p.fault_duration_s + p.settle_s + 1.0 > duration_s:
            break
        plan.append(parse_fault(rng.choice(p.faults), round(t, 3), p.fault_duration_s))
        t += p.fault_duration_s + p.settle_s
    return plan


@dataclass
class SoakPedal:
    """The accelerator of :class:`~espsim.plant.driver.SpeedHold`, off (and not integrating)
    while the driver brakes."""

    hold: SpeedHold
    braking: Callable[[float], bool]

    def __call__(self, t: float, s: VehicleState) -> float:
        if self.braking(t):
            self.hold._last_t = t  # no integral wind-up over the braking
            return 0.0
        return self.hold(t, s)


@dataclass(frozen=True)
class SoakCycle:
    """The driving cycle's open-loop parts as functions of time (see the module)."""

    p: SoakParams
    road_mu: float | None

    def phase(self, t: float) -> float:
        return (t % self.p.cycle_s) / self.p.cycle_s

    def steering_wheel_deg(self, t: float) -> float:
        tau = t % self.p.cycle_s
        for share in LANE_CHANGE:
            u = (tau - share * self.p.cycle_s) / LANE_CHANGE_S
            if 0.0 <= u < 1.0:
                return self.p.lane_change_deg * math.sin(2.0 * math.pi * u)
        return 0.0

    def braking(self, t: float) -> bool:
        u = t % self.p.cycle_s - BRAKING * self.p.cycle_s
        return 0.0 <= u < self.p.brake_s

    def brake_bar(self, t: float) -> float:
        u = t % self.p.cycle_s - BRAKING * self.p.cycle_s
        if not 0.0 <= u < self.p.brake_s:
            return 0.0
        return self.p.brake_bar * min(1.0, u / 0.3, (self.p.brake_s - u) / 0.3)

    def mu(self, t: float) -> Wheels | None:
        if LOW_MU[0] <= self.phase(t) < LOW_MU[1]:
            m = self.p.mu_low
            return (m, m, m, m)
        if self.road_mu is None:
            return None
        m = self.road_mu
        return (m, m, m, m)


def _driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: SoakParams = s.params
    cycle = SoakCycle(p, s.mu)
    pedal = SoakPedal(
        SpeedHold(p.speed_kph / KPH_PER_MPS, math.inf, integral_pct_per_m=5.0), cycle.braking
    )
    return DriverInput(
        s.name,
        s.initial_speed_kph / KPH_PER_MPS,
        s.duration_s,
        cycle.steering_wheel_deg,
        brake_bar=cycle.brake_bar,
        mu=cycle.mu,
        pedal_follower=pedal,
    )


def _evaluate(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    raise ValueError(
        "a soak run streams: run it with espsim run (its verdict: espsim.hil.report.drift)"
    )


SOAK = Maneuver(
    SoakParams,
    _driver,
    _evaluate,
    "endurance: a driving cycle repeated with seeded faults; drift of estimates, counters, DTCs",
    streaming=True,
)
