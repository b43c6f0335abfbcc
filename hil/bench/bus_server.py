"""Bus-server benchmarks: throughput and latency of ``espsim bus`` with two client processes
(python-can's socketcand client) against offered load, frame loss at 4 500 frames/s, and
python-can's virtual bus in one process as the baseline."""

from __future__ import annotations

import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

from espsim.hil.bench.report import BusServerReport, LossReport, OfferedLoad, VirtualBaseline
from espsim.hil.bench.stats import stats
from espsim.hil.loop.processes import ESPSIM_COMMAND

ESPSIM = ESPSIM_COMMAND

_CLIENT = r"""
import logging, sys, time, struct, can
class Count(logging.Handler):  # python-can warns for every read that cuts a frame line
    n = 0
    def emit(self, record): Count.n += 1
_log = logging.getLogger("can.interfaces.socketcand.socketcand")
_log.addHandler(Count()); _log.propagate = False
role, port, n, rate = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
bus = can.Bus(interface="socketcand", channel="bench", host="127.0.0.1", port=port,
              tcp_tune=True)
print("ready", flush=True)
sys.stdin.readline()
if role == "send":
    start = time.perf_counter()
    for i in range(n):
        if rate > 0:
            due = start + i / rate
            while time.perf_counter() < due:
                pass
        bus.send(can.Message(arbitration_id=0x0C0, is_extended_id=False,
                             data=struct.pack("<d", time.time())))
    time.sleep(0.5)
else:
    lat, got, first = [], 0, None
    deadline = time.time() + 10 + (n / rate if rate > 0 else 5)
    while got < n and time.time() < deadline:
        msg = bus.recv(0.5)
        if msg is None:
            continue
        now = time.time()
        first = first or now
        got += 1
        lat.append(now - struct.unpack("<d", bytes(msg.data))[0])
    lat.sort()
    span = (now - first) if got > 1 else 0.0
    print(got, span, lat[len(lat) // 2] if lat else -1,
          lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else -1, Count.n, flush=True)
bus.shutdown()
"""


@contextmanager
def _server() -> Iterator[int]:
    """An ``espsim bus`` process on a free port; yields the port."""
    server = subprocess.Popen(
        [*ESPSIM, "bus", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert server.stdout is not None
    try:
        yield int(server.stdout.readline().strip().rsplit(":", 1)[1])
    finally:
        server.terminate()
        server.wait(10)


def _pair(
    port: int, count: int, rate: float, timeout: float
) -> tuple[int, float, float, float, int]:
    """A sender and a receiver process: (received, span s, latency p50 s, latency p99 s,
    reads that cut a frame line, which python-can's client buffers and completes)."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _CLIENT, role, str(port), str(count), str(rate)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for role in ("recv", "send")
    ]
    for p in procs:
        assert p.stdout is not None
        p.stdout.readline()
    for p in procs:
        assert p.stdin is not None
        p.stdin.write("go\n")
        p.stdin.flush()
    out = procs[0].communicate(timeout=timeout)[0].split()
    procs[1].wait(60)
    return int(out[0]), float(out[1]), float(out[2]), float(out[3]), int(out[4])


def bus_server(n: int, rates: list[float]) -> BusServerReport:
    """``n`` frames as fast as possible, then up to 5 s at each of ``rates`` (frames/s)."""
    results: list[OfferedLoad] = []
    with _server() as port:
        for rate in [0.0, *rates]:
            count = n if rate == 0 else int(min(n, rate * 5))
            got, span, p50, p99, partial = _pair(port, count, rate, timeout=120)
            results.append(
                {
                    "offered_frames_per_s": rate or "as fast as possible",
                    "sent": count,
                    "received": got,
                    "lost": count - got,
                    "frames_per_s": got / span if span > 0 else None,
                    "latency_ms": {"median": p50 * 1000, "p99": p99 * 1000},
                    "partial_reads": partial,
                }
            )
    return {"bus_server_2_clients": results, "python_can_virtual_baseline": _virtual(n)}


def _virtual(n: int) -> VirtualBaseline:
    """Frames per second and latency through python-can's virtual bus, two threads."""
    import threading

    import can

    a = can.Bus(interface="virtual", channel="bench-virtual")
    b = can.Bus(interface="virtual", channel="bench-virtual")
    lat: list[float] = []

    def rx() -> None:
        while len(lat) < n:
            msg = b.recv(1.0)
            if msg is None:
                return
            lat.append(time.perf_counter() - struct.unpack("<d", bytes(msg.data))[0])

    thread = threading.Thread(target=rx)
    thread.start()
    start = time.perf_counter()
    for _ in range(n):
        a.send(
            can.Message(
                arbitration_id=0x0C0,
                is_extended_id=False,
                data=struct.pack("<d", time.perf_counter()),
            )
        )
    thread.join(30)
    elapsed = time.perf_counter() - start
    a.shutdown()
    b.shutdown()
    s = stats(lat, 1000.0)
    return {
        "frames_per_s": len(lat) / elapsed,
        "latency_ms_median": s["median"] or 0.0,
        "latency_ms_p99": s["p99"] or 0.0,
    }


def loss_at_capacity(seconds: float) -> LossReport:
    """4 500 frames/s through the bus server for ``seconds``: frames lost."""
    count = int(4500 * seconds)
    with _server() as port:
        got, _, _, p99, partial = _pair(port, count, 4500.0, timeout=seconds + 120)
    return {
        "seconds": seconds,
        "sent": count,
        "received": got,
        "lost": count - got,
        "latency_ms_p99": p99 * 1000,
        "partial_reads": partial,
    }
