"""A babbling node: one identifier at a fixed rate on a python-can bus, as its own process.

``python -m espsim.hil.testing.babbler --rate 4500 --duration 1 -i socketcand -c vcan0
--bus-kwargs host=127.0.0.1 port=29536`` floods ``--id`` (default 0x000, the highest priority)
with ``--data`` for ``--duration`` s, then prints ``babbled N frames (M refused)`` (stdout).
Frames are sent in bursts each millisecond, as many as the rate owes by then; a send the bus
refuses is counted, not fatal.
"""

from __future__ import annotations

import argparse
import time

import can
import can.cli


def babble(
    bus: can.BusABC,
    frame_id: int,
    data: bytes,
    rate_hz: float,
    duration_s: float,
    burst: int = 0,
) -> tuple[int, int]:
    """Send ``burst`` frames of ``frame_id`` at once, then ``rate_hz`` (frames/s) for
    ``duration_s`` (s); (frames sent, sends refused). The burst fills the node's transmit
    queue, so a babbler briefly descheduled by a loaded machine still has frames waiting."""
    msg = can.Message(arbitration_id=frame_id, data=data, is_extended_id=frame_id > 0x7FF)
    start = time.monotonic()
    sent = refused = 0
    while (elapsed := time.monotonic() - start) < duration_s:
        for _ in range(burst + int(rate_hz * elapsed) - sent):
            try:
                bus.send(msg)
            except can.CanError:
                refused += 1
            sent += 1
        time.sleep(0.001)
    return sent - refused, refused


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m espsim.hil.testing.babbler")
    parser.add_argument("--id", type=lambda s: int(s, 0), default=0x000, help="identifier")
    parser.add_argument("--data", type=bytes.fromhex, default=bytes(8), help="hex payload")
    parser.add_argument("--rate", type=float, default=4500.0, help="frames/s (default 4500)")
    parser.add_argument("--duration", type=float, default=1.0, help="s (default 1)")
    parser.add_argument("--burst", type=int, default=0, help="frames sent at once first")
    can.cli.add_bus_arguments(parser)
    args = parser.parse_args(argv)
    from espsim.hil.bus.opening import open_bus

    bus = open_bus(args)
    try:
        print("babbling", flush=True)
        sent, refused = babble(bus, args.id, args.data, args.rate, args.duration, args.burst)
    finally:
        bus.shutdown()
    print(f"babbled {sent} frames ({refused} refused)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
