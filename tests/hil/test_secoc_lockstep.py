"""Authenticated brake requests in the closed loop (issue 17 §5): a spoofing node on the same
lockstep bus with correct CRCs and counters is obeyed without authentication and refused with
it; recorded genuine frames replayed later are refused; a nominal run passes either way."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from espsim.dbc import Codec, MessageStatus
from espsim.hil.cli import main
from espsim.hil.loop.rig import LockstepRig, resolve
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.plant.driver import Constant, DriverInput

DRIVER_BAR = 20.0
SPOOF_BAR = 80.0
SPOOF = {
    "BrkReq_ControlFL": 1,
    "BrkReq_ControlFR": 0,
    "BrkReq_ControlRL": 0,
    "BrkReq_ControlRR": 0,
    "BrkReq_PressureFL": SPOOF_BAR,
    "BrkReq_PressureFR": 0.0,
    "BrkReq_PressureRL": 0.0,
    "BrkReq_PressureRR": 0.0,
}


def key_file(folder: Path) -> Path:
    path = folder / "brake.key"
    path.write_bytes(bytes(range(100, 116)))
    return path


def rig(auth_key: Path | None) -> LockstepRig:
    """Straight ahead at 20 m/s, the driver braking with 20 bar; a test bus on the channel."""
    driver = DriverInput("brake", 20.0, 4.0, brake_bar=Constant(DRIVER_BAR, start_s=0.1))
    setup = resolve("straight-braking", "sedan", driver=driver, auth_key=auth_key)
    return LockstepRig(setup, bus="virtual", record=False, test_bus=True)


def spoof(rig: LockstepRig, seconds: float, codec: Codec) -> float:
    """Step ``seconds``; after every genuine brake request the attacker sends its own with the
    next counter and a correct CRC (so the ESP's next one looks repeated). Returns the largest
    FL pressure above the master cylinder, bar."""
    bus = rig.can_bus
    assert bus is not None
    tx = codec.transmitter()
    rx = codec.receiver()
    request_id = codec.network.message("ESP_BrakeRequest").frame_id
    worst = 0.0
    end = rig.now + seconds
    while rig.now < end - 1e-9:
        rig.run(0.001)
        while (msg := bus.recv(0.0)) is not None:
            if msg.arbitration_id == request_id and rx.receive(msg, rig.now) is MessageStatus.OK:
                counter = (int(rx["ESP_BrakeRequest"].counter or 0) + 1) % 16
                bus.send(tx.encode_raw("ESP_BrakeRequest", SPOOF, counter=counter))
        if rig.now > 1.0:
            worst = max(worst, rig.sim.pressures[0] - rig.sim.master_cylinder_bar())
    return worst


def test_spoofed_request_obeyed_without_auth_refused_with_it(tmp_path: Path, codec: Codec) -> None:
    with rig(None) as plain:
        obeyed = spoof(plain, 2.0, codec)
        assert plain.sim.pressures[0] > SPOOF_BAR - 5.0  # the attack works without a key
    assert obeyed > 50.0
    with rig(key_file(tmp_path)) as secured:
        refused = spoof(secured, 2.0, codec)
        fl, master = secured.sim.pressures[0], secured.sim.master_cylinder_bar()
        auth = secured.plant.summary()["authentication"]
    assert refused < 1.0  # the wheel stays at the driver's pressure
    assert abs(fl - master) < 1.0 and abs(master - DRIVER_BAR) < 1.0
    counts = auth["ESP_BrakeRequest"]  # type: ignore[index]
    assert counts["rejected"] > 100  # about 200 frames in 2 s: each one refused
    assert counts["wrong mac"] + counts["missing auth"] + counts["orphan auth"] > 100


def test_recorded_genuine_frames_replayed_later_are_refused(tmp_path: Path, codec: Codec) -> None:
    """Genuine request + authenticator pairs recorded in the first second are replayed in the
    next, each right after the ESP's own pair and chosen so that both E2E counters are the next
    expected ones: the E2E check passes them, the freshness check refuses every one, and the
    HCU falls back to the driver's pressure (the ESP's next genuine pair looks repeated)."""
    with rig(key_file(tmp_path)) as r:
        bus = r.can_bus
        assert bus is not None
        recorded: dict[int, tuple[can.Message, can.Message]] = {}  # by the request's counter
        request: can.Message | None = None
        while r.now < 1.0:
            r.run(0.001)
            while (msg := bus.recv(0.0)) is not None:
                if msg.arbitration_id == 0x090:
                    request = msg
                elif msg.arbitration_id == 0x091 and request is not None:
                    recorded.setdefault(request.data[1] & 0x0F, (request, msg))
        assert len(recorded) == 16
        before = r.plant.summary()["authentication"]["ESP_BrakeRequest"]  # type: ignore[index]
        worst = 0.0
        while r.now < 2.0:
            r.run(0.001)
            while (msg := bus.recv(0.0)) is not None:
                if msg.arbitration_id == 0x090:
                    request = msg
                elif msg.arbitration_id == 0x091 and request is not None:
                    old_request, old_auth = recorded[((request.data[1] & 0x0F) + 1) % 16]
                    bus.send(old_request)
                    bus.send(old_auth)
            worst = max(worst, abs(r.sim.pressures[0] - r.sim.master_cylinder_bar()))
        after = r.plant.summary()["authentication"]["ESP_BrakeRequest"]  # type: ignore[index]
        assert r.sim.watchdog.failsafe  # no request obeyed: every wheel at the driver's pressure
    assert after["replayed"] - before["replayed"] >= 95  # one a cycle
    assert after["ok"] - before["ok"] <= 2  # the ESP's pairs in flight as the replay starts
    assert worst < 1.0


def test_nominal_run_with_auth_passes_as_without(tmp_path: Path) -> None:
    reports = {}
    for auth in (None, key_file(tmp_path)):
        setup = resolve("sine-with-dwell", "sedan", auth_key=auth)
        cfg = RunConfig(**{f: getattr(setup, f) for f in setup.__dataclass_fields__})
        reports[auth is not None] = metrics(cfg, run_lockstep(cfg))
    off, on = reports[False], reports[True]
    assert off["verdict"] == on["verdict"] == "pass"
    assert "authentication" not in off
    auth = on["authentication"]
    for name in ("ESP_BrakeRequest", "ESP_EngineRequest"):
        assert auth[name]["rejected"] == 0
        sent = on["frames"][name]["sent"]
        # the first pair is E2E INITIAL (not used), the last one still on the bus at the end
        assert sent - 2 <= auth[name]["ok"] <= sent - 1
    assert on["frames"]["ESP_BrakeRequestAuth"]["sent"] == on["frames"]["ESP_BrakeRequest"]["sent"]
    for key in off["metrics"]:
        assert on["metrics"][key] == pytest.approx(off["metrics"][key], abs=1e-9), key


@pytest.mark.parametrize("command", ["plant", "ecu", "run"])
def test_missing_key_file_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    missing = tmp_path / "nope.key"
    extra = ["--lockstep", "--out", str(tmp_path)] if command == "run" else []
    code = main([command, "--auth-key", str(missing), *extra, "-i", "virtual", "-c", "x"])
    err = capsys.readouterr().err
    assert code != 0
    assert f"auth key file {missing}: cannot read it" in err
    assert "Traceback" not in err


def test_sil_config_key_file(tmp_path: Path) -> None:
    """``SilConfig(auth_key=...)``: the SIL's ECU authenticates, its HCU verifies; a spoof
    sent on the SIL's test bus is refused."""
    from espsim.hil.testing.sil import Sil, SilConfig

    with Sil(SilConfig(scenario="step-steer", auth_key=key_file(tmp_path))) as sil:
        sil.run(0.5)
        bus = sil.can_bus
        assert bus is not None
        tx = sil.codec.transmitter()
        state = sil.plant.rx["ESP_BrakeRequest"]
        last = state.counter
        for _ in range(200):  # right after each genuine request, with the next E2E counter
            sil.run(0.001)
            if state.counter != last:
                last = (int(state.counter or 0) + 1) % 16
                bus.send(tx.encode_raw("ESP_BrakeRequest", SPOOF, counter=last))
        sil.run(0.5)
        counts = sil.plant.summary()["authentication"]["ESP_BrakeRequest"]
        assert sil.sim.pressures[0] < 1.0  # step steer: no driver braking, no spoofed 80 bar
    assert counts["ok"] >= 95
    assert counts["rejected"] >= 8  # each spoof makes the next genuine one look repeated
