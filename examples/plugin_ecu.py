"""A user's ESP algorithm as an espsim plug-in: a yaw-rate P controller braking one front wheel.

Run it in the loop (the examples folder on the path):

    PYTHONPATH=examples espsim run --lockstep --ecu plugin_ecu:YawRateP
    PYTHONPATH=examples espsim series --ecu plugin_ecu:YawRateP

or install it with an entry point in your package's pyproject.toml and call it by name:

    [project.entry-points."espsim.ecus"]
    yaw-p = "plugin_ecu:YawRateP"

The interface: espsim calls ``YawRateP(calibration, enabled=...)`` once, then ``step(now,
inputs)`` every 10 ms with the decoded inputs in SI units (espsim.ecu.interface); the returned
EspOutputs become ESP_BrakeRequest, ESP_EngineRequest, ESP_Status and ESP_Monitor with their
counters and CRCs.
"""

from __future__ import annotations

import math

from espsim.ecu.calibration import Calibration
from espsim.ecu.esp import EspInputs, EspOutputs, EspState

GAIN_BAR_PER_RAD_S = 300.0
"""Front-wheel pressure per rad/s of yaw-rate error beyond the threshold."""
THRESHOLD_RAD_S = math.radians(3.0)
MAX_BAR = 80.0


class YawRateP:
    """Brakes the outer front wheel in oversteer, the inner rear in understeer."""

    def __init__(self, calibration: Calibration, *, enabled: bool = True) -> None:
        car = calibration.vehicle
        self.enabled = enabled
        self.wheelbase_m = car.wheelbase_m
        self.steering_ratio = car.steering_ratio
        self.understeer = car.understeer_gradient
        self.mu_g = calibration.reference.mu * 9.81

    def step(self, now: float, inputs: EspInputs) -> EspOutputs:
        wheels = inputs.wheel_speeds_mps
        speeds = [w for w in wheels or () if w is not None]
        vx = sum(speeds) / len(speeds) if speeds else 0.0
        yaw, swa = inputs.yaw_rate_rad_s, inputs.steering_wheel_rad
        target = [0.0, 0.0, 0.0, 0.0]
        r_ref = 0.0
        if self.enabled and yaw is not None and swa is not None and vx > 5.0:
            delta = swa / self.steering_ratio
            r_ref = vx * delta / (self.wheelbase_m + self.understeer * vx * vx)
            r_ref = max(-self.mu_g / vx, min(self.mu_g / vx, r_ref))  # the friction limit
            error = yaw - r_ref
            excess = abs(error) - THRESHOLD_RAD_S
            if excess > 0.0:
                pressure = min(MAX_BAR, GAIN_BAR_PER_RAD_S * excess)
                oversteer = abs(yaw) > abs(r_ref) and yaw * r_ref >= 0.0
                left_turn = (yaw if oversteer else r_ref) > 0.0
                if oversteer:  # the outer front wheel: right in a left turn
                    target[1 if left_turn else 0] = pressure
                else:  # the inner rear wheel: left in a left turn
                    target[2 if left_turn else 3] = pressure
        braking = any(p > 0.0 for p in target)
        if not self.enabled:
            state = EspState.OFF
        else:
            state = EspState.INTERVENING if braking else EspState.READY
        return EspOutputs(
            state=state,
            warning_lamp=False,
            request_active=braking,
            pressures_bar=tuple(target),  # type: ignore[arg-type]
            side_slip_rad=0.0,
            yaw_rate_ref_rad_s=r_ref,
            yaw_moment_nm=0.0,
            speed_mps=vx,
            active_dtcs=0,
            torque_reduction_pct=0.0,
            controlled=tuple(p > 0.0 for p in target),  # type: ignore[arg-type]
            targets_bar=tuple(target),  # type: ignore[arg-type]
        )
