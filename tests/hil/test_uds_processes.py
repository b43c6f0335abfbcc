"""UDS over the bus server (issue 18): ``espsim bus``, ``espsim ecu`` and ``espsim plant`` as
processes, ``espsim diag`` as a subprocess, udsoncan's client in this process for the flood;
and the SIL in process mode with a fault from the ``faults`` fixture, read over UDS."""

from __future__ import annotations

import itertools
import json
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from espsim.dbc import Codec
from espsim.ecu.uds.dids import EMULATOR_VIN
from espsim.hil.loop.child_args import bus_arguments
from espsim.hil.loop.processes import ESPSIM_COMMAND
from espsim.hil.testing.fault_schedule import Faults
from espsim.hil.testing.process_network import NetworkConfig, ProcessNetwork
from espsim.hil.testing.sil import Sil
from espsim.hil.testing.uds_client import sleeping_step, stepped_client

pytestmark = [pytest.mark.processes, pytest.mark.realtime]

STANDSTILL = """\
description = "standing still, no pedal (the actuator test needs standstill)"
maneuver = "step-steer"
initial_speed_kph = 0.0
duration_s = 60.0

[step-steer]
angle_deg = 0.0
start_s = 1.0
rate_deg_s = 400.0
"""


@pytest.fixture(scope="module")
def net(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ProcessNetwork]:
    work = tmp_path_factory.mktemp("uds")
    scenario = work / "standstill.toml"
    scenario.write_text(STANDSTILL)
    with ProcessNetwork(work, NetworkConfig(scenario=str(scenario), duration_s=120.0)) as n:
        yield n


def diag(
    bus: dict[str, Any], *args: str, timeout: float = 60.0
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*ESPSIM_COMMAND, "diag", *args, *bus_arguments(bus)],  # the options after the operation
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def diag_json(bus: dict[str, Any], *args: str) -> Any:
    done = diag(bus, *args, "--json")
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def test_diag_session_tester_present_and_dids(net: ProcessNetwork) -> None:
    session = diag_json(net.bus_kwargs, "session", "extended")
    assert session == {"session": "extended", "p2_ms": 50.0, "p2_star_s": 5.0}
    values = diag_json(net.bus_kwargs, "read", "F190", "0100", "0104", "0108")
    assert values["F190"]["value"] == EMULATOR_VIN
    assert values["0100"]["value"] == pytest.approx(0.0, abs=0.5)  # km/h: standing
    assert values["0104"]["value"] == "Ready"
    done = diag(net.bus_kwargs, "tester-present", "--every", "0.2", "--count", "3")
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "tester_present: 3"


def test_diag_errors_are_one_line(net: ProcessNetwork, tmp_path: Path) -> None:
    done = diag(net.bus_kwargs, "read", "BEEF")
    assert done.returncode == 1
    assert (
        done.stderr.strip()
        .splitlines()[-1]
        .endswith("negative response to ReadDataByIdentifier: 0x31 RequestOutOfRange")
    )
    nobody = {**net.bus_kwargs, "channel": "nobody-here"}
    done = diag(nobody, "read", "F190", "--p2", "0.2")
    assert done.returncode == 1
    line = done.stderr.strip().splitlines()[-1]
    assert "no answer from the ECU at 0x713 within P2*/P2 (0.2 s client timeout)" in line
    print(line)


def _pressures(net: ProcessNetwork, codec: Codec, since: float) -> list[tuple[float, float]]:
    spec = codec.network.message("HCU_BrakePressure")
    out = []
    for f in net.snapshot():
        if f.arbitration_id == spec.frame_id and f.t >= since:
            values = spec.cantools_message.decode(f.data, decode_choices=False)
            out.append((f.t, float(values["HCU_PressureFL"])))
    return out


def test_diag_actuator_test_moves_the_wheel_pressure_and_releases(net: ProcessNetwork) -> None:
    codec = Codec()
    since = time.time()
    result = diag_json(net.bus_kwargs, "actuator-test", "FL", "30", "1.5")
    time.sleep(0.3)
    series = _pressures(net, codec, since)
    peak = max(p for _, p in series)
    print(f"actuator test over the bus server: FL peak {peak:.1f} bar, last {series[-1][1]} bar")
    assert result["state"] == "completed"
    assert peak > 25.0
    assert series[-1][1] < 3.0  # released


def test_a_request_flood_does_not_make_the_ecu_miss_its_deadline(net: ProcessNetwork) -> None:
    codec = Codec()
    mon = codec.network.message("ESP_Monitor")

    def monitor() -> tuple[float, float]:  # overrun count, cycle time max in the last frame
        last = next((f for f in reversed(net.snapshot()) if f.arbitration_id == mon.frame_id), None)
        assert last is not None, "no ESP_Monitor frame from the ECU"
        v = mon.cantools_message.decode(last.data, decode_choices=False)
        return float(v["ESPMon_OverrunCount"]), float(v["ESPMon_CycleTimeMax"])

    time.sleep(1.0)
    overruns_before, _ = monitor()
    mark = len(net.snapshot())
    quiet = [
        float(mon.cantools_message.decode(f.data, decode_choices=False)["ESPMon_CycleTimeMax"])
        for f in net.snapshot()[-1000:]
        if f.arbitration_id == mon.frame_id
    ] or [0.0]
    with can.Bus(**net.bus_kwargs) as bus:
        client = stepped_client(bus, codec.network, sleeping_step(0.0002), time.monotonic)
        requests = 0
        with client:
            end = time.monotonic() + 5.0
            while time.monotonic() < end:
                client.read_data_by_identifier([0x0100, 0x0101, 0x0104, 0x0105])
                client.tester_present()
                requests += 2
    time.sleep(0.2)
    overruns_after, _ = monitor()
    frames = net.snapshot()[mark:]
    maxima = [
        float(mon.cantools_message.decode(f.data, decode_choices=False)["ESPMon_CycleTimeMax"])
        for f in frames
        if f.arbitration_id == mon.frame_id
    ] or [0.0]
    status = codec.network.message("ESP_Status").frame_id
    times = [f.t for f in frames if f.arbitration_id == status]
    gaps = sorted(b - a for a, b in itertools.pairwise(times)) or [0.0]
    print(
        f"process flood: {requests} requests in 5 s ({requests / 5:.0f}/s), "
        f"{overruns_after - overruns_before:g} overruns, ESP_Monitor cycle max "
        f"{max(maxima):.2f} ms (before: {max(quiet):.2f} ms), ESP_Status gap p99 "
        f"{gaps[int(0.99 * len(gaps))] * 1e3:.1f} "
        f"max {gaps[-1] * 1e3:.1f} ms (20 ms nominal)"
    )
    assert requests > 200
    assert overruns_after - overruns_before <= 5  # 500 cycles: within 1 %


@pytest.mark.sil(mode="processes", scenario="step-steer")
def test_expect_dtc_and_read_dtc_in_process_mode(sil: Sil, faults: Faults) -> None:
    sil.expect_state("Ready", within=5.0)
    faults.drop("SAS_SteeringAngle", start=sil.now + 0.1, duration=0.6)
    sil.expect_dtc("U0126", within=2.0)  # over UDS
    ecu_bus = sil.rig._ecu_bus
    dtcs = diag_json(ecu_bus, "read-dtc", "--snapshot")
    sas = next(d for d in dtcs if d["code"] == "U0126")
    assert {s["did"] for s in sas["snapshots"]} == {"0100", "0101", "0107", "0104"}
    print(f"read-dtc in process mode: {sas}")
    sil.run(1.0)
    # A clear empties the memory; a DTC read after it is a new failure, and only a new failure
    # the ECU reported on the bus (ESP_ActiveDTCs > 0 after the clear) excuses one. On CI's
    # loaded machine (load 8 on 2 cores) the ECU once went > 30 ms without inputs right after
    # the clear: all five lost-communication DTCs were stored again (status 0x2E). Such a
    # round is repeated, at most three times.
    for _ in range(3):
        cleared_at = sil.now
        assert diag_json(ecu_bus, "clear-dtc") == {"cleared": True}
        read = diag_json(ecu_bus, "read-dtc")
        sas = sil.last("SAS_SteeringAngle", "SAS_SteeringWheelAngle")
        over = sil.last("ESP_Monitor", "ESPMon_OverrunCount")
        after = sil.rig.read_dtcs()
        sil.run(0.1)
        t, active = sil.signal("ESP_Status", "ESP_ActiveDTCs")
        new_failure = bool((active[t > cleared_at] > 0).any())
        print(
            f"after the clear at t={cleared_at:.2f} s: espsim diag {read}, the rig {after}, "
            f"last SAS {sas}, {over}, a DTC active on the bus since: {new_failure}"
        )
        if not new_failure:
            break
    assert read == []
    # the rig's tester saw espsim diag's responses on 0x77D too: they must not be read as its
    # own (they were: U0126 0xAF, the status in the earlier read-dtc's answer)
    assert after == []
    from espsim.hil.testing.sil import ExpectationError

    # the lockstep message, read over UDS: a DTC that does not come
    with pytest.raises(
        ExpectationError,
        match=r"DTC C0196: expected active within 0\.3 s \(t=[0-9.]+ to [0-9.]+ s\); "
        r"active: .*; stored since clear: ",
    ):
        sil.expect_dtc("C0196", within=0.3)


def test_the_dtc_memory_survives_an_ecu_restart_with_a_dtc_file(tmp_path: Path) -> None:
    dtc_file = tmp_path / "dtcs.json"
    config = NetworkConfig(ecu_args=("--dtc-file", str(dtc_file)))
    with ProcessNetwork(tmp_path, config) as net:
        time.sleep(1.0)
        net.pause("plant")  # every sensor message stops: lost-communication DTCs
        time.sleep(0.5)
        net.resume("plant")
        time.sleep(1.0)
        before = {d["code"]: d for d in diag_json(net.bus_kwargs, "read-dtc")}
        assert "U0126" in before
        net.restart("ecu")  # SIGTERM: the ECU saves its memory, the new one loads it
        time.sleep(0.5)
        after = {d["code"]: d for d in diag_json(net.bus_kwargs, "read-dtc")}
        print(f"DTCs before the restart: {sorted(before)}; after: {sorted(after)}")
        assert dtc_file.exists()
        assert "U0126" in after and not after["U0126"]["test_failed"]  # stored, not failing
        assert after["U0126"]["confirmed"]
