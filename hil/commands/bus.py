"""``espsim bus``: the socketcand-protocol bus server."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from espsim.hil.commands.options import DEFAULT_SEED

DESCRIPTION = (
    "Serve virtual CAN buses to python-can's socketcand client: connect with "
    "-i socketcand -c vcan0 --bus-kwargs host=127.0.0.1 port=29536 (python -m can.logger, "
    "python -m can.viewer, cantools monitor and espsim's nodes alike)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim bus``."""
    from espsim.hil.bus.server import DEFAULT_HOST, DEFAULT_PORT

    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help="address to bind (default: %(default)s; anything else is "
        "reachable from other hosts and warned about)",
    )
    parser.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help="TCP port (default: %(default)s; 0 picks a free one)",
    )
    parser.add_argument(
        "--bitrate", type=int, help="model the bus at this bitrate: frame times, arbitration, load"
    )
    parser.add_argument(
        "--error-rate",
        type=float,
        default=0.0,
        help="with --bitrate: share of frames hit by an error frame",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=DEFAULT_SEED,
        help="seed of the error injection (default: %(default)s)",
    )
    parser.add_argument(
        "--record",
        type=Path,
        metavar="FILE",
        help="write every frame of one channel to FILE as the server delivers it (python-can "
        "writer by extension: .log candump, .asc, .blf, ...); the channel is --record-channel",
    )
    parser.add_argument(
        "--record-channel",
        default="vcan0",
        metavar="NAME",
        help="the channel --record writes (default: %(default)s)",
    )
    parser.add_argument(
        "--stats-interval",
        type=float,
        default=0.0,
        metavar="S",
        help="print frame counts as JSON every S seconds (0: only at exit)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.hil.bus.server import BusServer
    from espsim.hil.loop.realtime import stop_on_signals

    if args.error_rate and not args.bitrate:
        raise SystemExit("espsim bus: error: --error-rate needs --bitrate (the bus model)")
    if not 0.0 <= args.error_rate < 1.0:
        raise SystemExit("espsim bus: error: --error-rate must be in [0, 1)")
    server = BusServer(
        args.host, args.port, bitrate=args.bitrate, error_rate=args.error_rate, seed=args.seed
    )
    done = stop_on_signals()
    tap = None
    if args.record is not None:
        from espsim.hil.bus.tap import FrameTap
        from espsim.hil.report.recorder import open_log

        writer = open_log(args.record)
        assert writer is not None
        tap = FrameTap(args.record_channel, writer, on_failure=done.set)  # a full disk: stop
        server.taps.append(tap)
    print(
        f"espsim bus listening on {server.host}:{server.port}"
        + (f", bus model at {args.bitrate} bit/s" if args.bitrate else ""),
        flush=True,
    )
    server.start()
    try:
        while not done.wait(args.stats_interval or 3600.0):
            if args.stats_interval:
                print(json.dumps(server.stats()), flush=True)
    finally:
        stats = server.stats()
        server.stop()
        if tap is not None:
            tap.stop()
            stats["recorded_frames"] = tap.frames
        print(json.dumps({"final": stats}), file=sys.stderr, flush=True)
    if tap is not None and tap.error is not None:
        print(f"espsim: error: --record {args.record}: {tap.error}", file=sys.stderr)
        return 1
    return 0
