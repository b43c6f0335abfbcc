"""``cantools monitor`` (a curses UI) attaches to the bus server unmodified and decodes the
frames espsim's codec sends: run in a pseudo-terminal, its screen is read back."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
import threading
import time

import can
import pytest

from espsim.dbc import DBC_PATH, Codec
from espsim.hil.bus.server import BusServer


@pytest.mark.processes
def test_cantools_monitor_shows_our_frames() -> None:
    codec = Codec()
    tx = codec.transmitter()
    stop = threading.Event()
    with BusServer(port=0) as srv:
        bus_args = ["-i", "socketcand", "-c", "vcan0", "--bus-kwargs", "host=127.0.0.1"]
        bus_args.append(f"port={srv.port}")
        sender = can.Bus(interface="socketcand", channel="vcan0", host="127.0.0.1", port=srv.port)

        def send() -> None:
            t = 0.0
            while not stop.is_set():
                values = {
                    "IMU_YawRateValid": 1,
                    "IMU_LatAccelValid": 1,
                    "IMU_LongAccelValid": 1,
                    "IMU_YawRate": 12.5,
                    "IMU_LatAccel": 3.0,
                    "IMU_LongAccel": 0.0,
                }
                sender.send(tx.encode("IMU_YawRateAccel", values, timestamp=t))
                t += 0.01
                time.sleep(0.01)

        thread = threading.Thread(target=send, daemon=True)
        thread.start()
        master, slave = pty.openpty()
        env = {**os.environ, "TERM": "xterm", "LINES": "40", "COLUMNS": "160"}
        proc = subprocess.Popen(
            [sys.executable, "-m", "cantools", "monitor", str(DBC_PATH), *bus_args],
            stdin=slave,
            stdout=slave,
            stderr=slave,
            env=env,
            close_fds=True,
        )
        os.close(slave)
        screen = b""
        deadline = time.monotonic() + 20.0
        try:
            while time.monotonic() < deadline and b"IMU_YawRate: 12.5" not in screen:
                ready, _, _ = select.select([master], [], [], 0.2)
                if ready:
                    try:
                        screen += os.read(master, 65536)
                    except OSError:  # the monitor exited: its pty is closed
                        break
            os.write(master, b"q")  # the monitor's quit key
            proc.wait(timeout=10)
        finally:
            stop.set()
            thread.join(timeout=2)
            sender.shutdown()
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            os.close(master)
    text = screen.decode(errors="replace")
    assert "IMU_YawRateAccel" in text and "IMU_YawRate: 12.5" in text, text[-2000:]
    assert "Discarded: 0" in text or "Errors: 0" in text
