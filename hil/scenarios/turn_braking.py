"""``braking-in-turn`` (ISO 7975 style): a steady circle, then the driver brakes with the
steering wheel held where it was. Plant-side: metrics, no verdict."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from espsim.dbc.paramfile import between, non_negative, param, positive
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios import evaluation
from espsim.hil.scenarios.kind import Maneuver, entry_speed_mps, ramp, road_mu
from espsim.plant.driver import CircleFollower, DriverInput, HeldAfter, SpeedHold
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.hil.scenarios.scenario import Scenario


@dataclass(frozen=True)
class BrakingInTurnParams:
    radius_m: float = param(between(10.0, 1000.0), "m", "the circle (ISO 7975: 100)")
    brake_bar: float = param(positive, "bar", "the driver's master-cylinder pressure")
    brake_start_s: float = param(positive, "s", "when the driver brakes (steady on the circle)")
    brake_ramp_s: float = param(positive, "s", "time to reach the pressure")
    direction: Literal["left", "right"] = param(doc="which way the circle turns", default="left")
    preview_s: float = param(positive, "s", "the driver's preview on the circle", default=1.0)
    after_s: float = param(non_negative, "s", "when after the brake the car is judged", 1.0)
    hold_speed: bool = param(
        doc="the driver holds the entry speed with the accelerator until the brake (then lifts "
        "off); false: the car coasts on the circle",
        default=True,
    )


def _driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: BrakingInTurnParams = s.params
    sign = 1.0 if p.direction == "left" else -1.0
    follower = CircleFollower(p.radius_m, v.wheelbase_m, v.body.steering_ratio, sign, p.preview_s)
    return DriverInput(
        s.name,
        entry_speed_mps(s),
        s.duration_s,
        brake_bar=ramp(p.brake_bar, p.brake_start_s, p.brake_ramp_s),
        mu=road_mu(s),
        follower=HeldAfter(follower, p.brake_start_s),
        pedal_follower=SpeedHold(entry_speed_mps(s), p.brake_start_s) if p.hold_speed else None,
    )


def _evaluate(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    if truth is None:
        return {"verdict": None, "reason": "needs the plant's speed and heading"}
    p: BrakingInTurnParams = s.params
    imu_t, yaw = trace.signal("IMU_YawRateAccel", "IMU_YawRate")
    _, ay = trace.signal("IMU_YawRateAccel", "IMU_LatAccel")
    t, vx, vy, r, psi, beta = (truth.array(k) for k in ("t", "vx", "vy", "r", "psi", "beta"))
    result = evaluation.braking_in_turn(
        t,
        vx,
        vy,
        r,
        psi,
        beta,
        imu_t - trace.start,
        yaw,
        ay,
        p.brake_start_s,
        p.after_s,
    )
    return {**result, "verdict": None}


BRAKING_IN_TURN = Maneuver(
    BrakingInTurnParams,
    _driver,
    _evaluate,
    "ISO 7975 braking in a turn: steady circle, then braking with the steering held",
)
