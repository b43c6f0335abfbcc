"""What the UDS server reads from and asks of the ECU (:class:`EcuDiagnostics`). Pure.

:func:`espsim.ecu.uds.adapter.ecu_diagnostics` implements it for espsim's ECU node; tests
implement it with a plain object.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from espsim.ecu.diagnostics import DtcMemory


class LiveValues(NamedTuple):
    """The ECU's present values in SI units; None where the ECU has no usable value."""

    speed_mps: float | None
    """the ESP's vehicle-speed estimate"""
    yaw_rate_rad_s: float | None
    """the yaw-rate sensor (IMU)"""
    side_slip_rad: float | None
    """the ESP's side-slip estimate"""
    yaw_rate_ref_rad_s: float | None
    """the ESP's yaw-rate reference"""
    lat_accel_mps2: float | None
    esp_state: int
    """ESP_State (:class:`~espsim.ecu.esp.EspState`)"""
    wheel_speeds_mps: tuple[float | None, float | None, float | None, float | None] | None
    """FL FR RL RR"""
    master_cylinder_bar: float | None
    wheel_pressures_bar: tuple[float, float, float, float] | None
    """FL FR RL RR, as the HCU reports them"""


NO_VALUES = LiveValues(None, None, None, None, None, 0, None, None, None)


class EcuDiagnostics(Protocol):
    """The ECU as the UDS server sees it (times are the ECU's clock, s)."""

    @property
    def dtcs(self) -> DtcMemory | None:
        """The DTC memory (None: the ECU algorithm keeps none)."""
        ...

    def live(self) -> LiveValues:
        """The values of the last 10 ms cycle."""
        ...

    def standstill(self) -> bool:
        """The car stands (the ESP's speed estimate below its standstill threshold)."""
        ...

    def reset(self) -> None:
        """Restart the ESP function as after power-on (the DTC memory is kept: it is
        non-volatile; a new operation cycle starts)."""
        ...

    def start_actuator_test(self, wheel: int, pressure_bar: float, end_s: float) -> bool:
        """Request ``pressure_bar`` on ``wheel`` (0..3, FL FR RL RR) until ``end_s``, then
        release; False if the ECU cannot (not at standstill, no ESP function)."""
        ...

    def stop_actuator_test(self) -> None:
        """Release at once (the next cycle's request leaves the wheel to the driver)."""
        ...

    def actuator_test_running(self) -> bool:
        """The actuator test still holds its wheel (False once ended, stopped or aborted)."""
        ...
