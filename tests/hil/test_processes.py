"""Separate processes over the bus server: espsim run, python-can's logger, a killed ECU."""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest
from process_bus import wait_until_the_ecu_sends
from waiting import Lines, wait_until

from espsim.dbc import DBC_PATH, Codec
from espsim.hil.loop.processes import ESPSIM_COMMAND
from espsim.hil.loop.procfs import child_processes, command_line, process_state

ESPSIM = ESPSIM_COMMAND
STARTUP_S = 30.0
"""s: generous; a loaded 2-core machine starts three Python processes in a few seconds."""


def _children(pid: int) -> list[int]:
    return list(child_processes(pid))


def _alive(pid: int) -> bool:
    state = process_state(pid)
    return state is not None and state != "Z"


def _argv(pid: int) -> list[str]:
    return Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")[:-1]


def _wait_until_the_ecu_sends(ecu: int) -> None:
    wait_until_the_ecu_sends(ecu, STARTUP_S)


def _wait_until_gone(pids: list[int]) -> None:
    """Until none of ``pids`` is alive, or 5 s (the caller asserts)."""
    with contextlib.suppress(AssertionError):
        wait_until(lambda: not any(_alive(k) for k in pids), 5.0, f"{pids} gone")


def _run_json(*args: str) -> dict[str, Any]:
    """``espsim run ARGS --json --no-plot``; it must succeed; its JSON report."""
    result = subprocess.run(
        [*ESPSIM, "run", *args, "--json", "--no-plot"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    report: dict[str, Any] = json.loads(result.stdout)
    return report


@pytest.fixture
def bus_server() -> Iterator[tuple[int, Lines]]:
    """``espsim bus`` printing its frame counts every 50 ms: its port, and its stdout lines."""
    proc = subprocess.Popen(
        [*ESPSIM, "bus", "--port", "0", "--stats-interval", "0.05"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("espsim bus listening on 127.0.0.1:"), line
    yield int(line.split(":")[-1]), Lines(proc.stdout)
    proc.send_signal(signal.SIGTERM)
    proc.wait(10)


@pytest.mark.processes
@pytest.mark.realtime
def test_run_over_the_bus_server(tmp_path: Path) -> None:
    report = _run_json("--scenario", "step-steer", "--duration", "2.5", "--out", str(tmp_path))
    assert report["mode"] == "realtime"
    assert report["simulated_time_s"] == pytest.approx(2.5, abs=0.01)
    assert 2.4 < report["wall_time_s"] < 4.0
    for name in ("SAS_SteeringAngle", "IMU_YawRateAccel", "ESP_BrakeRequest"):
        frames = report["frames"][name]
        assert frames["received"] >= 225, name  # 100 Hz for 2.5 s, within 10 % in real time
        assert frames["lost"] == 0, name
    assert report["ecu"]["fault"] is None
    # real time on a shared 2-core machine: a scheduler hiccup may make an input late by more
    # than its 30 ms timeout once (a pending DTC), but never for long enough to confirm one
    assert [d["code"] for d in report["ecu"]["dtcs"] if d["confirmed"]] == []
    assert report["bus"]["dropped_clients"] == []
    channel = next(iter(report["bus"]["channels"].values()))
    assert channel["frames_in"] >= 4 * 250
    assert set(report["rss_mb"]) == {"run", "bus", "plant", "ecu"}  # each process's RSS, MB
    for rss in report["rss_mb"].values():
        assert 10.0 < rss["start"] <= rss["max"] < 1000.0 and rss["end"] <= rss["max"]
    log = Path(report["log"])
    assert log.stat().st_size > 10_000
    with can.LogReader(str(log)) as reader:
        assert sum(1 for _ in reader) >= 1000


@contextlib.contextmanager
def _live_run(tmp_path: Path, **popen: Any) -> Iterator[subprocess.Popen[str]]:
    """A 10 s ``espsim run`` in real time; killed on the way out if it is still running."""
    proc = subprocess.Popen(
        [*ESPSIM, "run", "--duration", "10", "--out", str(tmp_path), "--no-plot"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **popen,
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.processes
@pytest.mark.realtime
def test_a_killed_ecu_stops_the_run_cleanly(tmp_path: Path) -> None:
    with _live_run(tmp_path) as proc:
        ecu = wait_until(
            lambda: next((k for k in _children(proc.pid) if " ecu " in command_line(k)), None),
            STARTUP_S,
            "the ECU process started",
        )
        assert "tcp_tune=True" in command_line(
            ecu
        )  # Nagle off (espsim.hil.bus.opening.low_latency)
        _wait_until_the_ecu_sends(ecu)
        kids = _children(proc.pid)
        assert len(kids) == 3  # bus server, plant, ECU
        os.kill(ecu, signal.SIGKILL)
        _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1
    assert "the ecu process was killed by signal 9" in err
    _wait_until_gone(kids)
    assert [k for k in kids if _alive(k)] == [], "orphans left behind"


@pytest.mark.processes
@pytest.mark.realtime
def test_python_can_logger_records_the_traffic_at_the_dbc_rates(
    bus_server: tuple[int, Lines], tmp_path: Path
) -> None:
    port, server_stats = bus_server
    bus = [
        "-i",
        "socketcand",
        "-c",
        "vcan0",
        "--bus-kwargs",
        "host=127.0.0.1",
        f"port={port}",
    ]
    log = tmp_path / "traffic.log"
    logger = subprocess.Popen(
        [sys.executable, "-u", "-m", "can.logger", *bus, "-f", str(log)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert logger.stdout is not None
    try:  # python-can's logger prints this once its socketcand client is in raw mode
        Lines(logger.stdout).wait_for(
            lambda line: line.startswith("Connected to"), STARTUP_S, "the logger connected"
        )
        plant = subprocess.run(
            [*ESPSIM, "plant", "--scenario", "step-steer", "--duration", "2.0", *bus],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
        assert plant.returncode == 0, plant.stderr
        server_stats.wait_for(_everything_went_to_the_logger, 10.0, "the server's queue empty")
    finally:
        logger.send_signal(signal.SIGINT)
        logger.wait(10)
    codec = Codec()
    with can.LogReader(str(log)) as reader:
        frames = list(reader)
    counts = Counter(codec.network.by_frame_id(m.arbitration_id).name for m in frames)  # type: ignore[union-attr]
    for name in ("SAS_SteeringAngle", "IMU_YawRateAccel", "WSS_WheelSpeeds", "HCU_BrakePressure"):
        assert 190 <= counts[name] <= 202, (name, counts[name])  # 100 Hz for 2 s, ±5 %
    times = sorted(m.timestamp for m in frames if m.arbitration_id == 0x0C0)
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert sorted(gaps)[len(gaps) // 2] == pytest.approx(0.010, abs=0.001)
    decoded = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", str(DBC_PATH)],
        input=log.read_text(),
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert decoded.stdout.count("IMU_YawRateAccel(") == counts["IMU_YawRateAccel"]
    assert "SAS_SteeringWheelAngle: 40.0 deg" in decoded.stdout


def _everything_went_to_the_logger(line: str) -> bool:
    """A stats line of ``espsim bus`` with the plant gone and every frame it sent handed to
    the logger's socket."""
    stats = json.loads(line)
    clients, vcan0 = stats["clients"], stats["channels"].get("vcan0")
    return (
        vcan0 is not None
        and len(clients) == 1
        and clients[0]["frames_out"] == vcan0["frames_in"] > 0
    )


@pytest.mark.processes
@pytest.mark.realtime
def test_ctrl_c_stops_everything(tmp_path: Path) -> None:
    with _live_run(tmp_path, start_new_session=True) as proc:

        def started() -> bool:  # a forked child shows its parent's command line until exec
            kids = _children(proc.pid)
            return len(kids) >= 3 and any(" ecu " in command_line(k) for k in kids)

        with contextlib.suppress(AssertionError):
            wait_until(started, STARTUP_S, "3 children, one of them the ECU")
        kids = _children(proc.pid)
        assert len(kids) == 3
        _wait_until_the_ecu_sends(next(k for k in kids if " ecu " in command_line(k)))
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    _wait_until_gone(kids)
    assert [k for k in kids if _alive(k)] == []


def _both_modes(tmp_path: Path, *extra: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The FMVSS 126 metrics of the same run (seed 5) in lockstep and in real time. A real-time
    run in which the scheduler made an input late enough to set a DTC is run again, once."""
    reports = {}
    for mode in ("lockstep", "realtime"):
        args = ["--out", str(tmp_path / mode), "--seed", "5", *extra]
        if mode == "lockstep":
            args.append("--lockstep")
        for attempt in range(2):  # a real-time run the scheduler disturbed is repeated once
            report = _run_json(*args)
            if mode == "lockstep" or not report["ecu"].get("dtcs"):
                break  # (lockstep is deterministic: a spun car's DTCs are its own)
            assert attempt == 0, f"two disturbed real-time runs: {report['ecu']['dtcs']}"
        reports[mode] = report["metrics"]
    return reports["lockstep"], reports["realtime"]


@pytest.mark.processes
@pytest.mark.realtime
@pytest.mark.parametrize("esp", ["on", "off"])
def test_lockstep_and_real_time_agree(tmp_path: Path, esp: str) -> None:
    """The same scenario, seed and calibration in both modes: the FMVSS 126 figures agree to
    within 5 % of the peak yaw rate, 0.05 in the yaw-rate ratios and 30 ms (three steering
    frames) of steer duration; without the ESP also to 0.15 m of displacement (with it see
    the next test)."""
    a, b = _both_modes(tmp_path, *(["--no-esp"] if esp == "off" else []))
    assert b["peak_yaw_rate_deg_s"] == pytest.approx(a["peak_yaw_rate_deg_s"], rel=0.05)
    assert b["yaw_rate_ratio_1s"] == pytest.approx(a["yaw_rate_ratio_1s"], abs=0.05)
    assert b["yaw_rate_ratio_1_75s"] == pytest.approx(a["yaw_rate_ratio_1_75s"], abs=0.05)
    assert b["cos_s"] - b["bos_s"] == pytest.approx(a["cos_s"] - a["bos_s"], abs=0.03)
    if esp == "on":  # the estimates too (the ECU's status frames before the plant's first
        # frame, in Init, are no estimate: counted, they gave 22.2 m/s, the car's speed)
        assert b["speed_error_max_mps"] == pytest.approx(a["speed_error_max_mps"], abs=0.5)
    if esp == "off":
        assert b["lateral_displacement_m"] == pytest.approx(a["lateral_displacement_m"], abs=0.15)


@pytest.mark.processes
@pytest.mark.realtime
def test_with_the_esp_lockstep_and_real_time_move_the_car_alike(tmp_path: Path) -> None:
    """Since the ESC of issue 14 (feedback at the limit, no bang-bang feedforward) the ESP-on
    displacement no longer depends on the few ms by which real-time inputs arrive later."""
    a, b = _both_modes(tmp_path)
    assert b["lateral_displacement_m"] == pytest.approx(a["lateral_displacement_m"], abs=0.15)


@pytest.mark.processes
@pytest.mark.realtime
def test_run_with_parameter_files_by_path(tmp_path: Path) -> None:
    """Vehicle, calibration and scenario given as files reach the child processes."""
    from espsim.ecu.calibration import CALIBRATION_DIR
    from espsim.hil.scenarios.scenario import SCENARIO_DIR
    from espsim.plant.vehicle import VEHICLE_DIR

    for src, name in (
        (VEHICLE_DIR / "article.toml", "car.toml"),
        (CALIBRATION_DIR / "article.toml", "ecu.toml"),
        (SCENARIO_DIR / "step-steer.toml", "manoeuvre.toml"),
    ):
        (tmp_path / name).write_text(src.read_text())
    report = _run_json(
        "--vehicle",
        str(tmp_path / "car.toml"),
        "--calibration",
        str(tmp_path / "ecu.toml"),
        "--scenario",
        str(tmp_path / "manoeuvre.toml"),
        "--duration",
        "1.5",
        "--out",
        str(tmp_path / "out"),
    )
    assert (report["vehicle"], report["calibration"], report["scenario"]) == (
        "car",
        "ecu",
        "manoeuvre",
    )
    assert report["frames"]["ESP_BrakeRequest"]["received"] > 100


@pytest.mark.realtime
def test_real_time_loop_hands_frames_to_the_node_as_they_arrive() -> None:
    """``run_realtime(wake_on=...)`` waits in ``bus.recv``: every frame reaches ``on_frame``
    (none lost, none taken twice) and the nodes are polled right after each one."""
    import threading

    from espsim.hil.loop.lockstep import virtual_buses
    from espsim.hil.loop.realtime import run_realtime

    class Node:
        def __init__(self) -> None:
            self.events: list[str] = []

        def on_frame(self, msg: can.Message, now: float) -> None:
            self.events.append(f"frame {msg.arbitration_id}")

        def poll(self, now: float) -> None:
            if not self.events or self.events[-1] != "poll":
                self.events.append("poll")

    node = Node()
    stop = threading.Event()
    with virtual_buses(2) as (loop_bus, sender):

        def send() -> None:
            for i in range(5):
                time.sleep(0.02)  # frames 20 ms apart: each arrives on its own
                sender.send(can.Message(arbitration_id=i + 1, data=b"", is_extended_id=False))
            with contextlib.suppress(AssertionError):  # a missing frame: the assertions say
                wait_until(lambda: "frame 5" in node.events, 5.0, "the last frame handled")
            stop.set()

        thread = threading.Thread(target=send)
        thread.start()
        run_realtime([node], 5.0, stop, wake_on=(loop_bus, node))
        thread.join()
    frames = [e for e in node.events if e.startswith("frame")]
    assert frames == [f"frame {i}" for i in range(1, 6)]
    for i, event in enumerate(node.events[:-1]):
        if event.startswith("frame"):
            assert node.events[i + 1] == "poll"


@pytest.mark.realtime
def test_deadlines_and_spinning_sleep() -> None:
    from espsim.hil.loop.clock import RealTimeClock
    from espsim.hil.loop.realtime import deadline_sources, next_deadline

    class At:
        def __init__(self, t: float | None) -> None:
            self.t = t

        def poll(self, now: float) -> None: ...

        def next_deadline_s(self) -> float | None:
            return self.t

    class Plain:
        def poll(self, now: float) -> None: ...

    assert next_deadline(deadline_sources([Plain(), At(None)])) is None
    assert next_deadline(deadline_sources([At(0.5), Plain(), At(0.2), At(None)])) == 0.2
    clock = RealTimeClock()
    target = clock.now() + 0.005
    late = clock.sleep_until(target, spin_s=0.002)
    woke = clock.now()
    assert woke >= target
    assert 0.0 <= late <= woke - target  # how late it woke, measured when it woke: no later
    past = clock.now() - 0.010
    assert clock.sleep_until(past) >= 0.010  # a deadline already past: late by at least that


@pytest.mark.processes
def test_procfs_sees_a_child_its_state_and_command_line() -> None:
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)", "marker"])
    try:
        assert child.pid in child_processes(os.getpid())
        assert process_state(child.pid) in {"R", "S", "D"}
        # until the child has exec'd, /proc shows the parent's (or an empty) command line
        with contextlib.suppress(AssertionError):
            wait_until(lambda: "marker" in command_line(child.pid), 5.0, "the child's exec")
        assert command_line(child.pid).endswith("marker ")
    finally:
        child.kill()
        child.wait()
    assert process_state(child.pid) is None
    assert child.pid not in child_processes(os.getpid())


@pytest.mark.processes
def test_a_stopped_childs_death_is_explained_with_its_stderr(tmp_path: Path) -> None:
    from espsim.hil.loop.processes import Child

    child = Child("ecu", ["no-such-command"], tmp_path)
    child.proc.wait(30)
    child.stop()  # closes this side of its stderr file
    text = str(child.died())
    assert "the ecu process exited with code 2" in text
    assert "invalid choice" in text  # argparse's message, from the child's stderr
