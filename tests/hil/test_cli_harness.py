"""``espsim run --lockstep``, log formats, ``espsim dump``, ``espsim scenarios``, SocketCAN."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import can
import pytest

from espsim.dbc import Codec
from espsim.hil.cli import main


def _has_vcan0() -> bool:
    """A real SocketCAN vcan0 (kernel AF_CAN support and the interface up)."""
    if not hasattr(socket, "AF_CAN"):
        return False
    try:
        with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as sock:
            sock.bind(("vcan0",))
    except OSError:
        return False
    return True


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_run_lockstep_writes_log_metrics_and_report(
    tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / f"trace{suffix}"
    code = main(
        [
            "run",
            "--lockstep",
            "--scenario",
            "step-steer",
            "--duration",
            "2",
            "--out",
            str(tmp_path),
            "--log",
            str(log),
            "--json",
        ]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["mode"] == "lockstep"
    assert report["log"] == str(log)
    with can.LogReader(str(log)) as reader:
        frames = list(reader)
    total = sum(f["received"] for f in report["frames"].values())
    assert len(frames) == total
    assert json.loads((tmp_path / "step-steer.json").read_text())["scenario"] == "step-steer"
    assert (tmp_path / "step-steer.png").read_bytes()[:4] == b"\x89PNG"


def test_run_summary_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--lockstep", "--no-esp", "--out", str(tmp_path), "--no-plot"]) == 0
    out = capsys.readouterr().out
    assert "verdict    fail" in out  # the sedan without ESP spins in the sine with dwell
    assert "ESP off" in out
    assert "IMU_YawRateAccel" in out


def test_run_rejects_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as usage:  # a range: argparse's usage error
        main(["run", "--lockstep", "--duration", "-1", "--out", str(tmp_path)])
    assert usage.value.code == 2
    assert "argument --duration: -1 is outside" in capsys.readouterr().err
    assert main(["run", "--lockstep", "--vehicle", "assignment", "--out", str(tmp_path)]) == 1
    assert "no calibration named 'assignment'" in capsys.readouterr().err
    assert main(["run", "--lockstep", "--scenario", "nope", "--out", str(tmp_path)]) == 1
    assert "no such scenario" in capsys.readouterr().err


def test_dump_a_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "run.log"
    assert (
        main(
            [
                "run",
                "--lockstep",
                "--scenario",
                "step-steer",
                "--duration",
                "1",
                "--out",
                str(tmp_path),
                "--log",
                str(log),
                "--no-plot",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["dump", "--file", str(log), "-m", "IMU_YawRateAccel", "-n", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3
    assert all(" 0C0#" in line and ":: IMU_YawRateAccel IMU_CRC=" in line for line in lines)
    assert lines[0].endswith("[initial]")  # the first frame: E2E INITIAL
    assert all(line.endswith("[ok]") for line in lines[1:])
    assert main(["dump", "--file", str(log), "--id", "0x1A0", "-n", "1"]) == 0
    assert "ESP_State=" in capsys.readouterr().out
    assert main(["dump", "--file", str(log), "--raw", "-n", "1"]) == 0
    assert "::" not in capsys.readouterr().out


def test_scenarios_listing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    names = {s["name"] for s in data["scenarios"]}
    assert {
        "sine-with-dwell",
        "step-steer",
        "slowly-increasing-steer",
        "double-lane-change",
        "split-mu-braking",
    } <= names
    assert "sine-with-dwell" in data["maneuvers"]


@pytest.mark.skipif(not _has_vcan0(), reason="needs SocketCAN vcan0 (no AF_CAN here)")
@pytest.mark.realtime
def test_nodes_on_socketcan_vcan0() -> None:
    codec = Codec()
    with (
        can.Bus(interface="socketcan", channel="vcan0") as a,
        can.Bus(interface="socketcan", channel="vcan0") as b,
    ):
        frame = codec.transmitter().encode(
            "SAS_SteeringAngle",
            {"SAS_Valid": 1, "SAS_SteeringWheelAngle": 12.3, "SAS_SteeringWheelSpeed": 0},
        )
        a.send(frame)
        got = b.recv(1.0)
        assert got is not None
        rx = codec.receiver()
        assert rx.receive(got, 0.0) is not None
        assert rx.value("SAS_SteeringAngle", "SAS_SteeringWheelAngle") == pytest.approx(12.3)


def test_a_log_format_without_its_library_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        import asammdf  # noqa: F401
    except ImportError:
        code = main(
            [
                "run",
                "--lockstep",
                "--duration",
                "0.2",
                "--log",
                str(tmp_path / "x.mf4"),
                "--out",
                str(tmp_path),
                "--no-plot",
            ]
        )
        assert code == 1
        assert "x.mf4" in capsys.readouterr().err
    assert (
        main(
            [
                "run",
                "--lockstep",
                "--duration",
                "0.2",
                "--log",
                str(tmp_path / "x.xyz"),
                "--out",
                str(tmp_path),
                "--no-plot",
            ]
        )
        == 1
    )
    assert "x.xyz" in capsys.readouterr().err


def test_bus_options_reach_the_child_processes_or_are_refused() -> None:
    import argparse

    from espsim.dbc.errors import ParameterError
    from espsim.hil.commands.run import bus_config
    from espsim.hil.loop.processes import bus_arguments

    args = argparse.Namespace(
        interface="socketcan", channel="can0", fd=True, data_bitrate=2_000_000
    )
    config = bus_config(args)
    assert config == {
        "interface": "socketcan",
        "channel": "can0",
        "fd": True,
        "data_bitrate": 2_000_000,
    }
    assert bus_arguments(config) == [
        "-i",
        "socketcan",
        "-c",
        "can0",
        "--fd",
        "--data-bitrate",
        "2000000",
    ]
    assert bus_config(argparse.Namespace()) is None  # none given: the built-in bus server
    with pytest.raises(ParameterError, match=r"--timing.*cannot pass it"):
        bus_config(argparse.Namespace(interface="pcan", timing=object()))
