"""The pytest plugin tests itself: real fixtures, real failures, real leak reports."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from espsim.dbc import MessageStatus
from espsim.hil.testing.fault_schedule import Faults
from espsim.hil.testing.frames import Frames
from espsim.hil.testing.sil import ExpectationError, Sil

ARTICLE_SWD = {"scenario": "sine-with-dwell", "vehicle": "article", "calibration": "article"}


def test_the_plugin_is_registered(pytester: pytest.Pytester) -> None:
    result = pytester.runpytest("--fixtures", "-p", "no:cacheprovider")
    out = result.stdout.str()
    for name in ("sil", "can_bus", "frames", "faults"):
        assert f"\n{name} " in out or f"\n{name}\n" in out or f"{name} -- " in out, name


HEAVY = ("numpy", "can", "cantools", "espsim.hil.testing.sil", "matplotlib", "filterpy", "scipy")


@pytest.mark.processes
def test_importing_the_plugin_is_cheap(tmp_path: Path) -> None:
    """It loads in every pytest session of anyone who installs espsim: pytest and little else
    (the rig, numpy and the CAN stack load when a test asks for a fixture)."""
    code = (
        "import json, sys, espsim.hil.testing.pytest_plugin; "
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    assert json.loads(out.stdout) == []


def test_the_helpers_are_importable_from_the_plugin_as_before() -> None:
    from espsim.hil.testing import pytest_plugin

    assert pytest_plugin.Faults is Faults
    assert pytest_plugin.Frames is Frames
    with pytest.raises(AttributeError, match="no attribute 'Sil'"):
        _ = pytest_plugin.Sil  # type: ignore[attr-defined]


def test_a_passing_and_a_failing_expectation(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(
        """
        import pytest

        def test_ready(sil):
            sil.expect_state("Ready", within=0.5)

        def test_never_intervenes(sil):
            sil.expect_state("Intervening", within=0.2)

        def test_speed(sil):
            sil.expect_signal("ESP_Status", "ESP_VehicleSpeed", 80.0, tolerance=1.0, within=0.5)

        def test_speed_wrong(sil):
            sil.expect_signal("ESP_Status", "ESP_VehicleSpeed", 30.0, tolerance=1.0, within=0.3)
        """
    )
    result = pytester.runpytest("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2, failed=2)
    out = result.stdout.str()
    assert "expected Intervening (2) within 0.2 s" in out
    assert "last seen Ready (1) at t=0.200 s" in out
    assert "ESP_Status.ESP_VehicleSpeed: expected 30 ± 1 within 0.3 s" in out
    assert "from 0 to 80" in out


def test_a_failure_shows_the_users_line_and_the_explanation_not_espsims_frames(
    pytester: pytest.Pytester,
) -> None:
    """Expectations and the fixtures' helpers hide their own frames (``__tracebackhide__``):
    the report is the failing line of the test and the explanation."""
    cases = {
        'sil.expect_state("Intervening", within=0.2)': "expected Intervening (2) within 0.2 s",
        'sil.expect_dtc("U0126", within=0.1)': "DTC U0126: expected active within 0.1 s",
        'sil.expect_signal("ESP_Status", "ESP_VehicleSpeed", 30.0, within=0.3)': (
            "ESP_Status.ESP_VehicleSpeed: expected 30 within 0.3 s"
        ),
        'faults.delay("WSS_WheelSpeeds", -0.004, start=0.0)': (
            "FaultError: delay fault: delay_s must be >= 0, got -0.004"
        ),
        'faults.offset("IMU_YawRateAccel", "Nope", 1.0, start=0.0)': (
            "offset fault: message IMU_YawRateAccel has no signal 'Nope'"
        ),
        'faults.bus_off("ABS", start=0.0)': "no messages are sent by node 'ABS'",
        "frames.unknown_id(0x0B0)": "0x0B0 is in the DBC",
    }
    pytester.makepyfile(
        "\n".join(
            f"def test_{i}(sil, faults, frames):\n    sil.run(0.1)\n    {line}\n"
            for i, line in enumerate(cases)
        )
    )
    result = pytester.runpytest("-p", "no:cacheprovider")
    result.assert_outcomes(failed=len(cases))
    for line, explanation in cases.items():
        result.stdout.fnmatch_lines([f">       {line}", f"E   *{explanation}*"])
    out = result.stdout.str()
    for internal in ("/hil/testing/", "/dbc/", "<string>", "_wait_for", "__post_init__"):
        assert internal not in out, internal


def test_leaks_are_reported(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(
        """
        import threading
        import can

        def test_thread(sil):
            sil.run(0.05)
            stop = threading.Event()
            threading.Thread(target=stop.wait, args=(3.0,), name="forgotten").start()

        def test_channel(sil):
            sil.run(0.05)
            test_channel.bus = can.Bus(interface="virtual", channel=sil.channel + "-extra")
        """
    )
    result = pytester.runpytest("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2, errors=2)
    out = result.stdout.str()
    assert "the test left behind: threads forgotten" in out
    assert "virtual bus channels sil-" in out


@pytest.mark.sil(**ARTICLE_SWD)
def test_expect_dtc_explains_itself(sil: Sil) -> None:
    with pytest.raises(
        ExpectationError,
        match=r"DTC U0126: expected active within 0\.5 s .* "
        r"active: none",
    ):
        sil.expect_dtc("U0126", within=0.5)


def test_frames_fixture_sends_every_broken_variant(sil: Sil, frames: Frames) -> None:
    sil.run(0.3)
    rx = sil.ecu.rx  # type: ignore[union-attr]
    before = dict(rx["SAS_SteeringAngle"].counts)
    frames.wrong_crc("SAS_SteeringAngle")
    frames.wrong_dlc("SAS_SteeringAngle", dlc=5)
    frames.out_of_range("SAS_SteeringAngle", "SAS_SteeringWheelAngle", raw=9000)
    frames.unknown_id(0x7AB)
    frames.raw(0x7AC, b"\x01")
    sil.run(0.002)
    after = rx["SAS_SteeringAngle"].counts
    assert after[MessageStatus.WRONG_CRC] - before[MessageStatus.WRONG_CRC] == 1
    assert after[MessageStatus.WRONG_DLC] - before[MessageStatus.WRONG_DLC] == 1
    assert after[MessageStatus.OUT_OF_RANGE] - before[MessageStatus.OUT_OF_RANGE] == 1
    assert rx.unknown_frames == {0x7AB: 1, 0x7AC: 1}
    with pytest.raises(ValueError, match="is in the DBC"):
        frames.unknown_id(0x0B0)


def test_frames_counters(sil: Sil, frames: Frames) -> None:
    sil.start()
    rx = sil.ecu.rx  # type: ignore[union-attr]
    # a message nobody else sends, so the test owns its counter sequence
    frames.send("ESP_Monitor", ESPMon_OverrunCount=3)
    sil.run(0.002)
    frames.repeated_counter("ESP_Monitor")
    sil.run(0.002)
    assert rx["ESP_Monitor"].status is MessageStatus.REPEATED
    frames.skipped_counter("ESP_Monitor", skip=2)
    sil.run(0.002)
    assert rx["ESP_Monitor"].status is MessageStatus.LOST_FRAMES
    assert rx["ESP_Monitor"].lost_frames == 2


def test_can_bus_sees_what_the_ecu_sees(sil: Sil, can_bus: object) -> None:
    sil.run(0.1)
    names = set()
    while (msg := can_bus.recv(0.0)) is not None:  # type: ignore[attr-defined]
        spec = sil.codec.network.by_frame_id(msg.arbitration_id)
        names.add(spec.name if spec else hex(msg.arbitration_id))
    assert {"SAS_SteeringAngle", "IMU_YawRateAccel", "ESP_BrakeRequest", "ESP_Status"} <= names


def test_trace_as_numpy_arrays(sil: Sil) -> None:
    sil.run(1.0)
    t, v = sil.signal("IMU_YawRateAccel", "IMU_YawRate")
    assert t.shape == v.shape
    assert 99 <= t.size <= 101
    assert (t[1:] > t[:-1]).all()


class TestFaultKinds:
    """Each fault, seen at the ECU's receiver."""

    def test_drop_then_undone(self, sil: Sil, faults: Faults) -> None:
        faults.drop("IMU_YawRateAccel", start=0.5, duration=0.2)
        sil.run(1.0)
        t = sil.trace.times("IMU_YawRateAccel")
        assert not ((t > 0.5) & (t < 0.7)).any()
        assert (t > 0.72).sum() > 20  # back afterwards

    def test_delay(self, sil: Sil, faults: Faults) -> None:
        faults.delay("WSS_WheelSpeeds", 0.004, start=0.0)
        sil.run(0.5)
        t = sil.trace.times("WSS_WheelSpeeds")
        # the plant sends WSS at 2 ms + k·10 ms; they arrive 4 ms later
        cycles = (t - 0.002 - 0.004) / 0.01
        assert np.allclose(cycles, np.round(cycles), atol=1e-6)
        assert t[0] == pytest.approx(0.006)

    def test_count_limited_crc_fault(self, sil: Sil, faults: Faults) -> None:
        fault = faults.corrupt_crc("SAS_SteeringAngle", start=0.3, count=3)
        sil.run(0.6)
        assert fault.hits == 3
        assert sil.ecu.rx["SAS_SteeringAngle"].counts[MessageStatus.WRONG_CRC] == 3  # type: ignore[union-attr]

    def test_freeze_counter_and_bit_flip(self, sil: Sil, faults: Faults) -> None:
        faults.freeze_counter("IMU_YawRateAccel", start=0.3, count=5)
        faults.bit_flip("WSS_WheelSpeeds", bit=30, start=0.3, count=5)
        sil.run(0.6)
        rx = sil.ecu.rx  # type: ignore[union-attr]
        assert rx["IMU_YawRateAccel"].counts[MessageStatus.REPEATED] == 4
        assert rx["WSS_WheelSpeeds"].counts[MessageStatus.WRONG_CRC] == 5

    def test_signal_faults(self, sil: Sil, faults: Faults) -> None:
        faults.value("SAS_SteeringAngle", "SAS_SteeringWheelAngle", -12.3, start=0.2, duration=0.1)
        faults.offset("IMU_YawRateAccel", "IMU_LatAccel", 2.0, start=0.2, duration=0.1)
        faults.gain("WSS_WheelSpeeds", "WSS_SpeedFL", 0.5, start=0.2, duration=0.1)
        sil.run(0.25)
        assert sil.last("SAS_SteeringAngle", "SAS_SteeringWheelAngle")[1] == pytest.approx(-12.3)  # type: ignore[index]
        assert sil.last("IMU_YawRateAccel", "IMU_LatAccel")[1] == pytest.approx(2.0, abs=0.4)  # type: ignore[index]
        assert sil.last("WSS_WheelSpeeds", "WSS_SpeedFL")[1] == pytest.approx(40.0, abs=0.2)  # type: ignore[index]
        sil.run(0.1)
        assert sil.last("WSS_WheelSpeeds", "WSS_SpeedFL")[1] == pytest.approx(80.0, abs=0.3)  # type: ignore[index]
        assert sil.ecu.rx["SAS_SteeringAngle"].counts[MessageStatus.WRONG_CRC] == 0  # type: ignore[union-attr]

    def test_babbling_node_starves_lower_priorities(self, sil: Sil, faults: Faults) -> None:
        faults.babble(start=0.3, duration=0.2, frame_id=0x001)
        sil.run(0.6)
        t = sil.trace.times("SAS_SteeringAngle")
        assert not ((t > 0.3) & (t < 0.5)).any()
        assert sil.ecu.rx.unknown_frames[0x001] == pytest.approx(4500 * 0.2, rel=0.02)  # type: ignore[union-attr]

    def test_bus_off_of_a_node(self, sil: Sil, faults: Faults) -> None:
        faults.bus_off("HCU", start=0.3, duration=0.2)
        with pytest.raises(ValueError, match="no messages are sent by node 'ABS'"):
            faults.bus_off("ABS", start=0.0)
        sil.run(0.6)
        t = sil.trace.times("HCU_BrakePressure")
        assert not ((t > 0.3) & (t < 0.5)).any()

    def test_kill_needs_processes(self, faults: Faults) -> None:
        with pytest.raises(pytest.UsageError, match="needs real processes"):
            faults.kill("ecu", start=0.1)

    def test_unknown_signal(self, faults: Faults) -> None:
        with pytest.raises(LookupError, match="no signal 'Nope'"):
            faults.offset("IMU_YawRateAccel", "Nope", 1.0, start=0.0)


@pytest.mark.sil(mode="processes", esp=False)
@pytest.mark.processes
@pytest.mark.realtime
def test_process_mode_time_starts_once_and_never_runs_back(sil: Sil) -> None:
    """Without an ESP the plant drives off at once and sends while the ECU process starts:
    those frames have times at the rig's start, never later ones that then jump back."""
    sil.run(0.3)
    times = sil.trace.times("IMU_YawRateAccel")
    assert times.size > 10
    assert (np.diff(times) >= 0).all()
    assert times[-1] <= sil.now


@pytest.mark.sil(mode="processes")
@pytest.mark.processes
@pytest.mark.realtime
def test_process_mode_kill_and_restart(sil: Sil, faults: Faults) -> None:
    sil.expect_state("Ready", within=5.0)
    faults.kill("ecu", start=sil.now + 0.2, duration=0.8)
    sil.run(0.7)
    last = sil.last("ESP_Status", "ESP_State")
    assert last is not None and last[0] < sil.now - 0.3  # nothing from the dead ECU
    with pytest.raises(ExpectationError, match="stale"):
        sil.expect_state("Ready", within=0.05)  # an old Ready does not count
    sil.expect_state("Ready", within=8.0)  # restarted (a new process needs about a second)
    sil.run(0.3)
    last = sil.last("ESP_Status", "ESP_State")
    assert last is not None and last[0] > sil.now - 0.25  # the new ECU keeps sending
    assert sil.children["ecu"].proc.poll() is None  # type: ignore[attr-defined]
    # over UDS (the ECU is a process), with the lockstep message
    with pytest.raises(ExpectationError, match=r"DTC U0126: expected active within 0\.2 s"):
        sil.expect_dtc("U0126", within=0.2)
