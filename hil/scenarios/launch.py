"""The ``launch`` manoeuvre: full throttle from standstill (or a low speed), straight ahead, on
one friction or split μ. Its parameters, its driver and its evaluation (the registry entry is
in :mod:`~espsim.hil.scenarios.maneuvers`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from espsim.dbc.paramfile import above_below, between, non_negative, param, positive
from espsim.dbc.units import KPH_PER_MPS
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios import evaluation
from espsim.plant.driver import DriverInput, SplitMu
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.hil.scenarios.scenario import Scenario

WHEELS = ("FL", "FR", "RL", "RR")
DRIVEN = {"FWD": ("FL", "FR"), "RWD": ("RL", "RR"), "AWD": WHEELS}


@dataclass(frozen=True)
class LaunchParams:
    throttle_pct: float = param(between(0.0, 100.0), "%", "accelerator pedal (100: full)")
    throttle_start_s: float = param(non_negative, "s", "when the driver presses the pedal")
    throttle_ramp_s: float = param(positive, "s", "time the pedal takes to get there")
    target_speed_kph: float = param(positive, "km/h", "the acceleration is also given up to it")
    mu_left: float | None = param(
        above_below(0.0, 2.0),
        "-",
        "split μ: left wheels (with mu_right; checked on loading)",
        default=None,
    )
    mu_right: float | None = param(
        above_below(0.0, 2.0), "-", "split μ: right wheels (with mu_left)", default=None
    )


def driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: LaunchParams = s.params

    def throttle(t: float) -> float:
        return p.throttle_pct * min(1.0, max(0.0, (t - p.throttle_start_s) / p.throttle_ramp_s))

    if p.mu_left is not None and p.mu_right is not None:
        mu: Any = SplitMu(p.mu_left, p.mu_right)
    elif s.mu is not None:
        mu_all = s.mu
        mu = lambda t: (mu_all, mu_all, mu_all, mu_all)  # noqa: E731
    else:
        mu = lambda t: None  # noqa: E731
    speed = s.initial_speed_kph / KPH_PER_MPS
    return DriverInput(s.name, speed, s.duration_s, mu=mu, throttle_pct=throttle)


def evaluate(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    if truth is None:
        return {"verdict": None, "reason": "needs the plant's speed"}
    p: LaunchParams = s.params
    driven = DRIVEN[v.drivetrain.layout]
    wheels = [trace.signal("WSS_WheelSpeeds", f"WSS_Speed{w}") for w in driven]
    imu_t, yaw = trace.signal("IMU_YawRateAccel", "IMU_YawRate")
    result = evaluation.launch(
        truth.array("t"),
        truth.array("vx"),
        truth.array("psi"),
        p.throttle_start_s,
        p.target_speed_kph,
        wheels[0][0],
        [values for _, values in wheels],
        imu_t,
        yaw,
    )
    return {**result, "driven_wheels": "+".join(driven), "verdict": None}
