"""The ECU node: its frames on the bus, its task monitor, and garbage that never breaks it."""

from __future__ import annotations

import math

import pytest
from closed_loop import closed_loop
from hypothesis import given, settings
from hypothesis import strategies as st

from espsim.dbc import Codec, MessageStatus, Receiver
from espsim.dbc.raw import frame
from espsim.ecu.calibration import load_calibration
from espsim.ecu.esp import EspFunction, EspInputs, EspOutputs, EspState
from espsim.ecu.node import EcuNode
from espsim.hil.loop.lockstep import virtual_buses
from espsim.plant.driver import DriverInput, SineWithDwell
from espsim.plant.vehicle import load_vehicle

CODEC = Codec()
CAL = load_calibration("article")


def _ecu_alone_for_a_second() -> tuple[EcuNode, dict[str, list[float]], Receiver]:
    """The ECU with no sensors on its bus for 1 s of lockstep time: the node, the times each
    message was received at, and the receiver that took them."""
    with virtual_buses(2) as (ecu_bus, probe):
        ecu = EcuNode(ecu_bus, CODEC, CAL)
        rx = CODEC.receiver()
        seen: dict[str, list[float]] = {}
        for k in range(1001):
            now = k * 0.001
            ecu.poll(now)
            while (msg := probe.recv(0.0)) is not None:
                status = rx.receive(msg, now)
                if status is not None and status.usable:  # accepted (the first: INITIAL)
                    spec = CODEC.network.by_frame_id(msg.arbitration_id)
                    assert spec is not None
                    seen.setdefault(spec.name, []).append(now)
    return ecu, seen, rx


def test_frames_cycle_times_and_task_monitor() -> None:
    ecu, seen, rx = _ecu_alone_for_a_second()
    assert len(seen["ESP_BrakeRequest"]) == 101
    assert len(seen["ESP_EngineRequest"]) == 101
    assert len(seen["ESP_Status"]) == 51
    assert len(seen["ESP_Monitor"]) == 11
    status = rx["ESP_Status"].values
    assert status["ESP_State"] == int(EspState.DEGRADED)  # no sensors on this bus
    assert status["ESP_WarningLamp"] == 1
    assert status["ESP_ActiveDTCs"] == 5  # every input lost, the engine ECU's too
    monitor = rx["ESP_Monitor"].values
    assert monitor["ESPMon_OverrunCount"] == ecu.overruns
    assert monitor["ESPMon_CycleTimeLast"] > 0  # measured: its bound is the test below
    summary = ecu.summary()
    assert summary["cycles"] == 101
    codes = {d["code"] for d in summary["dtcs"]}  # type: ignore[index,union-attr]
    assert codes == {"U0126", "U0123", "U0121", "U0129", "U0100"}


@pytest.mark.realtime
def test_the_task_monitor_reports_a_cycle_time_within_the_10_ms_task() -> None:
    """ESPMon_CycleTimeLast is the wall-clock compute time of the last cycle: a busy machine
    can stretch one beyond 10 ms."""
    _, _, rx = _ecu_alone_for_a_second()
    assert 0 < rx["ESP_Monitor"].values["ESPMon_CycleTimeLast"] < 10.0


def test_overruns_are_counted_and_logged_when_a_cycle_is_late(
    caplog: pytest.LogCaptureFixture,
) -> None:
    with virtual_buses(1) as (bus,):
        ecu = EcuNode(bus, CODEC, CAL)
        ecu.poll(0.0)
        ecu.poll(0.035)  # 35 ms later: the cycles due at 10 and 20 ms were missed
        assert ecu.overruns == 2
        assert ecu.cycles == 2
    assert "2 deadline overrun(s) so far" in caplog.text


FRAMES = st.lists(
    st.tuples(
        st.one_of(
            st.sampled_from([s.frame_id for s in CODEC.network.messages]), st.integers(0, 0x7FF)
        ),
        st.binary(min_size=0, max_size=8),
    ),
    min_size=1,
    max_size=60,
)


@settings(max_examples=60)
@given(frames=FRAMES, seed=st.integers(0, 3))
def test_garbage_never_raises_and_pressures_stay_in_limits(
    frames: list[tuple[int, bytes]], seed: int
) -> None:
    driver = DriverInput("swd", 22.0, 1.5, SineWithDwell(180.0, start_s=0.2))
    with closed_loop(load_vehicle("article"), driver, seed=seed) as rig:
        attacker = rig.gateway.b  # the ECU's side of the gateway
        for i, (arbitration_id, data) in enumerate(frames):
            rig.runner.run(0.02)
            attacker.send(frame(arbitration_id, data))
            if i % 3 == 0:  # a burst of the same garbage
                attacker.send(frame(arbitration_id, data))
        rig.runner.run(0.1)
    assert rig.ecu.fault is None
    limit = CAL.allocation.max_pressure_bar
    for out in rig.trace.ecu:
        assert all(0.0 <= p <= limit for p in out.pressures_bar)
        assert all(math.isfinite(x) for x in (out.side_slip_rad, out.yaw_moment_nm))


class _BrokenEsp(EspFunction):
    def step(self, now: float, inp: EspInputs) -> EspOutputs:
        raise ZeroDivisionError("injected")


def test_an_exception_in_the_algorithm_means_fault_and_no_braking() -> None:
    with virtual_buses(2) as (bus, probe):
        ecu = EcuNode(bus, CODEC, CAL)
        ecu.esp = _BrokenEsp(CAL)  # a subclass works also where ecu.esp is compiled
        ecu.poll(0.0)
        assert ecu.fault == "ZeroDivisionError: injected"
        assert ecu.last_output is not None
        assert ecu.last_output.state is EspState.FAULT
        assert ecu.last_output.pressures_bar == (0.0, 0.0, 0.0, 0.0)
        rx = CODEC.receiver()
        while (msg := probe.recv(0.0)) is not None:
            rx.receive(msg, 0.0)
        assert rx["ESP_Status"].values["ESP_State"] == int(EspState.FAULT)
        request = rx["ESP_BrakeRequest"].values
        assert [request[f"BrkReq_Control{w}"] for w in ("FL", "FR", "RL", "RR")] == [0] * 4


def test_a_sync_frame_handed_in_by_the_loop_starts_the_cycle() -> None:
    """``on_frame`` (for loops that wait on the bus themselves) then ``poll`` at the same time:
    the IMU frame starts the cycle at once, as if ``poll`` had read it from the bus."""
    tx = CODEC.transmitter()
    imu = {
        "IMU_YawRateValid": 1,
        "IMU_LatAccelValid": 1,
        "IMU_LongAccelValid": 1,
        "IMU_YawRate": 0.0,
        "IMU_LatAccel": 0.0,
        "IMU_LongAccel": 0.0,
    }
    with virtual_buses(2) as (ecu_bus, _probe):
        ecu = EcuNode(ecu_bus, CODEC, CAL, sync_on="IMU_YawRateAccel")
        ecu.poll(0.0)  # the first cycle starts the time grid
        assert ecu.cycles == 1
        ecu.poll(0.004)
        assert ecu.cycles == 1  # not due on the grid, no sync frame
        ecu.on_frame(tx.encode("IMU_YawRateAccel", imu), 0.007)
        ecu.poll(0.007)
        assert ecu.cycles == 2  # the sync frame started it, 3 ms before the grid would
        assert ecu.rx["IMU_YawRateAccel"].status is MessageStatus.INITIAL  # the first frame
        ecu.poll(0.0075)
        assert ecu.cycles == 2  # the sync request was used up
        assert ecu.next_deadline_s() == pytest.approx(0.017)  # the next IMU frame, expected


def test_without_sync_the_ecu_expects_no_frame() -> None:
    with virtual_buses(1) as (ecu_bus,):
        ecu = EcuNode(ecu_bus, CODEC, CAL)
        ecu.poll(0.0)
        assert ecu.next_deadline_s() is None


def test_the_torque_reduction_goes_to_the_engine_ecu_every_cycle() -> None:
    """ESP_EngineRequest carries the reduction ESP_Status shows (issue 13 §4), every cycle:
    the article car's sine with dwell on μ 0.35, where the ESP intervenes."""
    from espsim.hil.loop.rig import LockstepRig, resolve

    with LockstepRig(resolve("sine-with-dwell", "article")) as rig:
        rig.run(4.0)
        t_req, reduction = rig.trace.signal("ESP_EngineRequest", "EngReq_TorqueReduction")
        _, active = rig.trace.signal("ESP_EngineRequest", "EngReq_Active")
        t_status, status = rig.trace.signal("ESP_Status", "ESP_TorqueReduction")
    assert len(t_req) == pytest.approx(2 * len(t_status), abs=2)  # 10 ms against 20 ms
    assert status.max() > 0.0  # the ESP asked for less torque
    by_time = dict(zip(t_req.round(4), reduction, strict=True))
    assert all(by_time[t] == v for t, v in zip(t_status.round(4), status, strict=True))
    assert ((reduction > 0) == (active == 1)).all()


def test_inputs_are_espinputs_with_every_field_in_place() -> None:
    """The node builds EspInputs as a plain tuple (speed): the fields must land by name."""
    ecu, _seen, _rx = _ecu_alone_for_a_second()
    inputs = ecu.inputs(1.0)
    assert type(inputs) is EspInputs and len(inputs) == len(EspInputs._fields)
    assert inputs.yaw_rate_rad_s is None and inputs.master_cylinder_bar is None
    for name in ("sas", "imu", "wss", "hcu", "ems"):
        health = getattr(inputs, name)
        assert type(health).__name__ == "InputHealth" and health.age_s is None
        assert health.timeout_s > 0.0
    assert inputs.ems is not None and inputs.ems.lost(1.0, 0.5)
