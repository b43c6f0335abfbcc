"""ECU algorithms and components written as a user would: against espsim.ecu.interface only,
without subclassing espsim's own. Loaded by the tests as ``user_ecus:Name`` (tests/support is
on the path) or passed as classes."""

from __future__ import annotations

from espsim.ecu.calibration import Calibration
from espsim.ecu.control import Command
from espsim.ecu.esp import EspInputs, EspOutputs, EspState
from espsim.ecu.model import Bicycle
from espsim.ecu.reference import Target

HOLD_BAR = 20.0
"""The front-left target pressure of :class:`HoldFrontLeft`, bar."""


class HoldFrontLeft:
    """Holds the front-left wheel at ``HOLD_BAR`` from 0.5 s on; counts its cycles."""

    def __init__(self, calibration: Calibration, *, enabled: bool = True) -> None:
        self.enabled = enabled
        self.cycles = 0
        self.last_inputs: EspInputs | None = None

    def step(self, now: float, inputs: EspInputs) -> EspOutputs:
        self.cycles += 1
        self.last_inputs = inputs
        speed = inputs.wheel_speeds_mps[2] if inputs.wheel_speeds_mps else None
        braking = self.enabled and now >= 0.5
        return EspOutputs(
            state=EspState.INTERVENING if braking else EspState.READY,
            warning_lamp=False,
            request_active=braking,
            pressures_bar=(HOLD_BAR if braking else 0.0, 0.0, 0.0, 0.0),
            side_slip_rad=0.0,
            yaw_rate_ref_rad_s=0.0,
            yaw_moment_nm=0.0,
            speed_mps=speed or 0.0,
            active_dtcs=0,
            torque_reduction_pct=0.0,
            controlled=(braking, False, False, False),
            targets_bar=(HOLD_BAR if braking else 0.0, 0.0, 0.0, 0.0),
        )


class RaisesAfter(HoldFrontLeft):
    """Brakes like :class:`HoldFrontLeft`, then raises at 1.0 s."""

    def step(self, now: float, inputs: EspInputs) -> EspOutputs:
        if now >= 1.0:
            raise RuntimeError("user bug at 1 s")
        return super().step(now, inputs)


class ReturnsDict(HoldFrontLeft):
    """Returns a dict instead of EspOutputs."""

    def step(self, now: float, inputs: EspInputs) -> EspOutputs:
        return {"state": 1}  # type: ignore[return-value]


def broken_factory(calibration: Calibration, *, enabled: bool = True) -> HoldFrontLeft:
    raise ValueError("no licence key")


class NoYawMoment:
    """A yaw controller (``[controller] yaw_controller``) that never intervenes; counts calls."""

    calls = 0

    def __init__(self, calibration: Calibration, model: Bicycle) -> None:
        self.intervening = False

    def reset(self) -> None:
        self.intervening = False

    def step(
        self,
        now: float,
        vx: float,
        vy: float,
        r: float,
        beta: float,
        ref: Target,
        allowed: bool,
        may_enter: bool = True,
    ) -> Command:
        NoYawMoment.calls += 1
        return Command(0.0, False, False)


class ZeroSideSlip:
    """A side-slip estimator (``[estimator] side_slip``) that reads 0."""

    def __init__(self, model: Bicycle) -> None:
        self.vy = 0.0
        self.weight = 0.0

    def step(
        self, dt: float, vx: float, delta: float, yaw_rate: float, ay: float, mu: float = 1.0
    ) -> float:
        return 0.0
