"""``espsim ecu``: the ESP ECU as its own process on a CAN bus, in real time."""

from __future__ import annotations

import argparse
from pathlib import Path

from espsim.hil.commands.options import (
    DEFAULT_CALIBRATION,
    NODE_DURATION_RANGE,
    add_auth_argument,
    add_bus_arguments,
    add_ecu_argument,
    add_no_esp_argument,
    ranged,
)
from espsim.hil.fmi.options import add_fmu_arguments, ecu_fmu_from_args

DESCRIPTION = (
    "Run the ESP ECU's 10 ms task on a python-can bus (vcan0, the espsim bus "
    "server, ...) until stopped (Ctrl-C, SIGTERM) or --duration."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim ecu``."""
    parser.add_argument(
        "--calibration",
        default=DEFAULT_CALIBRATION,
        metavar="NAME_OR_FILE",
        help="ECU calibration, packaged name or TOML file (default: %(default)s)",
    )
    add_ecu_argument(parser)
    add_fmu_arguments(parser)
    add_no_esp_argument(parser, "ESP switched off (state Off)", aliases=("--off",))
    parser.add_argument(
        "--sync-on",
        default="IMU_YawRateAccel",
        metavar="MESSAGE",
        help="run the 10 ms task when this message arrives (default: "
        "%(default)s); 'none' for a purely time-triggered task",
    )
    parser.add_argument(
        "--spin",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="with --sync-on: busy-wait from 0.3 ms before the sync frame is expected until it "
        "comes (default: off; on two cores the spinning competes with the plant and the bus)",
    )
    parser.add_argument(
        "--duration", metavar="S", **ranged(NODE_DURATION_RANGE, "stop after S seconds")
    )
    parser.add_argument(
        "--summary",
        type=Path,
        metavar="FILE",
        help="write cycle times, overruns, DTCs and counts (.json) at the end",
    )
    parser.add_argument(
        "--dtc-file",
        type=Path,
        metavar="FILE",
        help="non-volatile DTC memory (JSON): loaded at start, saved on change and at the "
        "end, so DTCs survive a restart (default: none, the memory starts empty)",
    )
    add_auth_argument(parser, "the ECU sends an authenticator after each request")
    add_bus_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.dbc import Codec
    from espsim.ecu.calibration import load_calibration
    from espsim.ecu.plugins import ECUS, validate
    from espsim.ecu.uds.config import UdsConfig
    from espsim.hil.bus.opening import open_bus
    from espsim.hil.commands.plant import checked_key
    from espsim.hil.loop.realtime import announce, run_realtime, stop_on_signals, write_json
    from espsim.hil.loop.rig import build_ecu

    stop = stop_on_signals()
    auth_key = checked_key(args.auth_key)
    calibration = load_calibration(args.calibration)
    validate(ECUS, args.ecu)  # before the bus: a typo is reported as a typo
    fmu = ecu_fmu_from_args(args)
    if fmu is not None:
        fmu.check()
    bus = open_bus(args)
    try:
        sync = None if args.sync_on.lower() == "none" else args.sync_on
        node = build_ecu(
            calibration,
            bus,
            Codec(),
            esp=not args.no_esp,
            sync_on=sync,
            ecu=args.ecu,
            ecu_fmu=fmu,
            auth_key=auth_key,
            uds=None if args.dtc_file is None else UdsConfig(dtc_file=args.dtc_file),
        )
        name = args.ecu if fmu is None else fmu.label
        announce(f"espsim ecu ready: ECU {name}, calibration {calibration.name}")
        run_realtime(
            [node],
            args.duration,
            stop,
            wake_on=(bus, node) if sync else None,
            spin=args.spin,
            bus=bus,
            watch=bus,  # a lost bus ends the ECU with an error (espsim.hil.bus.liveness)
        )
    finally:
        bus.shutdown()
    write_json(args.summary, node.summary())
    node.close()  # an FMU ECU: its instance and unpacked files
    return 0 if node.fault is None else 1
