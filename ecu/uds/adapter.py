"""espsim's ECU node seen by the UDS server: :func:`ecu_diagnostics`.

Live values are the last cycle's outputs (speed, side slip, yaw-rate reference, ESP state)
and the last usable frames (IMU yaw rate and lateral acceleration, wheel speeds, the HCU's
pressures). The actuator test sets :attr:`EspFunction.actuator_test`: the ESP's own cycle
puts it into the brake request (:meth:`EspFunction._actuator_test`, only at standstill). A
reset makes a new algorithm of the same class from the same calibration (an algorithm without
``cal`` and ``enabled`` attributes is kept) and clears a latched Fault; the DTC memory is
handed over (non-volatile) and starts a new operation cycle.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

from espsim.dbc.units import KPH_PER_MPS
from espsim.ecu.diagnostics import DtcMemory
from espsim.ecu.esp import STANDSTILL_MPS, ActuatorTest, EspState
from espsim.ecu.uds.view import EcuDiagnostics, LiveValues

if TYPE_CHECKING:
    from espsim.ecu.node import EcuNode

log = logging.getLogger(__name__)

WHEELS = ("FL", "FR", "RL", "RR")


class NodeDiagnostics:
    """:class:`~espsim.ecu.uds.view.EcuDiagnostics` over an :class:`EcuNode`."""

    def __init__(self, node: EcuNode) -> None:
        self.node = node
        wss = node.codec.network.message("WSS_WheelSpeeds")
        self._invalid_wheel = [wss.signal(f"WSS_Speed{w}").to_physical(8191) for w in WHEELS]

    @property
    def dtcs(self) -> DtcMemory | None:
        dtcs = getattr(self.node.esp, "dtcs", None)
        return dtcs if isinstance(dtcs, DtcMemory) else None

    def live(self) -> LiveValues:
        node = self.node
        out = node.last_output
        rx = node.rx
        yaw = ay = None
        imu = rx["IMU_YawRateAccel"]
        if imu.usable:
            v = imu.values
            yaw = math.radians(v["IMU_YawRate"]) if v["IMU_YawRateValid"] == 1 else None
            ay = v["IMU_LatAccel"] if v["IMU_LatAccelValid"] == 1 else None
        wheels = None
        wss = rx["WSS_WheelSpeeds"]
        if wss.usable:
            speeds = [
                None if wss.values[f"WSS_Speed{w}"] == bad else wss.values[f"WSS_Speed{w}"]
                for w, bad in zip(WHEELS, self._invalid_wheel, strict=True)
            ]
            mps = [None if s is None else s / KPH_PER_MPS for s in speeds]
            wheels = (mps[0], mps[1], mps[2], mps[3])
        master = pressures = None
        hcu = rx["HCU_BrakePressure"]
        if hcu.usable and hcu.values["HCU_Valid"] == 1:
            master = hcu.values["HCU_MasterCylinderPressure"]
            p = [hcu.values[f"HCU_Pressure{w}"] for w in WHEELS]
            pressures = (p[0], p[1], p[2], p[3])
        return LiveValues(
            speed_mps=None if out is None else out.speed_mps,
            yaw_rate_rad_s=yaw,
            side_slip_rad=None if out is None else out.side_slip_rad,
            yaw_rate_ref_rad_s=None if out is None else out.yaw_rate_ref_rad_s,
            lat_accel_mps2=ay,
            esp_state=int(EspState.INIT if out is None else out.state),
            wheel_speeds_mps=wheels,
            master_cylinder_bar=master,
            wheel_pressures_bar=pressures,
        )

    def standstill(self) -> bool:
        out = self.node.last_output
        wheels = self.live().wheel_speeds_mps
        if out is None or wheels is None or abs(out.speed_mps) >= STANDSTILL_MPS:
            return False
        return all(w is not None and abs(w) < STANDSTILL_MPS for w in wheels)

    def reset(self) -> None:
        node = self.node
        old = node.esp
        dtcs = self.dtcs
        cal, enabled = getattr(old, "cal", None), getattr(old, "enabled", None)
        if cal is not None and isinstance(enabled, bool):
            new = type(old)(cal, enabled=enabled)  # type: ignore[call-arg]
            if dtcs is not None and isinstance(getattr(new, "dtcs", None), DtcMemory):
                new.dtcs = dtcs  # type: ignore[attr-defined]
            node.esp = new
        else:
            log.warning("ECU reset: %s cannot be made again; kept", type(old).__name__)
        if dtcs is not None:
            dtcs.new_operation_cycle()
        node.fault = None
        node.last_output = None

    def start_actuator_test(self, wheel: int, pressure_bar: float, end_s: float) -> bool:
        esp = self.node.esp
        if self.node.fault is not None or not hasattr(esp, "actuator_test"):
            return False
        esp.actuator_test = ActuatorTest(wheel, pressure_bar, end_s)
        return True

    def stop_actuator_test(self) -> None:
        if hasattr(self.node.esp, "actuator_test"):
            self.node.esp.actuator_test = None

    def actuator_test_running(self) -> bool:
        return getattr(self.node.esp, "actuator_test", None) is not None


def ecu_diagnostics(node: EcuNode) -> EcuDiagnostics:
    """The UDS server's view of ``node``."""
    return NodeDiagnostics(node)
