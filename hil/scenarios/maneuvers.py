"""The manoeuvre kinds a scenario file can name: each one's parameters, how it drives the car
and how its run is evaluated (the registry :data:`MANEUVERS`, name → :class:`Maneuver`)."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from espsim.dbc.errors import ParameterError
from espsim.dbc.paramfile import above_below, between, non_negative, param, positive
from espsim.dbc.units import GRAVITY, KPH_PER_MPS
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios import evaluation, launch
from espsim.hil.scenarios.braking import SPLIT_MU_BRAKING, STRAIGHT_BRAKING
from espsim.hil.scenarios.kind import Maneuver, entry_speed_mps, road_mu
from espsim.hil.scenarios.ramp_and_hold import RAMP_AND_HOLD
from espsim.hil.scenarios.soak import SOAK
from espsim.hil.scenarios.turn_braking import BRAKING_IN_TURN
from espsim.plant.driver import (
    DriverInput,
    MuChange,
    PathFollower,
    SineWithDwell,
    StepSteer,
)
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.hil.scenarios.scenario import Scenario


# -- manoeuvre parameters ---------------------------------------------------------------------
@dataclass(frozen=True)
class StepSteerParams:
    angle_deg: float = param(doc="steering-wheel step, deg (positive left)")
    start_s: float = param(non_negative, "s")
    rate_deg_s: float = param(positive, "deg/s", "ramp rate of the step (ISO 7401: ≥ 200)")


@dataclass(frozen=True)
class SlowlyIncreasingSteerParams:
    rate_deg_s: float = param(positive, "deg/s", "FMVSS 126: 13.5")
    start_s: float = param(non_negative, "s")
    max_deg: float = param(positive, "deg", "stop increasing here")


@dataclass(frozen=True)
class SineWithDwellParams:
    frequency_hz: float = param(positive, "Hz", "FMVSS 126: 0.7")
    dwell_s: float = param(non_negative, "s", "FMVSS 126: 0.5")
    start_s: float = param(non_negative, "s")
    direction: Literal["left", "right"] = param(doc="initial steer direction")
    amplitude_deg: float | None = param(positive, "deg", "absolute amplitude", default=None)
    amplitude_a: float | None = param(
        positive, "A", "amplitude as a multiple of A (the angle for 0.3 g)", default=None
    )
    max_amplitude_deg: float = param(positive, "deg", "cap (FMVSS 126: 270)", default=270.0)


@dataclass(frozen=True)
class DoubleLaneChangeParams:
    vehicle_width_m: float = param(positive, "m", "sets the ISO 3888-2 lane widths")
    start_x_m: float = param(non_negative, "m", "where the first lane section begins")
    preview_s: float = param(positive, "s", "the driver's preview time")


@dataclass(frozen=True)
class MuJumpParams:
    mu_before: float = param(above_below(0.0, 2.0), "-", "road friction before the change")
    mu_after: float = param(above_below(0.0, 2.0), "-", "road friction after it")
    at_s: float = param(positive, "s", "when the friction changes under the car")
    steering_wheel_deg: float = param(
        between(-720.0, 720.0), "deg", "a constant steering-wheel angle (0: straight)", 0.0
    )
    steer_start_s: float = param(non_negative, "s", "when the driver starts steering", 0.5)
    steer_rate_deg_s: float = param(
        positive, "deg/s", "how fast the driver turns the wheel to the angle", 100.0
    )
    max_side_slip_deg: float = param(
        positive, "deg", "verdict: the largest |β| after the change (truth)", 5.0
    )


def _can(trace: Trace) -> dict[str, np.ndarray]:
    """Steering, yaw rate and ay from the recorded frames, times from the first frame."""
    t0 = trace.start
    t, swa = trace.signal("SAS_SteeringAngle", "SAS_SteeringWheelAngle")
    ti, yaw = trace.signal("IMU_YawRateAccel", "IMU_YawRate")
    _, ay = trace.signal("IMU_YawRateAccel", "IMU_LatAccel")
    return {"t": t - t0, "swa": swa, "ti": ti - t0, "yaw": yaw, "ay": ay}


# step steer
def _step_driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: StepSteerParams = s.params
    return DriverInput(
        s.name,
        entry_speed_mps(s),
        s.duration_s,
        StepSteer(p.angle_deg, p.start_s, p.rate_deg_s),
        mu=road_mu(s),
    )


def _step_eval(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    c = _can(trace)
    yaw = np.interp(c["t"], c["ti"], c["yaw"])
    return {**evaluation.step_response(c["t"], c["swa"], yaw, c["ti"], c["ay"]), "verdict": None}


# slowly increasing steer
def _sis_driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: SlowlyIncreasingSteerParams = s.params

    def steer(t: float) -> float:
        return min(p.max_deg, max(0.0, (t - p.start_s) * p.rate_deg_s))

    return DriverInput(s.name, entry_speed_mps(s), s.duration_s, steer, mu=road_mu(s))


def _sis_eval(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    c = _can(trace)
    return {**evaluation.reference_amplitude(c["t"], c["swa"], c["ti"], c["ay"]), "verdict": None}


# sine with dwell
def _swd_driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: SineWithDwellParams = s.params
    amplitude, _ = s.amplitude_deg(v)
    assert amplitude is not None
    sign = 1.0 if p.direction == "left" else -1.0
    profile = SineWithDwell(sign * amplitude, p.frequency_hz, p.dwell_s, p.start_s)
    return DriverInput(s.name, entry_speed_mps(s), s.duration_s, profile, mu=road_mu(s))


def _swd_eval(s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle) -> dict[str, Any]:
    c = _can(trace)
    amplitude, a_ref = s.amplitude_deg(v)
    assert amplitude is not None
    yaw = np.interp(c["t"], c["ti"], c["yaw"])
    return evaluation.fmvss126(c["t"], c["swa"], yaw, c["ti"], c["ay"], amplitude, a_ref)


# double lane change (ISO 3888-2)
def lane_change_sections(
    p: DoubleLaneChangeParams,
) -> tuple[list[tuple[float, float, float, float]], float]:
    """ISO 3888-2 sections as (x start, x end, centre y, half width); and the lateral offset."""
    w = p.vehicle_width_m
    width1, width3, width5 = 1.1 * w + 0.25, w + 1.0, 1.3 * w + 0.25
    offset = width1 / 2.0 + 1.0 + width3 / 2.0
    x0 = p.start_x_m
    lanes = [
        (x0, x0 + 12.0, 0.0, width1 / 2.0),
        (x0 + 25.5, x0 + 36.5, offset, width3 / 2.0),
        (x0 + 49.0, x0 + 61.0, 0.0, width5 / 2.0),
    ]
    return lanes, offset


def lane_change_path(p: DoubleLaneChangeParams) -> Callable[[float], float]:
    """A smooth centreline through the lanes (cosine transitions in the open sections)."""
    lanes, offset = lane_change_sections(p)
    (_, a_end, _, _), (b_start, b_end, _, _), (c_start, _, _, _) = lanes

    def y(x: float) -> float:
        if x <= a_end:
            return 0.0
        if x < b_start:
            return offset * 0.5 * (1.0 - math.cos(math.pi * (x - a_end) / (b_start - a_end)))
        if x <= b_end:
            return offset
        if x < c_start:
            return offset * 0.5 * (1.0 + math.cos(math.pi * (x - b_end) / (c_start - b_end)))
        return 0.0

    return y


def _lane_change_driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: DoubleLaneChangeParams = s.params
    follower = PathFollower(lane_change_path(p), v.wheelbase_m, v.body.steering_ratio, p.preview_s)
    return DriverInput(s.name, entry_speed_mps(s), s.duration_s, mu=road_mu(s), follower=follower)


def _lane_change_eval(
    s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle
) -> dict[str, Any]:
    if truth is None:
        return {"verdict": None, "reason": "needs the plant's positions"}
    p: DoubleLaneChangeParams = s.params
    lanes, _ = lane_change_sections(p)
    x, y = truth.array("x"), truth.array("y")
    centre = np.zeros_like(x)
    half = np.full_like(x, -1.0)
    for start, end, c, h in lanes:
        m = (x >= start) & (x <= end)
        centre[m], half[m] = c, h
    return evaluation.lane_keeping(x, y, centre, half, p.vehicle_width_m / 2.0, lanes[-1][1])


def _mu_jump_driver(s: Scenario, v: Vehicle) -> DriverInput:
    p: MuJumpParams = s.params
    steering = StepSteer(p.steering_wheel_deg, p.steer_start_s, p.steer_rate_deg_s)
    friction = MuChange(p.mu_before, p.mu_after, p.at_s)
    return DriverInput(s.name, entry_speed_mps(s), s.duration_s, steering, mu=friction)


def _mu_jump_eval(
    s: Scenario, trace: Trace, truth: TruthTrace | None, v: Vehicle
) -> dict[str, Any]:
    if truth is None:
        return {"verdict": None, "reason": "needs the plant's side slip"}
    p: MuJumpParams = s.params
    imu_t, yaw = trace.signal("IMU_YawRateAccel", "IMU_YawRate")
    _, ay = trace.signal("IMU_YawRateAccel", "IMU_LatAccel")
    result = evaluation.mu_jump(truth.array("t"), truth.array("beta"), imu_t, yaw, ay, p.at_s)
    worst = result.get("max_side_slip_after_deg")
    verdict = None if worst is None else ("pass" if worst <= p.max_side_slip_deg else "fail")
    return {**result, "verdict": verdict}


MANEUVERS: dict[str, Maneuver] = {
    "step-steer": Maneuver(
        StepSteerParams,
        _step_driver,
        _step_eval,
        "ISO 7401 step steer: response times and overshoot",
    ),
    "slowly-increasing-steer": Maneuver(
        SlowlyIncreasingSteerParams,
        _sis_driver,
        _sis_eval,
        "FMVSS 126 slowly increasing steer: the angle A for 0.3 g",
    ),
    "sine-with-dwell": Maneuver(
        SineWithDwellParams,
        _swd_driver,
        _swd_eval,
        "FMVSS 126 sine with dwell: yaw-rate ratios, displacement",
    ),
    "double-lane-change": Maneuver(
        DoubleLaneChangeParams,
        _lane_change_driver,
        _lane_change_eval,
        "ISO 3888-2 double lane change with a path-following driver",
    ),
    "split-mu-braking": SPLIT_MU_BRAKING,
    "straight-braking": STRAIGHT_BRAKING,
    "mu-jump": Maneuver(
        MuJumpParams,
        _mu_jump_driver,
        _mu_jump_eval,
        "the road friction changes under the car: yaw rate, ay and side slip around it",
    ),
    "launch": Maneuver(
        launch.LaunchParams,
        launch.driver,
        launch.evaluate,
        "full throttle from standstill: driven-wheel slip, acceleration, yaw",
    ),
    "braking-in-turn": BRAKING_IN_TURN,
    "ramp-and-hold": RAMP_AND_HOLD,
    "soak": SOAK,
}


# -- the reference amplitude A ------------------------------------------------------------
@functools.lru_cache(maxsize=32)
def reference_amplitude(vehicle: Vehicle, speed_kph: float = 80.0) -> float:
    """FMVSS 126's A for ``vehicle``: slowly increasing steer at 80 km/h on the plant alone.

    Uses the plant's true lateral acceleration (the regression of S7.6); raises when the road
    cannot give 0.375 g.
    """
    rate = 13.5
    driver = DriverInput(
        "slowly increasing steer",
        speed_kph / KPH_PER_MPS,
        20.0,
        lambda t: max(0.0, (t - 0.5) * rate),
    )
    sim = PlantSimulation(vehicle, driver)
    swa: list[float] = []
    ay: list[float] = []

    def record(t: float, s: Any, u: Any) -> None:
        swa.append(sim.steering_wheel_deg())
        ay.append(s.ay)

    sim.on_step = record
    while sim.t < driver.duration_s and (not ay or abs(ay[-1]) < 0.45 * GRAVITY):
        sim.step()
    t = np.arange(len(swa)) * sim.dt
    result = evaluation.reference_amplitude(t, np.array(swa), t, np.array(ay))
    if result["reference_amplitude_deg"] is None:
        raise ParameterError(
            vehicle.name,
            "road.mu",
            "the slowly increasing steer cannot reach 0.375 g on this road, "
            "so A is undefined: give the sine with dwell an amplitude_deg",
        )
    return float(result["reference_amplitude_deg"])
