"""``espsim dump``: live or logged traffic, candump-style, one line per frame, decoded."""

from __future__ import annotations

import argparse
import decimal
import functools
import sys
import time
from pathlib import Path
from typing import Any

import can

from espsim.hil.commands.options import NODE_DURATION_RANGE, Range, add_bus_arguments, ranged

DESCRIPTION = (
    "Print traffic candump-style, one line per frame, decoded with the DBC and "
    "checked like the ECU checks it (E2E status at the end of the line). Live from a "
    "python-can bus, or from a log file (any python-can format: .log .asc .blf .mf4 ...)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim dump``."""
    parser.add_argument("--file", type=Path, help="read this log instead of a live bus")
    parser.add_argument(
        "-m",
        "--message",
        action="append",
        default=[],
        metavar="NAME",
        help="only this message (repeatable)",
    )
    parser.add_argument(
        "--id",
        action="append",
        default=[],
        metavar="ID",
        **ranged(
            Range(0, 0x1FFFFFFF, integer=True, text="0–0x1FFFFFFF"),
            "only this identifier, e.g. 0x0B0",
        ),
    )
    parser.add_argument(
        "-n",
        "--count",
        metavar="N",
        **ranged(Range(1, 10**12, integer=True), "stop after N printed frames"),
    )
    parser.add_argument(
        "--duration", metavar="S", **ranged(NODE_DURATION_RANGE, "live: stop after S s")
    )
    parser.add_argument("--raw", action="store_true", help="no decoding, just candump -L")
    add_bus_arguments(parser)
    parser.set_defaults(func=run)


def format_frame(msg: can.Message, codec: Any, rx: Any, raw: bool = False) -> str:
    """``(time) channel ID#DATA :: Message sig=value unit ... [status]``."""
    ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    head = f"({msg.timestamp:.6f}) {msg.channel or 'can'} {ident}#{bytes(msg.data).hex().upper()}"
    if msg.is_error_frame:
        return f"{head} :: error frame"
    if raw:
        return head
    status = rx.receive(msg, msg.timestamp)
    spec = codec.network.by_frame_id(msg.arbitration_id, msg.is_extended_id)
    if spec is None:
        return f"{head} :: unknown id"
    try:
        values = spec.cantools_message.decode(bytes(msg.data), decode_choices=True)
    except Exception as exc:  # a frame that does not decode is shown, not fatal
        return f"{head} :: {spec.name} undecodable ({type(exc).__name__}) [{status.value}]"
    parts = []
    for sig in spec.cantools_message.signals:
        decimals = None if sig.is_float else signal_decimals(sig.scale, sig.offset)
        value = format_value(values.get(sig.name), decimals)
        unit = f" {sig.unit}" if sig.unit else ""
        parts.append(f"{sig.name}={value}{unit}")
    return f"{head} :: {spec.name} {' '.join(parts)} [{status.value}]"


MAX_DECIMALS = 9
"""Decimals shown at most, for a scale with no short decimal form (such as 1/3)."""


@functools.cache
def signal_decimals(scale: float, offset: float = 0.0) -> int:
    """Decimals that show a signal at its resolution (raw x ``scale`` + ``offset``): 1 for a
    scale of 0.1, 2 for 0.05, 0 for 1 or 20."""

    def places(number: float) -> int:
        exponent = decimal.Decimal(repr(number)).normalize().as_tuple().exponent
        return -exponent if isinstance(exponent, int) and exponent < 0 else 0

    return min(MAX_DECIMALS, max(places(scale), places(offset)))


def format_value(value: object, decimals: int | None) -> str:
    """A decoded value as text: a float with ``decimals`` decimals (None: as it is, for an
    IEEE float signal), anything else (integers, named values) as it is."""
    if isinstance(value, float) and decimals is not None:
        return f"{value:.{decimals}f}"
    return str(value)


def run(args: argparse.Namespace) -> int:
    from espsim.dbc import Codec
    from espsim.hil.bus.opening import open_bus

    codec = Codec()
    rx = codec.receiver()
    wanted_ids = set(args.id) | {codec.network.message(name).frame_id for name in args.message}
    printed = 0

    def show(msg: can.Message) -> bool:
        nonlocal printed
        if wanted_ids and msg.arbitration_id not in wanted_ids:
            rx.receive(msg, msg.timestamp)  # still checked, so counters stay in step
            return True
        sys.stdout.write(format_frame(msg, codec, rx, args.raw) + "\n")
        printed += 1
        return args.count is None or printed < args.count

    if args.file is not None:
        from espsim.hil.commands.log_file import read_log

        for msg in read_log(args.file):
            if not show(msg):
                break
        return 0
    from espsim.hil.bus.liveness import BusWatch

    bus = open_bus(args)
    watch = BusWatch(bus)  # a lost bus ends the dump with an error
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while end is None or time.monotonic() < end:
            watch.check(time.monotonic())
            try:
                live = bus.recv(timeout=0.1)
            except can.CanError as exc:
                raise (watch.explain(exc) or exc) from None
            if live is not None and not show(live):
                break
    except KeyboardInterrupt:
        pass
    finally:
        bus.shutdown()
    return 0
