"""The ESP ECU as a CAN node: a 10 ms task driven by a clock, frames only through the codec.

The task's schedule (on the sensor cluster's frame or the 10 ms grid) and its deadline monitor
are :class:`~espsim.ecu.task.PeriodicTask`'s. Each cycle: apply timeouts, turn the usable
messages into :class:`~ecu.esp.EspInputs`, run the ECU algorithm (espsim's
:class:`~ecu.esp.EspFunction` unless another is given), send ``ESP_BrakeRequest`` and
``ESP_EngineRequest`` (every cycle), ``ESP_Status`` (every 2nd) and ``ESP_Monitor`` (every
10th).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

import can

from espsim.dbc import Codec, MessageState
from espsim.dbc.units import KPH_PER_MPS
from espsim.ecu.calibration import Calibration
from espsim.ecu.diagnostics import DtcMemory
from espsim.ecu.esp import EspFunction, EspInputs, EspOutputs, EspState, InputHealth
from espsim.ecu.interface import EcuAlgorithm, EcuFactory
from espsim.ecu.task import PERIOD_S, PeriodicTask
from espsim.ecu.uds.adapter import ecu_diagnostics
from espsim.ecu.uds.config import UdsConfig
from espsim.ecu.uds.link import UdsLink
from espsim.ecu.uds.server import UdsServer

log = logging.getLogger(__name__)

WHEELS = ("FL", "FR", "RL", "RR")
_WHEEL_SPEEDS = tuple(f"WSS_Speed{w}" for w in WHEELS)
_PRESSURES = tuple(f"HCU_Pressure{w}" for w in WHEELS)
_INPUTS = ("SAS_SteeringAngle", "IMU_YawRateAccel", "WSS_WheelSpeeds", "HCU_BrakePressure")
_ENGINE = "EMS_EngineTorque"
"""The engine ECU's message: watched for lost communication (U0100)."""


class EcuNode(PeriodicTask):
    """The ESP ECU on ``bus``; ``poll(now)`` is called by a clock-driven loop (≥ 100 Hz)."""

    def __init__(
        self,
        bus: can.BusABC,
        codec: Codec,
        calibration: Calibration,
        enabled: bool = True,
        period_s: float = PERIOD_S,
        sync_on: str | None = None,
        algorithm: EcuFactory | None = None,
        uds: UdsConfig | None = None,
    ) -> None:
        super().__init__(bus, codec, period_s, sync_on, "ESP")
        make: EcuFactory = EspFunction if algorithm is None else algorithm
        self.esp: EcuAlgorithm = make(calibration, enabled=enabled)
        """The ECU algorithm: espsim's ESP function unless ``algorithm`` (a factory called
        as ``algorithm(calibration, enabled=...)``, :mod:`espsim.ecu.interface`) is given."""
        self.last_output: EspOutputs | None = None
        self.on_cycle: Callable[[float, EspOutputs], None] | None = None
        """Called after every cycle with its time and outputs (traces, reports)."""
        net = codec.network
        self._specs = {
            name: net.message(name)
            for name in ("ESP_BrakeRequest", "ESP_EngineRequest", "ESP_Status", "ESP_Monitor")
        }
        self._invalid_wheel = [
            net.message("WSS_WheelSpeeds").signal(f"WSS_Speed{w}").to_physical(8191) for w in WHEELS
        ]
        self.uds = UdsLink(UdsServer(ecu_diagnostics(self), uds), net, bus.send)
        """UDS over ISO-TP (:mod:`espsim.ecu.uds.link`): diagnostic frames go to it, it runs
        after the task in every poll."""
        self._diag_ids = self.uds.ids

    def poll(self, now: float) -> None:
        super().poll(now)
        self.uds.poll(now)

    def close(self) -> None:
        self.uds.close()

    def on_frame(self, msg: can.Message, now: float) -> None:
        if msg.arbitration_id in self._diag_ids and not msg.is_extended_id:
            self.uds.on_frame(msg)
            return
        super().on_frame(msg, now)

    def run_cycle(self, now: float) -> None:
        start = time.perf_counter()
        self.rx.update(now)
        out: EspOutputs | None = None
        if self.fault is None:
            try:
                # typed as returning object: compiled code would otherwise reject a wrong
                # type with its own message before the check below names the algorithm
                step: Callable[[float, EspInputs], object] = self.esp.step
                result = step(now, self.inputs(now))
                if not isinstance(result, EspOutputs):
                    raise TypeError(
                        f"the ECU algorithm's step returned {type(result).__name__}, not EspOutputs"
                    )
                self.last_output = result
                self._send_outputs(now, result)
                out = result
            except Exception as exc:  # a bug must put the ESP in its safe state, not crash
                log.exception("ESP cycle failed at t=%.3f s: entering Fault", now)
                self.fault = f"{type(exc).__name__}: {exc}"
        if out is None:  # Fault latches for the rest of the run: zero requests, lamp on
            out = self._fault_output()
            self.last_output = out
            self._send_outputs(now, out)
        self.cycle_done(now, time.perf_counter() - start)
        if self.on_cycle is not None:
            self.on_cycle(now, out)

    # -- frames in -------------------------------------------------------------------------
    def inputs(self, now: float) -> EspInputs:
        """This cycle's inputs in SI units (the node's one conversion from the DBC's deg,
        deg/s and km/h): a message's signals only while its status is usable."""
        rx = self.rx
        sas, imu, wss, hcu = (rx[n] for n in _INPUTS)
        swa = swa_rate = yaw = ay = ax = None
        if sas.usable and sas.values["SAS_Valid"] == 1:
            swa = math.radians(sas.values["SAS_SteeringWheelAngle"])
            swa_rate = math.radians(sas.values["SAS_SteeringWheelSpeed"])
        if imu.usable:
            v = imu.values
            yaw = math.radians(v["IMU_YawRate"]) if v["IMU_YawRateValid"] == 1 else None
            ay = v["IMU_LatAccel"] if v["IMU_LatAccelValid"] == 1 else None
            ax = v["IMU_LongAccel"] if v["IMU_LongAccelValid"] == 1 else None
        wheels = None
        if wss.usable:
            v = wss.values
            wheels = tuple(
                None if v[name] == bad else v[name] / KPH_PER_MPS
                for name, bad in zip(_WHEEL_SPEEDS, self._invalid_wheel, strict=True)
            )
        pressures = master = None
        if hcu.usable and hcu.values["HCU_Valid"] == 1:
            v = hcu.values
            pressures = (v[_PRESSURES[0]], v[_PRESSURES[1]], v[_PRESSURES[2]], v[_PRESSURES[3]])
            master = v["HCU_MasterCylinderPressure"]
        # EspInputs(...) field by field, built as the tuple it is: the NamedTuple's own
        # __new__ is interpreted (0.3 µs a call from compiled code; six per cycle with _health)
        fields = (
            swa,  # steering_wheel_rad
            swa_rate,  # steering_wheel_rate_rad_s
            yaw,  # yaw_rate_rad_s
            ay,  # lat_accel_mps2
            ax,  # long_accel_mps2
            wheels,  # wheel_speeds_mps
            pressures,  # pressures_bar
            _health(sas, now),
            _health(imu, now),
            _health(wss, now),
            _health(hcu, now),
            master,  # master_cylinder_bar
            _health(rx[_ENGINE], now),  # ems
        )
        inputs: EspInputs = tuple.__new__(EspInputs, fields)
        return inputs

    # -- frames out ------------------------------------------------------------------------
    def _send_outputs(self, now: float, out: EspOutputs) -> None:
        c, p = out.controlled, out.targets_bar
        self._send(
            "ESP_BrakeRequest",
            now,
            {
                "BrkReq_ControlFL": int(c[0]),
                "BrkReq_ControlFR": int(c[1]),
                "BrkReq_ControlRL": int(c[2]),
                "BrkReq_ControlRR": int(c[3]),
                "BrkReq_PressureFL": p[0],
                "BrkReq_PressureFR": p[1],
                "BrkReq_PressureRL": p[2],
                "BrkReq_PressureRR": p[3],
            },
        )
        reduction = out.torque_reduction_pct
        self._send(
            "ESP_EngineRequest",
            now,
            {"EngReq_Active": int(reduction > 0.0), "EngReq_TorqueReduction": reduction},
        )
        if self.cycles % 2 == 0:
            self._send(
                "ESP_Status",
                now,
                {
                    "ESP_State": int(out.state),
                    "ESP_WarningLamp": int(out.warning_lamp),
                    "ESP_SideSlipAngle": math.degrees(out.side_slip_rad),
                    "ESP_YawRateRef": math.degrees(out.yaw_rate_ref_rad_s),
                    "ESP_YawMomentReq": out.yaw_moment_nm,
                    "ESP_VehicleSpeed": out.speed_mps * KPH_PER_MPS,
                    "ESP_ActiveDTCs": min(out.active_dtcs, 15),
                    "ESP_TorqueReduction": out.torque_reduction_pct,
                },
            )
        if self.cycles % 10 == 0:
            self._send("ESP_Monitor", now, self.monitor_values())

    def _send(self, name: str, now: float, values: dict[str, float]) -> None:
        self.send(self._specs[name], now, values)

    def _fault_output(self) -> EspOutputs:
        return EspOutputs(
            EspState.FAULT,
            True,
            False,
            (0.0, 0.0, 0.0, 0.0),
            0.0,
            0.0,
            0.0,
            0.0,
            0 if self._dtcs is None else len(self._dtcs.active()),
            0.0,
        )

    @property
    def _dtcs(self) -> DtcMemory | None:
        """The algorithm's DTC memory, where it has one."""
        dtcs = getattr(self.esp, "dtcs", None)
        return dtcs if isinstance(dtcs, DtcMemory) else None

    # -- reporting -------------------------------------------------------------------------
    def summary(self) -> dict[str, object]:
        return {
            **self.timing_summary(),
            "sent": dict(self.sent),
            "send_errors": self.send_errors,
            "received": self.rx.summary(),
            "dtcs": [] if self._dtcs is None else self._dtcs.snapshot(),
            "fault": self.fault,
        }


def _health(state: MessageState, now: float) -> InputHealth:
    age = None if state.timestamp is None else now - state.timestamp
    health: InputHealth = tuple.__new__(InputHealth, (age, state.timeout_s or 0.03))
    return health
