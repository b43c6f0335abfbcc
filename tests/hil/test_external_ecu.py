"""External ECUs (issue 15 §2): the user's process as the ECU, ``--ecu external``, the
example ECU written without espsim (examples/external_ecu.py)."""

from __future__ import annotations

import argparse
import ast
import json
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import can
import can.cli
import pytest

from espsim.hil.loop.external import (
    EcuCommandError,
    bus_environment,
    check_command,
    split_command,
    substitute,
)
from espsim.hil.loop.processes import ESPSIM_COMMAND
from espsim.hil.loop.procfs import process_state
from espsim.hil.testing.fault_schedule import Faults
from espsim.hil.testing.sil import Sil, SilConfig

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "external_ecu.py"
SOCKETCAND = {"interface": "socketcand", "channel": "espsim-1", "host": "127.0.0.1", "port": 4}


def _espsim(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*ESPSIM_COMMAND, *args], capture_output=True, text=True, timeout=timeout, check=False
    )


# -- the command and its bus (no processes) ------------------------------------------------
def test_bus_token_becomes_what_can_cli_parses() -> None:
    argv = substitute(split_command("python ecu.py --gain 3 {bus}"), {**SOCKETCAND, "tcp_tune": 1})
    assert argv[:4] == ["python", "ecu.py", "--gain", "3"]
    parser = argparse.ArgumentParser()
    can.cli.add_bus_arguments(parser)
    args = parser.parse_args(argv[4:])
    assert (args.interface, args.channel) == ("socketcand", "espsim-1")
    assert args.bus_kwargs == {"host": "127.0.0.1", "port": 4, "tcp_tune": 1}


def test_bus_token_must_be_an_argument_of_its_own() -> None:
    with pytest.raises(EcuCommandError, match="argument of its own"):
        substitute(["ecu", "--bus={bus}"], SOCKETCAND)
    with pytest.raises(EcuCommandError, match="empty"):
        split_command("  ")


def test_a_command_that_is_not_there_is_a_clear_error() -> None:
    with pytest.raises(EcuCommandError, match="'no-such-ecu-program' is not an executable"):
        check_command("no-such-ecu-program {bus}")
    assert check_command([sys.executable, "x.py"]) == [sys.executable, "x.py"]


def test_python_can_opens_the_bus_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    env = bus_environment(
        {"interface": "virtual", "channel": "extecu-env", "receive_own_messages": True},
        base={"CAN_BITRATE": "125000", "PATH": "/bin"},
    )
    assert env["PATH"] == "/bin" and "CAN_BITRATE" not in env  # the user's old setting gone
    assert (env["CAN_INTERFACE"], env["CAN_CHANNEL"]) == ("virtual", "extecu-env")
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    with can.Bus() as bus:  # no arguments: python-can's configuration, i.e. the environment
        bus.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
        msg = bus.recv(1.0)  # receive_own_messages came through CAN_CONFIG
    assert msg is not None and msg.arbitration_id == 0x123


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--ecu", "external", "--lockstep"], "--lockstep steps every node"),
        (["--ecu-command", "true", "--lockstep"], "runs in its own process on the wall clock"),
        (["--ecu-command", "true", "--ecu", "pd"], "drop --ecu pd"),
        (["--ecu", "external", "--no-esp"], "without an ECU"),
    ],
)
def test_what_cannot_be_combined_is_explained(
    args: list[str], says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from espsim.hil.cli import main

    assert main(["run", "--no-plot", "--out", "/nonexistent-extecu", *args]) == 1
    assert says in capsys.readouterr().err


def test_the_example_imports_only_python_can_and_cantools() -> None:
    tree = ast.parse(EXAMPLE.read_text())
    names = {
        a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
    }
    names |= {
        n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
    }
    assert names - sys.stdlib_module_names == {"can", "cantools"}


# -- processes -----------------------------------------------------------------------------
@pytest.mark.processes
@pytest.mark.realtime
def test_the_example_ecu_drives_the_car_and_its_frames_pass_the_hcu(tmp_path: Path) -> None:
    from espsim.hil.commands.run import add_arguments, build_config, check_external
    from espsim.hil.loop.processes import run_processes
    from espsim.hil.report.metrics import metrics

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    command = f"{shlex.quote(sys.executable)} {shlex.quote(str(EXAMPLE))} {{bus}}"
    args = parser.parse_args(
        ["--scenario", "sine-with-dwell", "--ecu-command", command, "--out", str(tmp_path)]
    )
    check_external(args)
    cfg = build_config(args)
    result = run_processes(cfg, None)
    report = metrics(cfg, result)
    # the plant's HCU and EMS took every request: no E2E, CRC or counter rejects
    checks = ("wrong crc", "wrong dlc", "repeated counter", "wrong sequence", "out of range")
    for name in ("ESP_BrakeRequest", "ESP_EngineRequest"):
        request = result.plant["received"]["messages"][name]
        assert {k: request.get(k, 0) for k in checks} == dict.fromkeys(checks, 0), request
        assert request["lost_frames"] == 0
        assert request["ok"] > 100
    # (timeouts and the HCU's fail-safe releases are not checked: on a loaded machine a
    # starved ECU process misses 50 ms and the HCU lets go, as it should: timing, not frames)
    # it braked: a front wheel well above the master cylinder (0 bar: the driver coasts)
    _, fr = result.trace.signal("HCU_BrakePressure", "HCU_PressureFR")
    _, fl = result.trace.signal("HCU_BrakePressure", "HCU_PressureFL")
    assert max(fr.max(), fl.max()) > 20.0
    assert report["ecu_algorithm"] == "external"
    assert report["metrics"]["yaw_rate_ratio_1s"] is not None
    assert report["verdict"] in ("pass", "fail")  # judged like any ECU's run
    assert report["frames"]["ESP_Status"]["received"] > 50


@pytest.mark.processes
@pytest.mark.realtime
def test_a_dying_external_ecu_stops_the_run_and_leaves_nothing(tmp_path: Path) -> None:
    pid_file = tmp_path / "sleeper.pid"
    # a shell that starts a helper of its own, then becomes the example ECU (bus from the
    # environment) which quits after 1 s of the 6 s run
    script = (
        f"sleep 120 & echo $! > {shlex.quote(str(pid_file))}; "
        f"exec {shlex.quote(sys.executable)} {shlex.quote(str(EXAMPLE))} --duration 1"
    )
    result = _espsim(
        "run",
        "--scenario",
        "sine-with-dwell",
        "--no-plot",
        "--out",
        str(tmp_path),
        "--ecu-command",
        shlex.join(["sh", "-c", script]),
    )
    assert result.returncode == 1
    assert "the ECU command 'sh -c" in result.stderr
    assert "exited with code 0" in result.stderr
    assert '{"external_ecu"' in result.stderr  # the tail of its output
    sleeper = int(pid_file.read_text())
    state = process_state(sleeper)
    assert state is None or state == "Z", "the ECU's helper outlived the run"


@pytest.mark.processes
def test_ecu_external_waits_a_bounded_time(tmp_path: Path) -> None:
    result = _espsim(
        "run", "--ecu", "external", "--ecu-wait", "1", "--no-plot", "--out", str(tmp_path)
    )
    assert result.returncode == 1
    assert "waiting up to 1 s for your ECU on the bus: -i socketcand" in result.stderr
    assert "no ECU on the bus: waited 1 s for the first ESP_BrakeRequest" in result.stderr


@pytest.mark.processes
@pytest.mark.realtime
def test_ecu_external_runs_with_an_ecu_the_user_started(tmp_path: Path) -> None:
    from espsim.hil.bus.server import BusServer

    server = BusServer(port=0).start()
    try:
        bus = ["-i", "socketcand", "-c", "extecu", "--bus-kwargs", "host=127.0.0.1"]
        bus.append(f"port={server.port}")
        options = ["--json", "--no-plot", "--out", str(tmp_path)]
        run = subprocess.Popen(
            [*ESPSIM_COMMAND, "run", "--ecu", "external", "--duration", "2", *options, *bus],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        ecu = subprocess.Popen(
            [sys.executable, str(EXAMPLE), *bus], stderr=subprocess.PIPE, text=True
        )
        try:
            out, err = run.communicate(timeout=90)
        finally:
            ecu.send_signal(signal.SIGTERM)
            _, ecu_err = ecu.communicate(timeout=10)
    finally:
        server.stop()
    assert run.returncode == 0, err
    report = json.loads(out)
    assert report["ecu_algorithm"] == "external"
    assert report["simulated_time_s"] == pytest.approx(2.0, abs=0.01)
    assert report["frames"]["ESP_BrakeRequest"]["received"] > 50
    summary = json.loads(ecu_err.strip().splitlines()[-1])["external_ecu"]
    assert summary["rejected"] == {}  # the plant's frames passed the example's checks too
    assert summary["cycles"] > 50


@pytest.mark.processes
@pytest.mark.realtime
@pytest.mark.sil(
    scenario="sine-with-dwell",
    mode="processes",
    ecu_command=[sys.executable, str(EXAMPLE)],  # no {bus}: the environment names the bus
)
def test_sil_fixture_runs_a_user_ecu_command_with_faults_between(sil: Sil, faults: Faults) -> None:
    assert sil.config.ecu_command is not None
    sil.expect_state("Ready", within=2.0)
    sil.expect_state("Intervening", within=4.0)  # the sine's first peak is at 1.4 s
    # the fault injector sits between plant and ECU as for espsim's own ECU
    faults.corrupt_crc("IMU_YawRateAccel", start=sil.now)
    sil.expect_state("Degraded", within=1.0)  # the example refuses the bad frames


def test_ecu_command_needs_processes_mode() -> None:
    with pytest.raises(ValueError, match="ecu_command needs mode='processes'"):
        Sil(SilConfig(ecu_command=["my-ecu"]))


@pytest.mark.processes
@pytest.mark.realtime
@pytest.mark.sil(mode="processes", ecu_command=[sys.executable, str(EXAMPLE), "{bus}"])
def test_sil_kills_and_restarts_a_user_ecu(sil: Sil, faults: Faults) -> None:
    sil.expect_state("Ready", within=5.0)
    first = sil.children["ecu"]
    faults.kill("ecu", start=sil.now + 0.2, duration=0.8)
    sil.run(0.7)
    last = sil.last("ESP_Status", "ESP_State")
    assert last is not None and last[0] < sil.now - 0.3  # nothing from the dead ECU
    sil.expect_signal("HCU_BrakePressure", "HCU_FailSafe", 1, within=0.5)  # no requests
    sil.expect_state("Ready", within=8.0)  # the command started again
    assert sil.children["ecu"] is not first
    assert sil.children["ecu"].proc.poll() is None
