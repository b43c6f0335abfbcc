"""``espsim plant``: the plant as its own process on a CAN bus, in real time."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import can

from espsim.hil.commands.options import (
    add_auth_argument,
    add_bus_arguments,
    add_scenario_arguments,
)

HOLD_LIMIT_S = 60.0
"""s: how long --hold keeps the car on the bus without being stopped."""


DESCRIPTION = (
    "Simulate the car of a scenario and exchange its frames on a python-can bus "
    "(vcan0, the espsim bus server, ...) in real time."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim plant``."""
    add_scenario_arguments(parser, calibration=False)
    parser.add_argument(
        "--truth", type=Path, metavar="FILE", help="write what the car really did (.npz) at the end"
    )
    parser.add_argument(
        "--summary",
        type=Path,
        metavar="FILE",
        help="write frame counts and HCU events (.json) at the end",
    )
    parser.add_argument(
        "--hold",
        action="store_true",
        help="at the end, print 'espsim plant done' and keep the car on the bus "
        "(still sending) until stopped, so the ECU does not see it vanish",
    )
    parser.add_argument(
        "--start-on",
        metavar="MESSAGE",
        help="hold the car (and its clock) until the first frame of MESSAGE, "
        "e.g. ESP_BrakeRequest: the scenario starts when the ECU is up",
    )
    parser.add_argument(
        "--spin",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="busy-wait the last 0.3 ms before each frame is due, so frames leave on time "
        "(default: on; about 12%% of a core)",
    )
    add_auth_argument(parser, "the HCU and the EMS obey only verified requests")
    add_bus_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.dbc import Codec
    from espsim.hil.bus.opening import open_bus
    from espsim.hil.loop.clock import RealTimeClock
    from espsim.hil.loop.realtime import announce, run_realtime, stop_on_signals, write_json
    from espsim.hil.loop.rig import build_plant
    from espsim.hil.scenarios.scenario import load_scenario, on_road
    from espsim.plant.vehicle import load_vehicle

    stop = stop_on_signals()
    auth_key = checked_key(args.auth_key)
    scenario, vehicle = on_road(load_scenario(args.scenario), load_vehicle(args.vehicle), args.mu)
    duration = args.duration if args.duration is not None else scenario.duration_s
    bus = open_bus(args)
    try:
        codec = Codec()
        plant = build_plant(
            vehicle,
            scenario.driver(vehicle),
            bus,
            codec,
            seed=args.seed,
            truth=args.truth is not None,  # kept only to be written
            truth_until_s=duration,
            auth_key=auth_key,
        )
        node, sim, truth = plant.node, plant.sim, plant.truth
        announce(f"espsim plant ready: {scenario.name}, {vehicle.name}, {duration:g} s")
        if args.start_on:
            wait_for_frame(bus, codec.network.message(args.start_on).frame_id, stop)
            announce("espsim plant started")  # a supervisor waiting for an external ECU
        clock = RealTimeClock()
        run_realtime([node], duration, stop, clock, spin=args.spin, watch=bus)
        simulated = sim.t
        if args.hold and not stop.is_set():
            announce("espsim plant done")
            run_realtime([node], duration + HOLD_LIMIT_S, stop, clock, spin=args.spin, watch=bus)
    finally:
        bus.shutdown()
    if args.truth is not None and truth is not None:
        args.truth.parent.mkdir(parents=True, exist_ok=True)
        truth.save(args.truth)
    summary = node.summary()
    summary["simulated_s"] = simulated
    write_json(args.summary, summary)
    return 0


def checked_key(path: str | None) -> Path | None:
    """``--auth-key`` as a path, its key checked (a clear error before the bus opens)."""
    if path is None:
        return None
    from espsim.dbc.secoc import load_key

    load_key(path)
    return Path(path)


def wait_for_frame(bus: can.BusABC, frame_id: int, stop: Any) -> None:
    """Block until a frame with ``frame_id`` arrives (or ``stop`` is set); a lost bus is an
    error."""
    import time

    from espsim.hil.bus.liveness import BusWatch

    watch = BusWatch(bus)
    while not stop.is_set():
        watch.check(time.monotonic())
        try:
            msg = bus.recv(timeout=0.1)
        except can.CanError as exc:
            raise (watch.explain(exc) or exc) from None
        if msg is not None and msg.arbitration_id == frame_id:
            return
