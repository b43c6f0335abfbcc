"""Fuzzing the ECU node's receive path: frame intake (codec receiver) and the ESP cycle.

Every batch goes over an in-process python-can bus into :meth:`EcuNode.poll` (two frames
per 1 ms poll, so a 10 ms cycle runs every 20 frames) with the task time-triggered or synced
to the IMU frame. Properties: nothing raises and the ESP never falls into Fault; every
request it sends is in the DBC range (0..250 bar), at most the calibration's maximum pressure
or the driver's master-cylinder pressure (which passes through), and ≥ 0; the state
is one of ``ESP_State``'s values and moves only as the state machine allows; the receiver
accounts for every frame offered but the diagnostic requests (0x713, 0x7DF), which go to the
UDS link: random ISO-TP frames never break the ECU either.
"""

from __future__ import annotations

import math
import random
import time

import pytest
from fuzz_frames import BATCH, FRAMES_PER_PATH, FUZZ_SETTINGS, FrameSource, Tally, offered
from fuzz_frames import seeds as seed_values
from fuzz_frames import weights as kind_weights
from hypothesis import given

from espsim.dbc import Codec, MessageStatus
from espsim.ecu.calibration import load_calibration
from espsim.ecu.esp import EspState
from espsim.ecu.node import EcuNode
from espsim.hil.loop.lockstep import virtual_buses

pytestmark = pytest.mark.fuzz

CODEC = Codec()
CAL = load_calibration("article")
NAMES = [spec.name for spec in CODEC.network.messages]
"""Every message of the network (the ESP's own too: a spoofer may send them)."""
_VALUES = {int(s) for s in EspState}
ALLOWED = {
    EspState.INIT: {EspState.INIT, EspState.READY, EspState.DEGRADED},
    EspState.READY: {EspState.READY, EspState.INTERVENING, EspState.DEGRADED},
    EspState.INTERVENING: {EspState.READY, EspState.INTERVENING, EspState.DEGRADED},
    EspState.DEGRADED: {EspState.DEGRADED, EspState.READY, EspState.INTERVENING},
}
"""The state machine of an enabled ESP (``EspFunction._update_state``): never back to Init;
Fault only on a bug (asserted not to happen); Off only when disabled."""
REJECTS = {
    MessageStatus.WRONG_CRC,
    MessageStatus.WRONG_DLC,
    MessageStatus.REPEATED,
    MessageStatus.WRONG_SEQUENCE,
    MessageStatus.OUT_OF_RANGE,
}
REQUEST_MAX = CODEC.network.message("ESP_BrakeRequest").signal("BrkReq_PressureFL").maximum


def _one_batch(seed: int, weights: list[int], tally: Tally) -> None:
    rng = random.Random(seed)
    source = FrameSource(CODEC, NAMES, rng, weights)
    frames = source.batch(BATCH, tally)
    sync_on = "IMU_YawRateAccel" if seed % 2 else None
    limit = min(CAL.allocation.max_pressure_bar, REQUEST_MAX)
    with virtual_buses(2, kind="inproc") as (ecu_bus, attacker):
        ecu = EcuNode(ecu_bus, CODEC, CAL, sync_on=sync_on)
        heard = CODEC.receiver()
        state = EspState.INIT
        cycles = 0
        driver = 0.0  # the highest master-cylinder pressure the ECU accepted, bar
        for i in range(0, len(frames), 2):
            for msg in frames[i : i + 2]:
                attacker.send(msg)
            now = 0.001 * (i // 2)
            ecu.poll(now)
            assert ecu.fault is None
            if ecu.cycles != cycles:
                cycles = ecu.cycles
                out = ecu.last_output
                assert out is not None
                assert int(out.state) in _VALUES
                assert out.state in ALLOWED[state], f"{state.name} -> {out.state.name}"
                state = out.state
                tally.see(state.name)
                hcu = ecu.rx["HCU_BrakePressure"]
                if hcu.usable:  # the driver's pressure passes through: max(master, ESC)
                    driver = max(driver, hcu.values["HCU_MasterCylinderPressure"])
                bound = min(max(limit, driver), REQUEST_MAX)
                assert all(0.0 <= p <= bound for p in out.targets_bar), (out, bound)
                assert 0.0 <= out.torque_reduction_pct <= 100.0
                assert all(math.isfinite(x) for x in (out.yaw_moment_nm, out.side_slip_rad))
            while (sent := attacker.recv(0.0)) is not None:  # what the ECU put on the bus
                verdict = heard.receive(sent, now)
                assert verdict not in REJECTS, verdict
        summary = ecu.rx.summary()
        # every frame but the diagnostic requests, which the UDS link takes (fuzzed with them)
        diag = [f for f in frames if f.arbitration_id in ecu.uds.ids and not f.is_extended_id]
        assert offered(summary) == len(frames) - len(diag)
        for counts in summary["messages"].values():  # type: ignore[attr-defined]
            for verdict, n in counts.items():
                if type(n) is int and verdict != "lost_frames":
                    tally.see(verdict, n)
    tally.examples += 1


TALLY = Tally()


@FUZZ_SETTINGS
@given(seed=seed_values, weights=kind_weights)
def _fuzz_ecu(seed: int, weights: list[int]) -> None:
    _one_batch(seed, weights, TALLY)


def test_random_frames_never_break_the_ecu_and_its_requests_stay_in_limits() -> None:
    start = time.perf_counter()
    _fuzz_ecu()
    wall = time.perf_counter() - start
    print(f"\nfuzz ecu: {TALLY.frames} frames, {TALLY.examples} batches, {wall:.1f} s {TALLY}")
    assert TALLY.frames >= FRAMES_PER_PATH
    assert all(n > 0 for n in TALLY.by_kind.values())
    # deep enough: frames accepted and every reject reached, the ESP ready and intervening
    for what in ("ok", "wrong crc", "wrong dlc", "out of range", "wrong sequence", "READY"):
        assert TALLY.seen.get(what, 0) > 0, what
