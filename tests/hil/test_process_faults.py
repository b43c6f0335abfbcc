"""Process faults and flooding over ``espsim bus`` (issue 17 §3).

kill -9 and SIGSTOP/SIGCONT of the ECU, the plant and the bus server while the article car's
ESC brakes a wheel in the sine with dwell; a restarted process recovering without restarting
the other; a babbling node on the modelled bus. Every time is a bus timestamp (the bus server's
kernel receive time), never this process's clock; the only timing limit asserted is the
issue's 50 ms. The figures are printed (``pytest -s``) for the README's table.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import can
import pytest
from process_bus import wait_until_the_ecu_sends
from waiting import wait_until

from espsim.dbc import Codec
from espsim.ecu.calibration import load_calibration
from espsim.hil.bus.wire import frame_time
from espsim.hil.loop.processes import ESPSIM_COMMAND
from espsim.hil.loop.procfs import child_processes, command_line, process_state
from espsim.hil.testing import fault_timing as ft
from espsim.hil.testing.process_network import NetworkConfig, ProcessNetwork

pytestmark = [pytest.mark.processes, pytest.mark.realtime]

LIMIT_S = 0.050
"""s: issue 17 §3, from the last valid brake request to the driver's pressure."""
OUTAGE_S = 0.5
"""s a killed or stopped node stays away."""
STARTUP_S = 30.0
"""s: generous; a loaded 2-core machine starts Python processes in a few seconds."""
DEGRADED, READY, INTERVENING = 3, 1, 2
LOST_COMMUNICATION = {"U0126", "U0123", "U0121", "U0129", "U0100"}
"""The ECU's lost-communication DTCs: SAS, IMU, wheel speeds, HCU, engine ECU (all plant)."""

CODEC = Codec()
RELEASE_S = load_calibration("article").diagnostics.degraded_release_s
"""s: a degraded ESP ramps its pressures down to zero within this, then controls nothing."""
INPUT_TIMEOUT_S = CODEC.network.message("IMU_YawRateAccel").default_timeout_s or 0.03
"""s: an input older than this is lost (the ECU degrades on the next cycle)."""
PLANT_IDS = frozenset(
    s.frame_id
    for s in CODEC.network.messages
    if set(s.senders) & {"SAS", "IMU", "WSS", "HCU", "EMS"}
)


@pytest.fixture
def network(tmp_path: Path) -> Iterator[ProcessNetwork]:
    net = ProcessNetwork(tmp_path).start()
    try:
        yield net
    finally:
        net.stop()


def _braking(frames: list[ft.Frame]) -> bool:
    """The ESC has built more than 8 bar above the driver on a wheel (the latest HCU frame)."""
    hcu = ft.decoded(CODEC, frames[-40:], ft.HCU)
    return bool(hcu) and ft.above_master(hcu[-1][1]) > 8.0


def _fault(net: ProcessNetwork, how: str, name: str) -> float:
    return net.kill(name) if how == "kill" else net.pause(name)


def _back(net: ProcessNetwork, how: str, name: str) -> float:
    return net.restart(name) if how == "kill" else net.resume(name)


def _changes(status: list[tuple[float, dict[str, float]]], since: float) -> str:
    """ESP_State and ESP_ActiveDTCs each time they change after ``since`` (bus s)."""
    out, last = [], None
    for t, v in status:
        now = (int(v["ESP_State"]), int(v["ESP_ActiveDTCs"]))
        if t > since and now != last:
            out.append(f"{t - since:+.2f} s {now}")
            last = now
    return ", ".join(out)


def _status(frames: list[ft.Frame]) -> list[tuple[float, dict[str, float]]]:
    return ft.decoded(CODEC, frames, "ESP_Status")


@pytest.mark.parametrize("how", ["kill", "stop"])
def test_a_lost_ecu_hands_the_brakes_back_within_50_ms_and_comes_back(
    network: ProcessNetwork, how: str
) -> None:
    network.wait_for(_braking, STARTUP_S, "the ESC braking a wheel in the dwell")
    fault = _fault(network, how, "ecu")
    time.sleep(OUTAGE_S)
    back = _back(network, how, "ecu")

    def resumed(frames: list[ft.Frame]) -> float | None:  # an HCU frame back to normal
        requests = [t for t, _ in ft.decoded(CODEC, frames, ft.REQUEST) if t > fault]
        hcu = ft.decoded(CODEC, frames, ft.HCU)
        return requests and ft.first_after(hcu, requests[0], "HCU_FailSafe", 0)  # type: ignore[return-value]

    normal = network.wait_for(resumed, STARTUP_S, "brake requests again, the HCU out of fail-safe")
    frames = network.snapshot()
    release = ft.release(CODEC, frames, fault)
    first_request = next(t for t, _ in ft.decoded(CODEC, frames, ft.REQUEST) if t > fault)
    print(
        f"\nECU {how}: built {release.controlled_bar:.2f} bar above the driver; fail-safe "
        f"{release.failsafe_after_s} s, within 1 bar {release.pressure_after_s} s after the "
        f"last request; requests again {first_request - back:+.3f} s after SIGCONT/ready, "
        f"HCU normal {normal - first_request:.3f} s after the first"
    )
    last = [v for t, v in ft.decoded(CODEC, frames, ft.REQUEST) if t == release.last_request_s]
    assert ft.controls(last[0]) and release.controlled_bar > 2.0  # it was braking
    assert release.failsafe_after_s is not None
    assert release.failsafe_after_s <= LIMIT_S
    assert release.pressure_after_s is not None  # and the pressure followed the driver's
    assert first_request - release.last_request_s >= OUTAGE_S - 0.1  # nothing in between
    assert network.starts["plant"] == 1
    assert network.children["plant"].proc.poll() is None
    if how == "kill":  # a new ECU process: Init, then Ready (or at once Intervening: the car
        # is still in the dwell) once it has every input
        network.wait_for(
            lambda f: any(
                t > first_request and v["ESP_State"] in (READY, INTERVENING) for t, v in _status(f)
            ),
            STARTUP_S,
            "the new ECU Ready or Intervening",
        )


def test_a_stopped_ecu_counts_the_cycles_it_missed(network: ProcessNetwork) -> None:
    network.wait_for(_braking, STARTUP_S, "the ESC braking a wheel in the dwell")
    network.pause("ecu")
    time.sleep(OUTAGE_S)
    network.resume("ecu")
    time.sleep(0.3)
    assert network.children["ecu"].stop() == 0
    summary = network.ecu_summary(1)
    print(
        f"\nECU stopped {OUTAGE_S} s: {summary['deadline_overruns']} deadline overruns, "
        f"{summary.get('missed_cycles')} missed cycles, longest gap "
        f"{summary.get('longest_gap_ms')} ms"
    )
    assert summary["deadline_overruns"] >= 0.8 * OUTAGE_S / 0.010, summary["deadline_overruns"]


@pytest.mark.parametrize("how", ["kill", "stop"])
def test_a_lost_plant_makes_the_ecu_passive_with_its_dtcs_and_it_recovers(
    network: ProcessNetwork, how: str
) -> None:
    network.wait_for(_braking, STARTUP_S, "the ESC braking a wheel in the dwell")
    fault = _fault(network, how, "plant")

    def degraded(frames: list[ft.Frame]) -> float | None:
        return ft.first_after(_status(frames), fault, "ESP_State", DEGRADED)

    degraded_at = network.wait_for(degraded, 5.0, "the ECU Degraded")
    time.sleep(max(0.0, OUTAGE_S - (time.time() - fault)))
    back = _back(network, how, "plant")

    def inputs_back(frames: list[ft.Frame]) -> float | None:  # the 5 lost-comm DTCs cleared
        return next((t for t, v in _status(frames) if t > back and v["ESP_ActiveDTCs"] <= 1), None)

    def recovered(frames: list[ft.Frame]) -> float | None:
        return next(
            (
                t
                for t, v in _status(frames)
                if t > back and v["ESP_State"] in (READY, INTERVENING) and v["ESP_ActiveDTCs"] == 0
            ),
            None,
        )

    comm_at = network.wait_for(inputs_back, STARTUP_S, "the lost-communication DTCs cleared")
    # (at most one left: the steering-plausibility C0455 can stay failed for up to 23 s after
    # the car came back, see the README)
    ready_at = network.wait_for(recovered, 2 * STARTUP_S, "the ECU Ready again, no DTC active")
    frames = network.snapshot()
    lost = max(f.t for f in frames if f.arbitration_id in PLANT_IDS and f.t <= fault + 0.005)
    plant_back = min(f.t for f in frames if f.arbitration_id in PLANT_IDS and f.t > lost + 0.1)
    away = [v for t, v in _status(frames) if degraded_at <= t < plant_back]
    requests = [(t, v) for t, v in ft.decoded(CODEC, frames, ft.REQUEST) if lost < t < plant_back]
    controlling = [t for t, v in requests if ft.controls(v)]
    released = max(controlling, default=lost) - lost  # the ESC's ramp down when degraded
    passive = [v for t, v in requests if t > lost + INPUT_TIMEOUT_S + RELEASE_S + 0.020]
    timeline = _changes(_status(frames), plant_back)
    state = next(v["ESP_State"] for t, v in _status(frames) if t == ready_at)
    assert network.children["ecu"].stop() == 0  # SIGTERM: the ECU writes its summary
    dtcs = {d["code"]: d for d in network.ecu_summary(1)["dtcs"]}
    print(
        f"\nplant {how}: Degraded {degraded_at - lost:.3f} s after its last frame, DTCs "
        f"{sorted(dtcs)} ({max(v['ESP_ActiveDTCs'] for v in away):.0f} active), "
        f"last controlling request {released:.3f} s after it, {len(passive)} passive ones; "
        f"inputs back {comm_at - plant_back:.3f} s, state {state:.0f} "
        f"{ready_at - plant_back:.3f} s after its first frame "
        f"(state, active DTCs since: {timeline})"
    )
    assert away and all(v["ESP_State"] == DEGRADED and v["ESP_WarningLamp"] == 1 for v in away)
    assert all(v["ESP_ActiveDTCs"] == len(LOST_COMMUNICATION) for v in away[1:])
    assert passive and not any(ft.controls(v) for v in passive)
    assert set(dtcs) >= LOST_COMMUNICATION
    for code in LOST_COMMUNICATION:  # history kept: failed since clear, no longer failing
        assert dtcs[code]["occurrences"] >= 1 and not dtcs[code]["test_failed"], dtcs[code]
    assert network.starts["ecu"] == 1  # the ECU was never restarted


def test_a_killed_bus_server_ends_both_nodes_with_a_message(network: ProcessNetwork) -> None:
    network.wait_for(_braking, STARTUP_S, "the ESC braking a wheel in the dwell")
    network.kill("bus")
    for name in ("plant", "ecu"):
        assert network.children[name].proc.wait(10.0) == 1, name
        text = network.stderr(name)
        print(f"\n{name}: {text.strip().splitlines()[-1] if text.strip() else ''}")
        assert "Traceback" not in text and "espsim" in text and "bus" in text, text


def test_a_stopped_bus_server_for_0_3_s_is_survived(network: ProcessNetwork) -> None:
    network.wait_for(_braking, STARTUP_S, "the ESC braking a wheel in the dwell")
    stopped = network.pause("bus")
    time.sleep(0.3)
    resumed = network.resume("bus")

    def recovered(frames: list[ft.Frame]) -> float | None:  # Degraded, then inputs back
        status = _status(frames)
        seen = ft.first_after(status, stopped, "ESP_State", DEGRADED)
        return seen and next(  # type: ignore[return-value]
            (t for t, v in status if t > seen and v["ESP_ActiveDTCs"] <= 1), None
        )  # (at most one left: a steering-plausibility DTC of a car that spun meanwhile)

    back_at = network.wait_for(recovered, STARTUP_S, "Degraded, then every input back")
    time.sleep(0.2)
    frames = network.snapshot()
    status = _status(frames)
    degraded_at = ft.first_after(status, stopped, "ESP_State", DEGRADED)
    assert degraded_at is not None
    hcu = ft.decoded(CODEC, frames, ft.HCU)
    released = ft.first_after(hcu, stopped, "HCU_FailSafe", 1)
    alive = {n: network.children[n].proc.poll() is None for n in ("bus", "plant", "ecu")}
    assert network.children["ecu"].stop() == 0
    dtcs = {d["code"]: d for d in network.ecu_summary(1)["dtcs"]}
    lost = {c: round(d["last_failed_s"] - d["first_failed_s"], 3) for c, d in dtcs.items()}
    failsafe = None if released is None else round(released - stopped, 3)
    print(
        f"\nbus server stopped {resumed - stopped:.3f} s: Degraded {degraded_at - stopped:+.3f} "
        f"s after SIGSTOP, HCU fail-safe {failsafe} s, inputs back {back_at - resumed:.3f} s "
        f"after SIGCONT (bus times); DTCs failing for (ECU clock, s) {lost}; state since: "
        f"{_changes(status, resumed)}"
    )
    assert alive == {"bus": True, "plant": True, "ecu": True}
    assert set(dtcs) & LOST_COMMUNICATION  # the ECU saw its inputs time out
    assert not any(dtcs[c]["test_failed"] for c in set(dtcs) & LOST_COMMUNICATION)  # all back
    assert network.listener_error is None


def test_a_killed_bus_server_stops_espsim_run_with_a_message_and_keeps_the_log(
    tmp_path: Path,
) -> None:
    out = tmp_path / "out"
    log = out / "run.log"
    run = ["run", "--duration", "10", "--out", str(out), "--no-plot", "--log", str(log)]
    proc = subprocess.Popen(
        [*ESPSIM_COMMAND, *run],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        kids = wait_until(lambda: _three_started(proc.pid), STARTUP_S, "bus, plant and ECU up")
        ecu = next(k for k in kids if " ecu " in command_line(k))
        _wait_until_the_ecu_sends(ecu)
        time.sleep(1.0)  # the scenario under way
        bus = next(k for k in kids if " bus " in command_line(k))
        killed = time.time()
        os.kill(bus, signal.SIGKILL)
        _out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    with can.LogReader(str(log)) as reader:  # whole lines only: a torn line would raise
        frames = list(reader)
    print(
        f"\nbus server killed: exit {proc.returncode}, {err.strip()!r}; {len(frames)} frames "
        f"logged, the last {killed - frames[-1].timestamp:.3f} s before the kill"
    )
    assert proc.returncode == 1
    assert err.startswith("espsim: error: the bus process was killed by signal 9")
    assert "Traceback" not in err
    assert len(frames) > 100
    assert killed - frames[-1].timestamp < 0.1  # flushed every 20 ms: little is lost
    with contextlib.suppress(AssertionError):
        wait_until(lambda: not any(_alive(k) for k in kids), 5.0, "children gone")
    assert [k for k in kids if _alive(k)] == [], "orphans left behind"


def _wait_until_the_ecu_sends(ecu: int) -> None:
    wait_until_the_ecu_sends(ecu, STARTUP_S)


def _three_started(pid: int) -> list[int] | None:
    """The children of ``pid`` once they are three and one of them is the ECU (a forked
    child shows its parent's command line until it has exec'd)."""
    kids = list(child_processes(pid))
    return kids if len(kids) >= 3 and any(" ecu " in command_line(k) for k in kids) else None


def _alive(pid: int) -> bool:
    state = process_state(pid)
    return state is not None and state != "Z"


def test_a_babbling_node_on_the_modelled_bus_starves_lower_ids(tmp_path: Path) -> None:
    """A node floods 0x000 at 4500 frames/s for 1 s on the bus modelled at 500 kbit/s, its
    transmit queue full from the start (200 frames at once: a real controller's buffers)."""
    log = tmp_path / "bus.log"
    config = NetworkConfig(scenario="step-steer", bitrate=500_000, log=log)
    with ProcessNetwork(tmp_path, config) as net:
        time.sleep(1.5)  # every node sending
        babbler = net.start_babbler(0x000, 4500.0, 1.0, burst=200)
        assert babbler.proc.wait(30) == 0
        time.sleep(1.5)
        alive = {n: c.proc.poll() is None for n, c in net.children.items() if n != "babbler"}
        codes = {n: net.children[n].stop() for n in ("ecu", "plant")}
        frames = net.snapshot()

        def drained() -> dict[str, object] | None:  # every queue empty, the logger served
            stats = net.bus_stats()
            if stats is None:
                return None
            channel = stats["channels"]["vcan0"]
            listeners = [c for c in stats["clients"] if c["frames_in"] == 0]  # logger, ours
            done = channel["bus_frames"] == channel["frames_in"] == len(net.snapshot())
            served = all(c["frames_out"] == channel["bus_frames"] for c in listeners)
            return stats if done and served else None

        stats = wait_until(drained, 10.0, "the modelled bus drained")
        net.children["logger"].proc.send_signal(signal.SIGINT)
        net.children["logger"].proc.wait(10)
        with can.LogReader(str(log)) as reader:
            logged = sum(1 for _ in reader)
        summary = net.ecu_summary(1)
    flood = [f.t for f in frames if f.arbitration_id == 0x000]  # as the bus carried them
    capacity = 1.0 / frame_time(0x000, bytes(8), False, 500_000)
    full = ft.saturated(frames, 0x000, capacity)  # 50 ms bins the babbler held >= 90 %
    before = ft.rates(frames, flood[0] - 1.0, flood[0])
    during = ft.rates(frames, flood[0], flood[-1])
    starved = ft.rates_in(frames, full) if full else {}
    after = ft.rates(frames, flood[-1] + 0.5, flood[-1] + 1.0)
    channel = stats["channels"]["vcan0"]  # type: ignore[index]
    dtcs = {d["code"]: d for d in summary["dtcs"]}
    monitor = ft.decoded(CODEC, frames, "ESP_Monitor")  # every 100 ms: the overrun count
    count_before = [(t, v["ESPMon_OverrunCount"]) for t, v in monitor if t < flood[0]][-1]
    count_after = next((t, v["ESPMon_OverrunCount"]) for t, v in monitor if t > flood[-1] + 0.5)
    in_flood = count_after[1] - count_before[1]
    cycles_in_flood = (count_after[0] - count_before[0]) / 0.010
    overruns = [(round(t - flood[0], 2), int(v["ESPMon_OverrunCount"])) for t, v in monitor]
    print(
        f"\nbabble: frames/s before {_hex(before)}; during {flood[-1] - flood[0]:.2f} s "
        f"{_hex(during)}; in the {len(full)} bins of 50 ms the babbler held (capacity "
        f"{capacity:.0f}) {_hex(starved)}; after {_hex(after)}; carried "
        f"{channel['bus_frames']}, sent {channel['frames_in']}, logged {logged}, listened "
        f"{len(frames)}; ECU overruns {in_flood:.0f} in the {cycles_in_flood:.0f} cycles of the "
        f"flood and 0.5 s after, {summary['deadline_overruns']} in all {summary['cycles']}, "
        f"cycle max {summary['cycle_ms']['max']:.2f} ms; DTCs {sorted(dtcs)}"
    )
    # the bus server carries the flood at the full rate where the machine lets it (it shares
    # two cores with the nodes): at least a quarter of the flood's span
    assert len(full) * 0.05 >= 0.25 * (flood[-1] - flood[0])
    others = sum(before.values())
    assert others >= 8.0 * len(before)  # every node sending before
    assert sum(r for i, r in starved.items() if i != 0x000) <= 0.05 * others  # starved
    for ident, rate in before.items():
        assert after.get(ident, 0.0) >= 0.8 * rate, hex(ident)  # and back afterwards
    assert set(dtcs) >= LOST_COMMUNICATION
    assert not any(d["test_failed"] for d in dtcs.values())
    # the task keeps its deadline through the flood (and the backlog after it): a loaded
    # 2-core machine starves a process now and then, so at most 5 % of those cycles overrun
    assert in_flood <= 0.05 * cycles_in_flood, overruns
    assert summary["fault"] is None
    assert alive == dict.fromkeys(alive, True) and codes == {"ecu": 0, "plant": 0}
    assert stats["dropped_clients"] == [] and stats["server_errors"] == 0  # type: ignore[index]
    assert logged == channel["bus_frames"] == len(frames)


def _hex(rates: dict[int, float]) -> str:
    return "{" + ", ".join(f"{k:#05x}: {v:.0f}" for k, v in rates.items()) + "}"


def test_a_node_joining_a_busy_bus_reads_its_handshake_reply_alone() -> None:
    """A restarted node connects while the others send. python-can's socketcand client reads
    the ``< ok >`` to ``rawmode`` with one ``recv()``: a frame in the same read failed its
    connection ("Expected '< ok >' got: '< ok >< frame ...'", measured 2 in 30 with a frame
    every 0.2 ms before the server held frames for 20 ms after the reply)."""
    import threading

    from espsim.hil.bus.server import BusServer

    with BusServer(port=0) as server:
        bus = {"interface": "socketcand", "channel": "vcan0"}
        bus |= {"host": server.host, "port": server.port}
        stop = threading.Event()

        def flood() -> None:
            frame = can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False)
            with can.Bus(**bus) as sender:
                while not stop.is_set():
                    sender.send(frame)
                    time.sleep(0.0002)

        sender = threading.Thread(target=flood, daemon=True)
        sender.start()
        failures = []
        try:
            time.sleep(0.2)
            for _ in range(50):
                try:
                    with can.Bus(**bus) as joining:
                        assert joining.recv(1.0) is not None  # and the frames do come
                except (can.CanError, OSError) as exc:  # python-can's handshake error
                    failures.append(str(exc))
        finally:
            stop.set()
            sender.join(5.0)
        assert failures == []
