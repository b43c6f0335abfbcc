#!/usr/bin/env python3
"""An ESP ECU written outside espsim: only python-can and cantools, no espsim import.

A starting point for putting your own ECU on espsim's bus. It reads espsim's DBC, checks the
AUTOSAR E2E profile 2 protection of every sensor frame it receives (CRC-8H2F over bytes 1..n-1
plus the data ID its alive counter picks from the message's ``E2E_DataIDList`` attribute;
counter in the low nibble of byte 1), keeps its own alive counters and CRCs for what it sends,
and runs a simple yaw controller every 10 ms: the yaw rate is compared with a reference from
the steering angle (a linear bicycle model, limited by the friction), and an excess yaw rate
brakes the front wheel that turns the car back (clockwise yaw moment: front right; counter-
clockwise: front left), in proportion to the error.

Run it in the loop (from a checkout; espsim starts it once the bus is up and replaces {bus}
by python-can's bus arguments)::

    espsim run --scenario sine-with-dwell --ecu-command "python examples/external_ecu.py {bus}"

or start it yourself on the bus an ``espsim run --ecu external`` prints. The bus comes from
python-can's command-line arguments (``-i``, ``-c``, ``--bus-kwargs``) or, without them, from
python-can's configuration: the environment variables ``CAN_INTERFACE``, ``CAN_CHANNEL``,
``CAN_CONFIG`` (which espsim sets) or a config file. ``--dbc`` defaults to ``dbc/esp.dbc`` of
the checkout this file is in; with espsim installed from a package, give
``--dbc "$(python -c 'from espsim.dbc import DBC_PATH; print(DBC_PATH)')"``.

On SIGTERM or SIGINT it stops and prints its counts (cycles, frames sent, frames rejected
by the E2E checks, interventions) as one JSON line on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path

import can
import can.cli
import cantools
from cantools.autosar.end_to_end import compute_profile2_crc

PERIOD_S = 0.010
INPUTS = ("SAS_SteeringAngle", "IMU_YawRateAccel", "WSS_WheelSpeeds", "HCU_BrakePressure")
TIMEOUT_S = 0.05
"""s: an input older than this is not used (5 cycles of a 10 ms message)."""
MAX_DELTA_COUNTER = 3
"""The largest alive-counter step accepted (2..3: frames lost, data still used)."""
READY, INTERVENING, DEGRADED = 1, 2, 3
"""ESP_State values (the DBC's value table)."""


class E2EChannel:
    """Profile 2 for one message: the sender's alive counter, the receiver's checks."""

    def __init__(self, message: cantools.database.can.Message) -> None:
        self.message = message
        text = message.dbc.attributes["E2E_DataIDList"].value
        self.data_ids = [int(x, 0) for x in str(text).replace(",", " ").split()]
        assert len(self.data_ids) == 16, message.name
        self.counter = 0
        self.last: int | None = None
        self.rejected: dict[str, int] = {}

    def crc(self, payload: bytes | bytearray) -> int:
        crc = compute_profile2_crc(bytes(payload), self.data_ids[payload[1] & 0x0F])
        assert crc is not None
        return crc

    def encode(self, values: dict[str, float]) -> bytearray:
        """Encode ``values`` (physical, clamped to the DBC ranges) with counter and CRC."""
        signals = self.message.signals
        crc_name = next(s.name for s in signals if s.name.endswith("_CRC"))
        counter_name = next(s.name for s in signals if s.name.endswith("_Counter"))
        data = {crc_name: 0, counter_name: self.counter}
        for sig in signals:
            if sig.name in data:
                continue
            value = values.get(sig.name, 0.0)
            lo = sig.minimum if sig.minimum is not None else value
            hi = sig.maximum if sig.maximum is not None else value
            data[sig.name] = min(max(value, lo), hi)
        payload = bytearray(self.message.encode(data, strict=False))
        payload[0] = self.crc(payload)
        self.counter = (self.counter + 1) % 16
        return payload

    def check(self, payload: bytearray) -> bool:
        """A received frame's CRC and counter; False (and counted) when it must not be used."""
        if len(payload) != self.message.length:
            return self._reject("wrong dlc")
        if self.crc(payload) != payload[0]:
            return self._reject("wrong crc")
        counter = payload[1] & 0x0F
        last, self.last = self.last, counter
        if last is None:
            return True
        delta = (counter - last) % 16
        if delta == 0:
            return self._reject("repeated counter")
        if delta > MAX_DELTA_COUNTER:
            return self._reject("wrong sequence")
        return True

    def _reject(self, why: str) -> bool:
        self.rejected[why] = self.rejected.get(why, 0) + 1
        return False


class YawController:
    """Yaw-rate error → brake pressure on one front wheel (a P controller with a dead band)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args

    def reference(self, speed_mps: float, steering_wheel_deg: float) -> float:
        """The driver's wish (rad/s): the linear bicycle model's steady yaw rate, at most what
        the friction allows (``ay_max`` / speed)."""
        a = self.args
        delta = math.radians(steering_wheel_deg) / a.steering_ratio
        r = speed_mps * delta / (a.wheelbase + a.understeer * speed_mps**2)
        limit = a.ay_max / max(speed_mps, 1.0)
        return max(-limit, min(limit, r))

    def pressures(self, yaw_error_deg_s: float) -> tuple[float, float]:
        """(front left, front right) bar for ``yaw rate − reference`` (deg/s)."""
        a = self.args
        excess = abs(yaw_error_deg_s) - a.dead_band
        if excess <= 0.0:
            return 0.0, 0.0
        p = min(a.max_pressure, a.gain * excess)
        # too much counter-clockwise yaw (error > 0): brake the front right wheel
        return (0.0, p) if yaw_error_deg_s > 0.0 else (p, 0.0)


def main(argv: list[str] | None = None) -> int:
    here = Path(__file__).resolve().parent
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", type=Path, default=here.parent / "dbc" / "esp.dbc")
    parser.add_argument("--wheelbase", type=float, default=2.66, help="m (sedan)")
    parser.add_argument("--steering-ratio", type=float, default=15.5, help="(sedan)")
    parser.add_argument(
        "--understeer", type=float, default=0.00038, help="rad/(m/s^2) (sedan: espsim analyze)"
    )
    parser.add_argument("--ay-max", type=float, default=8.5, help="m/s^2, the reference's limit")
    parser.add_argument("--dead-band", type=float, default=3.0, help="deg/s of yaw-rate error")
    parser.add_argument("--gain", type=float, default=10.0, help="bar per deg/s beyond it")
    parser.add_argument("--max-pressure", type=float, default=150.0, help="bar")
    parser.add_argument("--min-speed", type=float, default=15.0, help="km/h: below, no braking")
    parser.add_argument("--duration", type=float, help="s: stop after this long")
    can.cli.add_bus_arguments(parser)
    args = parser.parse_args(argv)
    if not args.dbc.exists():
        parser.error(f"no DBC at {args.dbc}: give --dbc PATH (espsim's dbc/esp.dbc)")

    db = cantools.database.load_file(str(args.dbc))
    protected = [m for m in db.messages if "E2E_DataIDList" in m.dbc.attributes]  # not DIAG_*
    channels = {m.name: E2EChannel(m) for m in protected}
    by_id = {m.frame_id: channels[m.name] for m in protected}
    controller = YawController(args)
    stop = False

    def on_signal(signum: int, frame: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    latest: dict[str, tuple[float, dict[str, float]]] = {}
    counts = {"cycles": 0, "sent": 0, "send_errors": 0, "intervening_cycles": 0}
    cycle_ms: list[float] = []
    state = READY
    seen = False
    try:
        bus = can.cli.create_bus_from_namespace(args)
    except argparse.ArgumentError as exc:  # python-can wraps the cause
        print(f"external_ecu: cannot open the bus: {exc.__cause__ or exc}", file=sys.stderr)
        return 2
    try:
        start = next_cycle = time.monotonic()
        while not stop and (args.duration is None or time.monotonic() - start < args.duration):
            timeout = next_cycle - time.monotonic()
            msg = bus.recv(timeout=max(0.0, timeout))
            now = time.monotonic()
            if msg is not None and not msg.is_error_frame and not msg.is_remote_frame:
                channel = by_id.get(msg.arbitration_id)
                if (
                    channel is not None
                    and channel.message.name in INPUTS
                    and channel.check(msg.data)
                ):
                    latest[channel.message.name] = (
                        now,
                        db.decode_message(msg.arbitration_id, msg.data, decode_choices=False),
                    )
            if now < next_cycle:
                continue
            next_cycle += PERIOD_S
            if next_cycle < now:  # a cycle missed: stay on the grid from now
                next_cycle = now + PERIOD_S
            t0 = time.perf_counter()
            fresh = {n: v for n, (t, v) in latest.items() if now - t <= TIMEOUT_S}
            front = (0.0, 0.0)
            speed = ref = 0.0
            if all(n in fresh for n in INPUTS[:3]):
                wss = fresh["WSS_WheelSpeeds"]
                speed_kph = max(wss[f"WSS_Speed{w}"] for w in ("FL", "FR", "RL", "RR"))
                speed = speed_kph / 3.6
                ref = controller.reference(
                    speed, fresh["SAS_SteeringAngle"]["SAS_SteeringWheelAngle"]
                )
                yaw = fresh["IMU_YawRateAccel"]["IMU_YawRate"]
                if speed_kph >= args.min_speed:
                    front = controller.pressures(yaw - math.degrees(ref))
                state = INTERVENING if max(front) > 0.0 else READY
            else:
                state = DEGRADED  # an input missing or rejected: no intervention
            counts["intervening_cycles"] += state == INTERVENING
            frames = [
                (
                    "ESP_BrakeRequest",
                    {
                        "BrkReq_ControlFL": int(front[0] > 0.0),
                        "BrkReq_ControlFR": int(front[1] > 0.0),
                        "BrkReq_PressureFL": front[0],
                        "BrkReq_PressureFR": front[1],
                    },
                ),
                ("ESP_EngineRequest", {}),
            ]
            seen = seen or state != DEGRADED  # ESP_Status from the first complete inputs on
            if seen and counts["cycles"] % 2 == 0:
                frames.append(
                    (
                        "ESP_Status",
                        {
                            "ESP_State": state,
                            "ESP_WarningLamp": int(state == DEGRADED),
                            "ESP_YawRateRef": math.degrees(ref),
                            "ESP_VehicleSpeed": speed * 3.6,
                        },
                    )
                )
            if counts["cycles"] % 10 == 0:
                last = cycle_ms[-1] if cycle_ms else 0.0
                frames.append(
                    (
                        "ESP_Monitor",
                        {
                            "ESPMon_CycleTimeMax": max(cycle_ms[-10:], default=0.0),
                            "ESPMon_CycleTimeLast": last,
                        },
                    )
                )
            for name, values in frames:
                channel = channels[name]
                frame = can.Message(
                    arbitration_id=channel.message.frame_id,
                    data=channel.encode(values),
                    is_extended_id=False,
                )
                try:
                    bus.send(frame)
                    counts["sent"] += 1
                except can.CanError:
                    counts["send_errors"] += 1
            counts["cycles"] += 1
            cycle_ms.append((time.perf_counter() - t0) * 1000.0)
    finally:
        bus.shutdown()
    rejected = {c.message.name: c.rejected for c in channels.values() if c.rejected}
    cycle_ms.sort()
    summary = {
        **counts,
        "rejected": rejected,
        "cycle_ms_median": cycle_ms[len(cycle_ms) // 2] if cycle_ms else None,
        "cycle_ms_max": cycle_ms[-1] if cycle_ms else None,
        "cpu_s": time.process_time(),
    }
    print(json.dumps({"external_ecu": summary}), file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
