"""``espsim dump``: live or logged traffic, candump-style, one line per frame, decoded."""

from __future__ import annotations

import argparse
import decimal
import functools
import numbers
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import can.cli

from espsim.dbc.errors import EspsimError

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
        type=lambda v: int(v, 0),
        help="only this identifier, e.g. 0x0B0",
    )
    parser.add_argument("-n", "--count", type=int, help="stop after N printed frames")
    parser.add_argument("--duration", type=float, metavar="S", help="live: stop after S s")
    parser.add_argument("--raw", action="store_true", help="no decoding, just candump -L")
    can.cli.add_bus_arguments(parser)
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
    spec = None if msg.is_extended_id else codec.network.by_frame_id(msg.arbitration_id)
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


class LogFileError(EspsimError, ValueError):
    """A log file python-can cannot read: unknown format, truncated, garbage, or a row that
    is not a CAN frame. The message names the file (and the frame, where there is one)."""


MAX_FRAME_BYTES = 64
"""A CAN FD frame's most data bytes: a logged frame with more is not a frame."""


def read_log(path: Path) -> Iterator[can.Message]:
    """Every frame of the log file ``path`` (any python-can format), checked to be a frame.

    python-can's readers raise what their parsers meet (ValueError, UnicodeDecodeError,
    struct and zlib errors, EOFError, sqlite3 errors...) on a truncated or garbage file, and
    its SQLite reader returns rows of any type; all of it is :class:`LogFileError` here.
    """
    number = 0
    try:
        with can.LogReader(str(path)) as reader:
            for msg in reader:
                number += 1
                problem = _not_a_frame(msg)
                if problem:
                    raise LogFileError(f"{path}: frame {number}: {problem}")
                yield msg
    except LogFileError:
        raise
    except Exception as exc:  # only python-can's reader runs in here
        where = f"after frame {number}" if number else "at the start"
        raise LogFileError(
            f"{path}: not a readable log ({where}: {type(exc).__name__}: {exc})"[:300]
        ) from exc


def _not_a_frame(msg: can.Message) -> str | None:
    # typed as python-can types them; a reader can return anything (SQLite: NULL, text)
    ident: object = msg.arbitration_id
    data: object = msg.data
    stamp: object = msg.timestamp
    if not isinstance(ident, numbers.Integral) or not 0 <= int(ident) <= 0x1FFFFFFF:
        return f"identifier {ident!r} is not a CAN identifier"
    if not isinstance(data, bytes | bytearray) or len(data) > MAX_FRAME_BYTES:
        return f"data {data!r:.40} is not 0..{MAX_FRAME_BYTES} bytes"
    if not isinstance(stamp, numbers.Real):
        return f"timestamp {stamp!r:.40} is not a number"
    return None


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
        if not args.file.is_file():
            raise SystemExit(f"espsim dump: error: {args.file}: no such file")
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
