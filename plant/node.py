"""The plant as a CAN node: sensors out (SAS, IMU, WSS, HCU, EMS frames), ESP requests in.

A thin layer: frames in → codec → :class:`~plant.simulation.PlantSimulation` → sensors →
codec → frames out. ``poll(now)`` is driven by a clock (real time or stepped by a harness).
A bad frame never raises here: the codec counts and drops it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import can

from espsim.dbc import Codec
from espsim.dbc.secoc import SecOcReceiver
from espsim.dbc.spec import MessageSpec
from espsim.dbc.units import KPH_PER_MPS
from espsim.plant import ems
from espsim.plant.models.state import WHEEL_NAMES
from espsim.plant.sensors import Sensor
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import SensorError

REQUEST = "ESP_BrakeRequest"
TRANSMITTED = (
    "SAS_SteeringAngle",
    "IMU_YawRateAccel",
    "WSS_WheelSpeeds",
    "HCU_BrakePressure",
    ems.MESSAGE,  # the engine ECU (EMS), last: the others keep their slots
)


class PlantNode:
    """Runs a :class:`PlantSimulation` on a bus through the codec.

    ``seed`` seeds every sensor's noise. Frames go out at their DBC cycle times, staggered by
    ``stagger_s`` per message so they do not all leave in the same millisecond.
    """

    def __init__(
        self,
        bus: can.BusABC,
        codec: Codec,
        sim: PlantSimulation,
        seed: int = 0,
        stagger_s: float = 0.001,
    ) -> None:
        self.bus = bus
        self.codec = codec
        self.sim = sim
        self.tx = codec.transmitter()
        self.rx = codec.receiver()
        self.sent: dict[str, int] = dict.fromkeys(TRANSMITTED, 0)
        self.send_errors = 0
        net = codec.network
        self._specs = [net.message(name) for name in TRANSMITTED]
        self._next_due = {name: i * stagger_s for i, name in enumerate(TRANSMITTED)}
        self._next_send = 0.0
        """The earliest of ``_next_due``, s."""
        self.authenticator: SecOcReceiver | None = None
        """With ``--auth-key``: a secured request is obeyed only once its authenticator
        verified it (:mod:`espsim.dbc.secoc`)."""
        self._request_id = net.message(REQUEST).frame_id
        self._engine_request_id = net.message(ems.REQUEST).frame_id
        errors = sim.vehicle.sensors

        def sensor(message: str, signal: str, error: SensorError) -> Sensor:
            sig = net.message(message).signal(signal)
            return Sensor(error, sig.scale, sig.minimum, sig.maximum, f"{seed}:{signal}")

        self._swa = sensor("SAS_SteeringAngle", "SAS_SteeringWheelAngle", errors.steering_angle)
        rate_error = SensorError(0.0, 0.0, errors.steering_angle.latency_s)
        self._swa_rate = sensor("SAS_SteeringAngle", "SAS_SteeringWheelSpeed", rate_error)
        self._yaw = sensor("IMU_YawRateAccel", "IMU_YawRate", errors.yaw_rate)
        self._ay = sensor("IMU_YawRateAccel", "IMU_LatAccel", errors.lat_accel)
        self._ax = sensor("IMU_YawRateAccel", "IMU_LongAccel", errors.long_accel)
        self._wheel = [
            sensor("WSS_WheelSpeeds", f"WSS_Speed{w}", errors.wheel_speed) for w in WHEEL_NAMES
        ]
        self._pressure = [
            sensor("HCU_BrakePressure", f"HCU_Pressure{w}", errors.brake_pressure)
            for w in WHEEL_NAMES
        ]
        self._master = sensor(
            "HCU_BrakePressure", "HCU_MasterCylinderPressure", errors.brake_pressure
        )
        self._delayed = [(sensor, truth) for sensor, truth in self._truths() if sensor.delayed]
        """Sensors with a latency, each with its true value: sampled at every step."""

    # -- the node loop ---------------------------------------------------------------------
    def poll(self, now: float) -> None:
        """Take every pending frame, advance the car to ``now``, send the frames now due."""
        recv = self.bus.recv
        while (msg := recv(timeout=0.0)) is not None:
            self.on_frame(msg, now)
        sim = self.sim
        if self._delayed:  # sample what the delayed sensors see at every step
            delayed = self._delayed
            while sim.t + 0.5 * sim.dt <= now:
                sim.step()
                t = sim.t
                for sensor, truth in delayed:
                    sensor.observe(t, truth())
        else:
            sim.advance_to(now)
        if now + 1e-9 < self._next_send:
            return
        self.rx.update(now)  # the receive cycle: timeouts, E2E checks without new data
        next_due = self._next_due
        for spec in self._specs:
            due = next_due[spec.name]
            if now + 1e-9 >= due:
                self._send(spec, now)
                cycle = spec.cycle_time_s or 0.01
                while due <= now + 1e-9:  # next slot on the cycle grid; late polls skip slots
                    due += cycle
                next_due[spec.name] = due
        self._next_send = min(next_due.values())

    def next_deadline_s(self) -> float:
        """When the next frame is due, s (for a real-time loop that wants to be on time)."""
        return self._next_send

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Check one frame; a valid brake request goes to the hydraulics, a valid torque
        request to the engine ECU."""
        status = self.rx.receive(msg, now)
        if status is None or not status.trusted:
            return
        frame_id = msg.arbitration_id
        if self.authenticator is not None:  # a verified request's ID, from its authenticator
            frame_id = self.authenticator.accept(frame_id, msg.data)
        if frame_id == self._engine_request_id:
            engine = self.rx[ems.REQUEST]
            if not engine.usable:  # its E2E state machine is not VALID
                return
            e = engine.values
            self.sim.engine_request(now, bool(e["EngReq_Active"]), e["EngReq_TorqueReduction"])
        elif frame_id == self._request_id:
            request = self.rx[REQUEST]
            if not request.usable:  # its E2E state machine is not VALID
                return
            v = request.values
            self.sim.request(
                now,
                (
                    v["BrkReq_ControlFL"] == 1,
                    v["BrkReq_ControlFR"] == 1,
                    v["BrkReq_ControlRL"] == 1,
                    v["BrkReq_ControlRR"] == 1,
                ),
                (
                    v["BrkReq_PressureFL"],
                    v["BrkReq_PressureFR"],
                    v["BrkReq_PressureRL"],
                    v["BrkReq_PressureRR"],
                ),
            )

    def _truths(self) -> list[tuple[Sensor, Callable[[], float]]]:
        """Every sensor with the true value it measures (read from the simulation now)."""
        sim = self.sim
        radius = sim.vehicle.body.wheel_radius_m * KPH_PER_MPS

        def wheel(i: int) -> Callable[[], float]:
            return lambda: abs(sim.state.omega[i]) * radius  # speed, not direction

        def pressure(i: int) -> Callable[[], float]:
            return lambda: sim.pressures[i]

        return [
            (self._swa, sim.steering_wheel_deg),
            (self._swa_rate, sim.steering_wheel_rate),
            (self._yaw, lambda: math.degrees(sim.state.r)),
            (self._ay, lambda: sim.state.ay),
            (self._ax, lambda: sim.state.ax),
            *((self._wheel[i], wheel(i)) for i in range(4)),
            *((self._pressure[i], pressure(i)) for i in range(4)),
            (self._master, sim.master_cylinder_bar),
        ]

    # -- frames out ------------------------------------------------------------------------
    def frame_values(self, name: str, now: float) -> dict[str, float]:
        """Physical signal values the sensors report for message ``name`` at ``now``."""
        sim, s = self.sim, self.sim.state
        if name == "SAS_SteeringAngle":
            return {
                "SAS_Valid": 1,
                "SAS_SteeringWheelAngle": self._swa.measure(now, sim.steering_wheel_deg()),
                "SAS_SteeringWheelSpeed": self._swa_rate.measure(now, sim.steering_wheel_rate()),
            }
        if name == "IMU_YawRateAccel":
            return {
                "IMU_YawRateValid": 1,
                "IMU_LatAccelValid": 1,
                "IMU_LongAccelValid": 1,
                "IMU_YawRate": self._yaw.measure(now, math.degrees(s.r)),
                "IMU_LatAccel": self._ay.measure(now, s.ay),
                "IMU_LongAccel": self._ax.measure(now, s.ax),
            }
        if name == "WSS_WheelSpeeds":
            radius = sim.vehicle.body.wheel_radius_m * KPH_PER_MPS
            omega, wheel = s.omega, self._wheel
            return {
                "WSS_SpeedFL": wheel[0].measure(now, abs(omega[0]) * radius),
                "WSS_SpeedFR": wheel[1].measure(now, abs(omega[1]) * radius),
                "WSS_SpeedRL": wheel[2].measure(now, abs(omega[2]) * radius),
                "WSS_SpeedRR": wheel[3].measure(now, abs(omega[3]) * radius),
            }
        if name == "HCU_BrakePressure":
            p, pressure = sim.pressures, self._pressure
            return {
                "HCU_Valid": 1,
                "HCU_FailSafe": int(sim.watchdog.failsafe),
                "HCU_MasterCylinderPressure": self._master.measure(now, sim.master_cylinder_bar()),
                "HCU_PressureFL": pressure[0].measure(now, p[0]),
                "HCU_PressureFR": pressure[1].measure(now, p[1]),
                "HCU_PressureRL": pressure[2].measure(now, p[2]),
                "HCU_PressureRR": pressure[3].measure(now, p[3]),
            }
        if name == ems.MESSAGE:
            reducing = sim.engaged and sim.torque_request.reduction_pct > 0.0
            return ems.frame_values(sim.engine, sim.engaged, reducing)
        raise ValueError(f"the plant does not send {name}")

    def _send(self, spec: MessageSpec, now: float) -> None:
        msg = self.tx.encode(spec.name, self.frame_values(spec.name, now), timestamp=now)
        try:
            self.bus.send(msg)
        except can.CanError:
            self.send_errors += 1
            return
        self.sent[spec.name] += 1

    def summary(self) -> dict[str, object]:
        """Counts for reports: frames sent, receive verdicts, watchdog releases."""
        self.rx.update(self.sim.t)
        summary: dict[str, object] = {
            "sent": dict(self.sent),
            "send_errors": self.send_errors,
            "received": self.rx.summary(),
            "hcu_releases": list(self.sim.watchdog.events),
            "ems_request_timeouts": list(self.sim.torque_request.events),
            "simulated_s": self.sim.t,
        }
        if self.authenticator is not None:
            summary["authentication"] = self.authenticator.summary()
        return summary
