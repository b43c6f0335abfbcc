"""The engine ECU (EMS) the plant emulates: the ESP's torque request and what the EMS reports.

Pure: the plant node hands it requests that passed the codec and sends its frame values.
The EMS obeys ``ESP_EngineRequest`` (a share of the driver's torque to remove) while valid
requests keep coming; after ``request_timeout_s`` without one it drops the reduction, so the
driver's torque returns, and records the time (as the HCU's watchdog does for brakes).
"""

from __future__ import annotations

from espsim.plant.drivetrain import RAD_S_PER_RPM, Drivetrain
from espsim.plant.hydraulics import RequestTimeout

REQUEST = "ESP_EngineRequest"
MESSAGE = "EMS_EngineTorque"


class TorqueRequestWatchdog:
    """Takes valid ESP torque requests; forgets them when they stop coming."""

    def __init__(self, timeout_s: float) -> None:
        self.timer = RequestTimeout(timeout_s)
        self.reduction_pct = 0.0
        """The torque reduction in force, % of the driver's torque."""
        self.events: list[float] = []
        """Times (s) at which a reduction was dropped because the requests stopped."""

    @property
    def last_valid_s(self) -> float | None:
        return self.timer.last_valid_s

    @property
    def timed_out(self) -> bool:
        """True while the requests have stopped (until the next valid one)."""
        return self.timer.expired

    def accept(self, now: float, active: bool, reduction_pct: float) -> None:
        """A request that passed every E2E and range check arrived at ``now``."""
        self.timer.accept(now)
        self.reduction_pct = reduction_pct if active else 0.0

    def reduction(self, now: float) -> float:
        """The reduction to apply at ``now``, % (0 once the requests have stopped)."""
        if self.timer.expires(now):
            if self.reduction_pct > 0.0:
                self.events.append(now)
            self.reduction_pct = 0.0
        return self.reduction_pct


def frame_values(engine: Drivetrain, engaged: bool, reducing: bool) -> dict[str, float]:
    """``EMS_EngineTorque``'s signals: actual and driver's torque (N·m), pedal (%), engine
    speed (rpm), whether a reduction is obeyed and whether the drivetrain is engaged."""
    return {
        "EMS_TorqueReductionActive": int(reducing),
        "EMS_Engaged": int(engaged),
        "EMS_ActualTorque": engine.torque_nm,
        "EMS_DriverTorque": engine.driver_nm,
        "EMS_PedalPosition": engine.pedal_pct,
        "EMS_EngineSpeed": engine.speed / RAD_S_PER_RPM,
    }
