"""``espsim dbc``: print the network's message table (or its signals)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from espsim.dbc.spec import MessageSpec, Network, id_text

DESCRIPTION = (
    "Print the message table of the espsim network (dbc/esp.dbc): ID, name, "
    "sender, receivers, DLC, cycle time and E2E protection."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim dbc``."""
    parser.add_argument(
        "--dbc", type=Path, default=None, metavar="FILE", help="another DBC file to describe"
    )
    parser.add_argument(
        "--signals", action="store_true", help="also list every signal with scaling and range"
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.dbc.network import DBC_PATH, load_network

    path = args.dbc or DBC_PATH
    network = load_network(path)
    if args.json:
        print(json.dumps(describe(network, path, signals=args.signals), indent=2))
        return 0
    bitrate = network.bitrate
    print(f"{path}  ({len(network)} messages, {bitrate // 1000 if bitrate else '?'} kbit/s)")
    print()
    print(format_table(message_rows(network.messages)))
    print()
    print(bus_load_line(network))
    if args.signals:
        for spec in network.messages:
            print()
            print(f"{spec.name} ({id_text(spec.frame_id, spec.is_extended)}): {spec.comment}")
            print(format_table(signal_rows(spec)))
    return 0


def message_rows(messages: Sequence[MessageSpec]) -> list[list[str]]:
    """Header plus one row per message."""
    rows = [["ID", "Name", "Sender", "Receivers", "DLC", "Cycle ms", "E2E"]]
    for spec in messages:
        cycle = f"{spec.cycle_time_s * 1000:g}" if spec.cycle_time_s else "-"
        rows.append(
            [
                id_text(spec.frame_id, spec.is_extended),
                spec.name,
                ",".join(spec.senders),
                ",".join(spec.receivers),
                str(spec.length),
                cycle,
                "yes (P02)" if spec.e2e else "no",
            ]
        )
    return rows


FRAME_BITS_NOMINAL = 111
"""An 8-byte classic frame with an 11-bit ID, interframe space included, no stuff bits."""
FRAME_BITS_WORST = 135
"""The same with worst-case bit stuffing."""


def frame_bits(dlc: int) -> tuple[int, int]:
    """(nominal, worst-case stuffed) bits of a classic 11-bit-ID data frame with ``dlc`` bytes,
    interframe space included: 47 + 8·dlc, plus one stuff bit per 4 of the 34 + 8·dlc bits
    from the start of frame to the end of the CRC at worst (8 bytes: 111 and 135)."""
    stuffed = 34 + 8 * dlc
    return stuffed + 13, stuffed + 13 + (stuffed - 1) // 4


def bus_load_line(network: Network) -> str:
    """Offered load of the cyclic messages as frames/s and share of the bitrate."""
    cyclic = [s for s in network.messages if s.cycle_time_s]
    rate = sum(1.0 / s.cycle_time_s for s in cyclic if s.cycle_time_s)
    bitrate = network.bitrate
    if not bitrate:
        return f"Offered load: {rate:.0f} frames/s"
    bits = [(frame_bits(s.length), 1.0 / s.cycle_time_s) for s in cyclic if s.cycle_time_s]
    nominal = 100.0 * sum(n * f for (n, _), f in bits) / bitrate
    worst = 100.0 * sum(w * f for (_, w), f in bits) / bitrate
    lengths = sorted({s.length for s in cyclic})
    what = (
        f"{FRAME_BITS_NOMINAL} bits per frame"
        if lengths == [8]
        else f"{frame_bits(8)[0]} bits per 8-byte frame, {frame_bits(min(lengths))[0]} per "
        f"{min(lengths)}-byte"
    )
    return (
        f"Offered load: {rate:.0f} frames/s, {nominal:.1f} % of {bitrate // 1000} kbit/s "
        f"({what}; {worst:.1f} % with worst-case stuffing)"
    )


def signal_rows(spec: MessageSpec) -> list[list[str]]:
    """Header plus one row per signal of ``spec`` (E2E signals included)."""
    rows = [
        ["Signal", "Start", "Bits", "Signed", "Factor", "Offset", "Min", "Max", "Unit", "Values"]
    ]
    for sig in spec.cantools_message.signals:
        choices = ", ".join(f"{raw}={name}" for raw, name in (sig.choices or {}).items())
        rows.append(
            [
                sig.name,
                str(sig.start),
                str(sig.length),
                "yes" if sig.is_signed else "no",
                f"{sig.scale:g}",
                f"{sig.offset:g}",
                f"{sig.minimum:g}" if sig.minimum is not None else "",
                f"{sig.maximum:g}" if sig.maximum is not None else "",
                sig.unit or "",
                choices,
            ]
        )
    return rows


def format_table(rows: list[list[str]]) -> str:
    """Left-aligned columns separated by two spaces, with a rule under the header."""
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = [
        "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
        for row in rows
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def describe(network: Network, path: Path, signals: bool = False) -> dict[str, Any]:
    """The message table as JSON-ready data."""
    messages = []
    for spec in network.messages:
        entry: dict[str, Any] = {
            "id": spec.frame_id,
            "id_hex": id_text(spec.frame_id, spec.is_extended),
            "extended": spec.is_extended,
            "name": spec.name,
            "senders": list(spec.senders),
            "receivers": list(spec.receivers),
            "dlc": spec.length,
            "cycle_time_ms": spec.cycle_time_s * 1000 if spec.cycle_time_s else None,
            "e2e": spec.e2e is not None,
            "e2e_profile": "P02" if spec.e2e else None,
            "comment": spec.comment,
        }
        if signals:
            entry["signals"] = [
                {
                    "name": s.name,
                    "start": s.start,
                    "length": s.length,
                    "signed": s.is_signed,
                    "factor": s.scale,
                    "offset": s.offset,
                    "minimum": s.minimum,
                    "maximum": s.maximum,
                    "unit": s.unit or "",
                    "choices": {str(k): str(v) for k, v in (s.choices or {}).items()},
                    "comment": s.comment or "",
                }
                for s in spec.cantools_message.signals
            ]
        messages.append(entry)
    return {"dbc": str(path), "bitrate": network.bitrate, "messages": messages}
