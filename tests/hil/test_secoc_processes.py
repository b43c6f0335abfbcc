"""Authenticated requests across process restarts over the bus server (issue 17 §5): a
restarted ECU (sender) and a restarted plant (receiver) go on with the freshness kept next to
the key; nothing genuine is refused, and frames recorded before a restart stay refused."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

ESPSIM = [sys.executable, "-m", "espsim.hil.cli"]


@pytest.fixture
def port() -> Iterator[int]:
    proc = subprocess.Popen(
        [*ESPSIM, "bus", "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("espsim bus listening on 127.0.0.1:"), line
    yield int(line.split(",")[0].rsplit(":", 1)[1])
    proc.send_signal(signal.SIGTERM)
    proc.wait(10)


def bus_args(port: int) -> list[str]:
    return ["-i", "socketcand", "-c", "espsim", "--bus-kwargs", "host=127.0.0.1", f"port={port}"]


def plant(port: int, key: Path, summary: Path, seconds: float) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            *ESPSIM,
            "plant",
            "--scenario",
            "straight-braking",
            "--duration",
            str(seconds),
            "--summary",
            str(summary),
            "--auth-key",
            str(key),
            *bus_args(port),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def ready(proc: subprocess.Popen[str]) -> None:
    """Wait for ``espsim plant ready``: the plant is on the bus."""
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("espsim plant ready"):
            return
    raise AssertionError("the plant ended before it was ready")


def ecu(port: int, key: Path, seconds: float) -> None:
    subprocess.run(
        [*ESPSIM, "ecu", "--duration", str(seconds), "--auth-key", str(key), *bus_args(port)],
        check=True,
        capture_output=True,
        timeout=60,
    )


def stop(proc: subprocess.Popen[str]) -> None:
    """Stop the plant as a user would (it writes its summary on the way out)."""
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) == 0, proc.stderr.read() if proc.stderr else ""


def verdicts(summary: Path) -> dict[str, int]:
    counts: dict[str, int] = json.loads(summary.read_text())["authentication"]["ESP_BrakeRequest"]
    return counts


@pytest.mark.processes
@pytest.mark.realtime
def test_sender_and_receiver_restarts_keep_freshness(tmp_path: Path, port: int) -> None:
    key = tmp_path / "brake.key"
    key.write_text(bytes(range(16)).hex())
    first = tmp_path / "plant1.json"
    car = plant(port, key, first, 60.0)
    ready(car)
    recorded: list[can.Message] = []
    with can.Bus(interface="socketcand", channel="espsim", host="127.0.0.1", port=port) as spy:
        ecu(port, key, 2.0)  # the ECU ...
        ecu(port, key, 2.0)  # ... restarted: its freshness goes on
        while (msg := spy.recv(0.0)) is not None:
            if msg.arbitration_id in (0x090, 0x091):
                recorded.append(msg)
    stop(car)
    before = verdicts(first)
    assert before["ok"] >= 300  # two ECU runs of 2 s at 100 frames/s, in real time
    assert before["replayed"] == 0 and before["wrong mac"] == 0  # the restart reused nothing
    assert len(recorded) >= 600

    second = tmp_path / "plant2.json"
    car = plant(port, key, second, 60.0)  # the receiver restarts
    ready(car)
    with can.Bus(interface="socketcand", channel="espsim", host="127.0.0.1", port=port) as evil:
        for msg in recorded[:200]:  # frames from before its restart, replayed first
            evil.send(msg)
        ecu(port, key, 2.0)  # then the genuine ECU again
    stop(car)
    after = verdicts(second)
    assert after["replayed"] >= 90  # the recorded pairs refused (some lost to E2E first)
    assert after["ok"] >= 150  # the genuine ECU obeyed at once after the restart
    assert after["wrong mac"] == 0
