"""The run and node lifecycle (issue 17 §1): outputs checked before a run, write failures,
stop signals, a lost bus, a stalled ECU task. The quick tests run in this process; the ones
marked ``processes`` start ``espsim`` commands on the bus server."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can
import pytest
from process_bus import bus_of_process
from waiting import Lines, wait_until

from espsim.dbc import Codec, MessageStatus
from espsim.ecu.calibration import load_calibration
from espsim.ecu.node import EcuNode
from espsim.hil.cli import main
from espsim.hil.loop.lockstep import virtual_buses
from espsim.hil.loop.processes import ESPSIM_COMMAND
from espsim.hil.loop.procfs import child_processes, command_line

CODEC = Codec()
STARTUP_S = 60.0
"""s: generous; a loaded 2-core machine starts three Python processes in a few seconds."""
IMU = {
    "IMU_YawRateValid": 1,
    "IMU_LatAccelValid": 1,
    "IMU_LongAccelValid": 1,
    "IMU_YawRate": 0.0,
    "IMU_LatAccel": 0.0,
    "IMU_LongAccel": 0.0,
}


def _espsim(*args: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(list(args))
    return code, capsys.readouterr().err


# --- outputs checked before a run --------------------------------------------------------


@pytest.mark.parametrize(
    ("option", "make", "expected"),
    [
        ("--out", "file", "is a file, not a folder"),
        ("--out", "/proc/espsim-out", "cannot write there"),  # not even root can make it
        ("--log", "folder.log", "is a folder"),
        ("--log", "/proc/espsim/run.log", "cannot write the file"),
    ],
)
def test_bad_outputs_fail_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, make: str, expected: str
) -> None:
    if make == "file":
        (tmp_path / make).write_text("")
    elif make == "folder.log":
        (tmp_path / make).mkdir()
    path = make if make.startswith("/") else str(tmp_path / make)
    args = ["--out", str(tmp_path / "out"), option, path] if option == "--log" else [option, path]
    code, err = _espsim("run", "--lockstep", "--no-plot", *args, capsys=capsys)
    assert code == 1
    assert err.startswith(f"espsim: error: {option} {path}: {expected}"), err
    assert err.count("\n") == 1  # one line, no traceback
    assert not list(tmp_path.glob("**/*.json"))  # nothing ran


def test_a_full_disk_under_the_log_stops_a_lockstep_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The log on /dev/full (every flush fails with ENOSPC): the run stops at the first
    failed write with exit 1 and a message; the metrics JSON is written and says so."""
    log = tmp_path / "run.log"
    log.symlink_to("/dev/full")
    out = tmp_path / "out"
    code, err = _espsim(
        "run", "--lockstep", "--duration", "3", "--no-plot", "--out", str(out), "--log", str(log),
        capsys=capsys,
    )  # fmt: skip
    assert code == 1
    assert f"espsim: error: {log}: cannot write the log: No space left on device" in err
    report = json.loads((out / "sine-with-dwell.json").read_text())
    assert "No space left on device" in report["error"]
    assert report["simulated_time_s"] < 3.0  # stopped, not run to the end


def test_a_full_disk_under_the_report_keeps_the_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "step-steer.png").symlink_to("/dev/full")
    code, err = _espsim(
        "run", "--lockstep", "--scenario", "step-steer", "--duration", "1", "--out", str(out),
        capsys=capsys,
    )  # fmt: skip
    assert code == 1
    assert "step-steer.png: cannot write the report: No space left on device" in err
    report = json.loads((out / "step-steer.json").read_text())
    assert "report" not in report
    assert "No space left on device" in report["error"]
    with can.LogReader(str(out / "step-steer.log")) as reader:
        assert sum(1 for _ in reader) > 500  # the log is complete: the failure came after


def test_a_process_run_refuses_pythons_in_process_virtual_bus(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, err = _espsim("run", "-i", "virtual", "--out", str(tmp_path), capsys=capsys)
    assert code == 1
    assert err.startswith("espsim: error: -i virtual: python-can's virtual bus lives inside")
    assert "--lockstep" in err


def test_a_stop_signal_ends_a_lockstep_run_with_its_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGTERM to this process 0.5 s into a 60 s lockstep run: exit 143, the JSON marked, the
    log holds what the recorder took."""
    import threading

    out = tmp_path / "out"
    previous = signal.signal(signal.SIGTERM, lambda *_: None)  # a late signal must not kill us
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGTERM))
    try:
        timer.start()
        code, err = _espsim(
            "run", "--lockstep", "--duration", "60", "--no-plot", "--out", str(out), capsys=capsys
        )
    finally:
        timer.cancel()
        signal.signal(signal.SIGTERM, previous)
    assert code == 143
    assert "espsim: interrupted by SIGTERM" in err
    report = json.loads((out / "sine-with-dwell.json").read_text())
    assert report["interrupted"] == "SIGTERM"
    assert 0 < report["simulated_time_s"] < 60
    assert _frames_in(out / "sine-with-dwell.log") > 0


# --- the deadline monitor sees a stalled task ----------------------------------------------


def _synced_ecu_with_a_stall(stall_s: float) -> tuple[EcuNode, dict[str, float]]:
    """The ECU synced to IMU frames every 10 ms for 0.5 s, not polled for ``stall_s`` (its
    frames queue up, as for a stopped process), then polled again for 0.3 s; the node and its
    last ESP_Monitor values."""
    tx = CODEC.transmitter()
    rx = CODEC.receiver()
    with virtual_buses(2) as (ecu_bus, probe):
        ecu = EcuNode(ecu_bus, CODEC, load_calibration("article"), sync_on="IMU_YawRateAccel")
        stall = (500, 500 + round(stall_s * 1000))
        for k in range(stall[1] + 300):
            now = k * 0.001
            if k % 10 == 3:
                probe.send(tx.encode("IMU_YawRateAccel", IMU, timestamp=now))
            if not stall[0] <= k < stall[1]:
                ecu.poll(now)
            while (msg := probe.recv(0.0)) is not None:
                rx.receive(msg, now)
    assert rx["ESP_Monitor"].status is MessageStatus.OK
    return ecu, dict(rx["ESP_Monitor"].values)


def test_a_stalled_synced_task_counts_its_missed_cycles() -> None:
    ecu, monitor = _synced_ecu_with_a_stall(0.5)
    timing = ecu.timing_summary()
    assert 45 <= timing["missed_cycles"] <= 50  # type: ignore[operator]
    # (a cycle whose measured compute time exceeds 10 ms on a busy machine adds one more)
    assert timing["deadline_overruns"] >= timing["missed_cycles"]  # type: ignore[operator]
    assert timing["longest_gap_ms"] == pytest.approx(500.0, abs=11.0)
    assert monitor["ESPMon_OverrunCount"] >= timing["missed_cycles"]  # type: ignore[operator]


def test_a_task_on_time_or_on_its_fallback_misses_no_cycle() -> None:
    ecu, monitor = _synced_ecu_with_a_stall(0.0)
    assert ecu.timing_summary()["missed_cycles"] == 0
    assert monitor["ESPMon_OverrunCount"] == ecu.overruns  # only measured compute time, if any
    with virtual_buses(1) as (ecu_bus,):  # no IMU at all: the 12 ms fallback grid
        alone = EcuNode(ecu_bus, CODEC, load_calibration("article"), sync_on="IMU_YawRateAccel")
        for k in range(1000):
            alone.poll(k * 0.001)
    assert alone.cycles > 80
    assert alone.timing_summary()["missed_cycles"] == 0


def test_lockstep_runs_miss_no_cycle(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code, _ = _espsim(
        "run", "--lockstep", "--scenario", "step-steer", "--no-plot", "--out", str(out),
        capsys=capsys,
    )  # fmt: skip
    assert code == 0
    ecu = json.loads((out / "step-steer.json").read_text())["ecu"]
    assert ecu["missed_cycles"] == 0  # (overruns: from the measured compute time only)


# --- processes: signals, a lost bus, a stopped ECU -----------------------------------------

ESPSIM = ESPSIM_COMMAND


def _ecu_child(parent: int) -> int:
    """The ECU process of an ``espsim run`` (a forked child shows its parent's command line
    until exec, so this waits for the ECU's own)."""
    found: int = wait_until(
        lambda: next((k for k in child_processes(parent) if " ecu " in command_line(k)), None),
        STARTUP_S,
        "the ECU process started",
    )
    return found


def _bus_of(pid: int) -> can.BusABC:
    """A python-can client on the bus of process ``pid``."""
    return bus_of_process(pid)


def _wait_until_the_car_runs(ecu: int, imu_frames: int = 100) -> None:
    """Until the ECU's bus has carried ``imu_frames`` IMU frames (100: about 1 s of the
    scenario, which starts on the ECU's first brake request)."""
    imu = CODEC.network.message("IMU_YawRateAccel").frame_id
    seen = 0

    def enough() -> bool:
        nonlocal seen
        # all that came (the bus does not wait), but no longer than needed: a busy bus may
        # never leave a 10 ms gap
        while seen < imu_frames and (msg := bus.recv(0.01)) is not None:
            seen += msg.arbitration_id == imu
        return seen >= imu_frames

    with _bus_of(ecu) as bus:
        wait_until(enough, STARTUP_S, f"{imu_frames} IMU frames on the run's bus")


def _frames_in(log: Path) -> int:
    with can.LogReader(str(log)) as reader:
        return sum(1 for _ in reader)


def _start_run(
    tmp_path: Path, *extra: str, duration: float = 20.0
) -> tuple[subprocess.Popen[str], Path]:
    """A real-time ``espsim run --json``, its temporary files in a folder of its own."""
    temp = tmp_path / "tmp"
    temp.mkdir()
    out = ["--out", str(tmp_path / "out"), "--no-plot", "--json"]
    proc = subprocess.Popen(
        [*ESPSIM, "run", "--duration", repr(duration), *out, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "TMPDIR": str(temp)},
    )
    return proc, temp


def _drain(proc: subprocess.Popen[str]) -> Callable[[], tuple[str, str]]:
    """Read ``proc``'s stdout and stderr in a thread as it runs; the returned function waits
    (at most 60 s) for them once it has ended."""
    result: list[tuple[str, str]] = []
    reader = threading.Thread(target=lambda: result.append(proc.communicate()), daemon=True)
    reader.start()

    def outputs() -> tuple[str, str]:
        reader.join(60.0)
        assert result, "the process's output did not end within 60 s of its exit"
        return result[0]

    return outputs


def take_for(bus: can.BusABC, into: list[can.Message], seconds: float) -> None:
    """Append to ``into`` what ``bus`` receives for ``seconds`` (bounded however busy it is)."""
    until = time.monotonic() + seconds
    while (left := until - time.monotonic()) > 0:
        if (msg := bus.recv(min(left, 0.01))) is not None:
            into.append(msg)


@pytest.fixture
def bus_server() -> Iterator[tuple[subprocess.Popen[str], list[str]]]:
    """``espsim bus`` on a free port: the process and the bus arguments of a client."""
    proc = subprocess.Popen(
        [*ESPSIM, "bus", "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("espsim bus listening on 127.0.0.1:"), line
    port = line.strip().rsplit(":", 1)[1]
    yield (
        proc,
        ["-i", "socketcand", "-c", "vcan0", "--bus-kwargs", "host=127.0.0.1", f"port={port}"],
    )
    if proc.poll() is None:
        proc.kill()
    proc.wait(10)


@pytest.mark.processes
@pytest.mark.realtime
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_stop_signal_ends_the_run_keeping_every_frame(tmp_path: Path, signum: int) -> None:
    """The signal to ``espsim run`` alone: exit 128 + signal, the JSON marked, every frame
    the bus server took in in the log, the temporary folder gone, no child left."""
    proc, temp = _start_run(tmp_path)
    try:
        _wait_until_the_car_runs(_ecu_child(proc.pid))
        kids = list(child_processes(proc.pid))
        assert len(kids) == 3  # bus server, plant, ECU
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    name = signal.Signals(signum).name
    assert proc.returncode == 128 + signum, err
    assert f"espsim: interrupted by {name}" in err
    report: dict[str, Any] = json.loads(out)
    assert report["interrupted"] == name
    assert 0 < report["simulated_time_s"] < 20
    channel = next(iter(report["bus"]["channels"].values()))
    logged = _frames_in(Path(report["log"]))
    print(f"{name}: exit {proc.returncode}, {logged} frames logged, {channel['frames_in']} seen")
    assert logged == channel["frames_in"] == report["bus"]["recorded_frames"] > 100
    assert json.loads((tmp_path / "out" / "sine-with-dwell.json").read_text())["interrupted"]
    assert list(temp.iterdir()) == []
    wait_until(lambda: not any(Path(f"/proc/{k}").exists() for k in kids), 10.0, "children gone")


@pytest.mark.processes
@pytest.mark.realtime
def test_on_a_given_bus_the_recorder_keeps_what_an_independent_logger_saw(
    tmp_path: Path, bus_server: tuple[subprocess.Popen[str], list[str]]
) -> None:
    """``espsim run -i socketcand ...`` records in this process: after SIGTERM its log holds
    every frame a python-can client on the same bus (connected before) received."""
    _, bus_args = bus_server
    port = int(bus_args[-1].split("=")[1])
    seen: list[can.Message] = []
    with can.Bus(interface="socketcand", channel="vcan0", host="127.0.0.1", port=port) as bus:
        proc, temp = _start_run(tmp_path, *bus_args)
        outputs = _drain(proc)  # a full stderr pipe would block it
        try:
            imu = CODEC.network.message("IMU_YawRateAccel").frame_id

            def running() -> bool:  # about 1 s of the scenario: 100 IMU frames
                take_for(bus, seen, 0.2)  # bounded: a busy bus must not keep us here
                return sum(m.arbitration_id == imu for m in seen) >= 100

            wait_until(running, STARTUP_S, "the car running")
            proc.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + 60.0
            while proc.poll() is None and time.monotonic() < deadline:
                take_for(bus, seen, 0.05)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        quiet_until = time.monotonic() + 10.0  # what was still on its way to us
        while time.monotonic() < quiet_until and (msg := bus.recv(0.5)) is not None:
            seen.append(msg)
    out, err = outputs()
    assert proc.returncode == 143, f"exit {proc.returncode} (killed after 60 s if -9): {err}"
    report = json.loads(out)
    logged = _frames_in(Path(report["log"]))
    print(f"given bus, SIGTERM: {logged} frames logged, {len(seen)} seen by another client")
    assert logged == len(seen) > 100
    assert list(temp.iterdir()) == []


@pytest.mark.processes
@pytest.mark.realtime
@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGKILL])
def test_losing_the_bus_ends_ecu_plant_and_dump(
    bus_server: tuple[subprocess.Popen[str], list[str]], how: int
) -> None:
    server, bus_args = bus_server
    nodes = {
        "ecu": [*ESPSIM, "ecu", *bus_args],
        "plant": [*ESPSIM, "plant", "--duration", "120", *bus_args],
        "dump": [*ESPSIM, "dump", *bus_args],
    }
    procs = {
        name: subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for name, argv in nodes.items()
    }
    try:
        for name, proc in procs.items():
            assert proc.stdout is not None
            Lines(proc.stdout).wait_for(
                lambda line: line.startswith("espsim") or "::" in line, STARTUP_S, f"{name} up"
            )
        server.send_signal(how)
        server.wait(10)
        gone = time.monotonic()
        ended = {}
        for name, proc in procs.items():
            proc.wait(10)  # bounded: a node that does not notice hangs here
            ended[name] = (time.monotonic() - gone) * 1000
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    print(f"{signal.Signals(how).name} to the bus server: exit after (ms)", ended)
    for name, proc in procs.items():
        assert proc.stderr is not None
        err = proc.stderr.read()
        assert proc.returncode == 1, (name, err)
        last = err.strip().splitlines()[-1]
        assert last.startswith("espsim: error: lost the bus socketcand on vcan0@127.0.0.1:"), err
        assert last.endswith(
            ("connection closed by the server", "Connection reset by peer", "Broken pipe")
        ), err
        assert "Traceback" not in err


@pytest.mark.processes
def test_run_on_a_socketcand_bus_without_a_server_fails_at_once(tmp_path: Path) -> None:
    import socket

    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    bus = ["-i", "socketcand", "-c", "vcan0", "--bus-kwargs", "host=127.0.0.1", f"port={port}"]
    result = subprocess.run(
        [*ESPSIM, "run", *bus, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=8,  # python-can's own client retries for 10 s
        check=False,
    )
    assert result.returncode == 1
    assert result.stderr.startswith(f"espsim: error: no socketcand server at 127.0.0.1:{port}")


@pytest.mark.processes
@pytest.mark.realtime
def test_a_stopped_ecu_process_shows_as_missed_cycles(tmp_path: Path) -> None:
    """SIGSTOP of the ECU process for 0.5 s during the run: about 50 missed cycles and
    deadline overruns in the report, and in the ECU's own ESP_Monitor frames."""
    proc, _ = _start_run(tmp_path, duration=4.0)
    try:
        ecu = _ecu_child(proc.pid)
        _wait_until_the_car_runs(ecu)
        os.kill(ecu, signal.SIGSTOP)
        time.sleep(0.5)
        os.kill(ecu, signal.SIGCONT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    ecu_report = json.loads(out)["ecu"]
    print("ECU stopped for 0.5 s:", ecu_report)
    assert 40 <= ecu_report["missed_cycles"] <= 60
    assert ecu_report["deadline_overruns"] >= ecu_report["missed_cycles"]
    assert ecu_report["longest_gap_ms"] >= 450
    rx = CODEC.receiver()
    monitor = CODEC.network.message("ESP_Monitor").frame_id
    counts, flags = [], []
    with can.LogReader(str(tmp_path / "out" / "sine-with-dwell.log")) as reader:
        for msg in reader:
            if rx.receive(msg, msg.timestamp).usable and msg.arbitration_id == monitor:
                counts.append(rx["ESP_Monitor"].values["ESPMon_OverrunCount"])
                flags.append(rx["ESP_Monitor"].values["ESPMon_Overrun"])
    assert max(counts) >= ecu_report["missed_cycles"]
    assert 1 in flags


@pytest.mark.processes
@pytest.mark.realtime
def test_a_full_disk_under_the_log_stops_a_real_time_run(
    tmp_path: Path, bus_server: tuple[subprocess.Popen[str], list[str]]
) -> None:
    """On a given bus ``espsim run`` records in a thread of its own: its log on /dev/full
    (ENOSPC at the first flush) stops the 20 s run at once, exit 1, the metrics written with
    nothing missing from the trace."""
    _, bus_args = bus_server
    log = tmp_path / "run.log"
    log.symlink_to("/dev/full")
    proc, temp = _start_run(tmp_path, *bus_args, "--log", str(log))
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    assert f"espsim: error: {log}: cannot write the log: No space left on device" in err
    report = json.loads(out)
    assert "No space left on device" in report["error"]
    assert report["simulated_time_s"] < 10
    assert report["frames"]["ESP_BrakeRequest"]["missing"] == 0
    assert list(temp.iterdir()) == []


@pytest.mark.processes
def test_a_full_disk_under_the_recording_stops_the_bus_server(tmp_path: Path) -> None:
    """``espsim bus --record`` on /dev/full: at the first failed flush the server stops with
    exit 1 and a message (in ``espsim run`` the run then stops, naming the bus process)."""
    record = tmp_path / "bus.log"
    record.symlink_to("/dev/full")
    server = subprocess.Popen(
        [*ESPSIM, "bus", "--port", "0", "--record", str(record)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert server.stdout is not None
        port = int(server.stdout.readline().strip().rsplit(":", 1)[1])
        frame = can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False)
        with can.Bus(interface="socketcand", channel="vcan0", host="127.0.0.1", port=port) as bus:
            sent = 0
            while server.poll() is None and sent < 100_000:  # 8 KB of log: a few hundred
                try:
                    bus.send(frame)
                except ConnectionError:  # the server has gone
                    break
                sent += 1
                time.sleep(0.0005 if sent % 50 == 0 else 0.0)
        _, err = server.communicate(timeout=30)
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()
    assert server.returncode == 1, err
    expected = f"espsim: error: --record {record}: cannot write the recording: No space left"
    assert err.strip().splitlines()[-1].startswith(expected), err
    assert sent < 100_000
