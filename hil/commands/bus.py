"""``espsim bus``: the socketcand-protocol bus server."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from espsim.hil.commands.options import BITRATE_RANGE, DEFAULT_SEED, SEED_RANGE, Range, ranged

PORT_RANGE = Range(0, 65535, integer=True)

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
        help="IPv4 address or host name to bind (default: %(default)s; anything else is "
        "reachable from other hosts and warned about; IPv6 is refused: python-can's "
        "socketcand client connects over IPv4 only)",
    )
    parser.add_argument(
        "--port",
        default=DEFAULT_PORT,
        **ranged(
            PORT_RANGE,
            "TCP port (default: %(default)s; 0 picks a free one; below 1024 only as root)",
        ),
    )
    parser.add_argument(
        "--bitrate",
        **ranged(BITRATE_RANGE, "model the bus at this bitrate: frame times, arbitration, load"),
    )
    parser.add_argument(
        "--error-rate",
        default=0.0,
        **ranged(
            Range(0.0, 1.0, high_open=True),
            "with --bitrate: share of frames hit by an error frame",
        ),
    )
    parser.add_argument(
        "--seed",
        default=DEFAULT_SEED,
        **ranged(SEED_RANGE, "seed of the error injection (default: %(default)s)"),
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
        default=0.0,
        metavar="S",
        **ranged(
            Range(0.01, 86400.0, "s", zero=True),
            "print frame counts as JSON every S seconds (0: only at exit)",
        ),
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.dbc.errors import ParameterError
    from espsim.hil.bus.server import BusServer
    from espsim.hil.loop.realtime import stop_on_signals

    if args.error_rate and not args.bitrate:
        raise ParameterError("--error-rate", "", "needs --bitrate (the bus model)")
    check_host(args.host)
    try:
        server = BusServer(
            args.host, args.port, bitrate=args.bitrate, error_rate=args.error_rate, seed=args.seed
        )
    except OSError as exc:
        raise ParameterError(f"{args.host}:{args.port}", "", bind_problem(exc, args.port)) from None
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


def check_host(host: str) -> None:
    """``--host`` must name an IPv4 address of this machine (python-can's socketcand client
    connects over IPv4 only, so an IPv6 server would have no espsim node to serve)."""
    import socket

    from espsim.dbc.errors import ParameterError

    if ":" in host:
        raise ParameterError(
            "--host",
            "",
            f"{host} is an IPv6 address: the bus serves IPv4 only (python-can's socketcand "
            "client connects over IPv4); use 127.0.0.1, or 0.0.0.0 for every interface",
        )
    try:
        socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise ParameterError(
            "--host", "", f"{host!r} is not an IPv4 address or a known host name ({exc})"
        ) from None


def bind_problem(exc: OSError, port: int) -> str:
    """What a failed bind means and what to do."""
    import errno

    if exc.errno == errno.EADDRINUSE:
        return "the port is in use (another espsim bus?); pick another --port, or 0 for a free one"
    if exc.errno == errno.EACCES:
        return (
            f"permission denied: port {port} is below 1024, which needs root; use a port from "
            "1024 up (the default is 29536; 0 picks a free one)"
        )
    if exc.errno == errno.EADDRNOTAVAIL:
        return "not an address of this machine; use 127.0.0.1 or 0.0.0.0"
    return f"cannot listen: {exc.strerror or exc}"
