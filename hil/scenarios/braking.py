"""Straight-line braking kinds, ``straight-braking`` and ``split-mu-braking`` (issue 14 §4):
how the driver brakes, and the verdict on what the ABS made of it.

- straight braking passes when the car stops within ``DISTANCE_FACTOR`` of the tires' ideal
  stop, v²/(2·μ_peak·g) (:func:`~espsim.plant.tire_analysis.ideal_stopping_distance`, from the
  speed at the brake), and no wheel spends more than ``MAX_OVER_SLIP_S`` in total beyond 30 %
  slip after the first 0.3 s;
- split-μ braking passes when the car stops with its heading within ``MAX_HEADING_DEG``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from espsim.dbc.paramfile import above_below, non_negative, param, positive
from espsim.dbc.units import KPH_PER_MPS
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios import evaluation
from espsim.hil.scenarios.kind import Maneuver, entry_speed_mps, ramp, road_mu
from espsim.plant.driver import DriverInput, SplitMu
from espsim.plant.tire_analysis import ideal_stopping_distance
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.hil.scenarios.scenario import Scenario

DISTANCE_FACTOR = 1.15
"""the stopping distance allowed, as a multiple of the ideal one"""
MAX_OVER_SLIP_S = 0.15
"""s: the total time a wheel may spend beyond 30 % slip"""
MAX_HEADING_DEG = 10.0
"""deg: the heading deviation allowed in split-μ braking (steering held straight)"""


@dataclass(frozen=True)
class StraightBrakingParams:
    brake_bar: float = param(positive, "bar", "driver's master-cylinder pressure")
    brake_start_s: float = param(non_negative, "s")
    brake_ramp_s: float = param(positive, "s", "time to reach the pressure")


@dataclass(frozen=True)
class SplitMuParams(StraightBrakingParams):
    mu_left: float = param(above_below(0.0, 2.0))
    mu_right: float = param(above_below(0.0, 2.0))


def _brake(p: StraightBrakingParams) -> Callable[[float], float]:
    """The driver's master-cylinder pressure over time, bar."""
    return ramp(p.brake_bar, p.brake_start_s, p.brake_ramp_s)


def _split_driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: SplitMuParams = s.params
    brake = _brake(p)
    return DriverInput(
        s.name, entry_speed_mps(s), s.duration_s, brake_bar=brake, mu=SplitMu(p.mu_left, p.mu_right)
    )


def _split_eval(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    if truth is None:
        return {"verdict": None, "reason": "needs the plant's positions"}
    result = evaluation.split_mu_braking(
        truth.array("t"),
        truth.array("x"),
        truth.array("y"),
        truth.array("psi"),
        truth.array("vx"),
        truth.array("vy"),
        truth.array("r"),
    )
    heading_ok = result["max_heading_deviation_deg"] <= MAX_HEADING_DEG
    result["verdict"] = "pass" if result["stopped"] and heading_ok else "fail"
    return result


def _braking_driver(s: Scenario, v: Vehicle) -> DriverInput:
    brake = _brake(s.params)
    return DriverInput(s.name, entry_speed_mps(s), s.duration_s, brake_bar=brake, mu=road_mu(s))


def _braking_eval(
    s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle
) -> dict[str, Any]:
    if truth is None:
        return {"verdict": None, "reason": "needs the plant's positions"}
    p: StraightBrakingParams = s.params
    wheels = [trace.signal("WSS_WheelSpeeds", f"WSS_Speed{w}") for w in ("FL", "FR", "RL", "RR")]
    result = evaluation.straight_braking(
        truth.array("t"),
        truth.array("x"),
        truth.array("y"),
        truth.array("vx"),
        truth.array("vy"),
        truth.array("r"),
        p.brake_start_s,
        wheels[0][0],
        [values for _, values in wheels],
    )
    if "speed_at_brake_kph" not in result:
        return {**result, "verdict": "fail"}
    mu = s.mu if s.mu is not None else v.road.mu
    ideal = ideal_stopping_distance(v, mu, result["speed_at_brake_kph"] / KPH_PER_MPS)
    result["ideal_stopping_distance_m"] = ideal
    result["stopping_distance_limit_m"] = DISTANCE_FACTOR * ideal
    good = (
        result["stopped"]
        and result["stopping_distance_m"] <= DISTANCE_FACTOR * ideal
        and result["over_slip_s"] <= MAX_OVER_SLIP_S
    )
    result["verdict"] = "pass" if good else "fail"
    return result


SPLIT_MU_BRAKING = Maneuver(
    SplitMuParams,
    _split_driver,
    _split_eval,
    "straight-line braking with different friction left and right: heading within 10°",
)
STRAIGHT_BRAKING = Maneuver(
    StraightBrakingParams,
    _braking_driver,
    _braking_eval,
    "straight-line braking: stopping distance against the tires' ideal, wheel slip, lock times",
)
