"""The figures of a process fault, from frames made here with known times."""

from __future__ import annotations

import pytest

from espsim.dbc import Codec
from espsim.hil.testing import fault_timing as ft

CODEC = Codec()


def _request(tx: object, t: float, fl_bar: float) -> ft.Frame:
    values = {f"BrkReq_Control{w}": 0 for w in ft.WHEELS}
    values |= {f"BrkReq_Pressure{w}": 0.0 for w in ft.WHEELS}
    values["BrkReq_ControlFL"], values["BrkReq_PressureFL"] = 1, fl_bar
    msg = tx.encode(ft.REQUEST, values, timestamp=t)  # type: ignore[attr-defined]
    return ft.Frame(t, msg.arbitration_id, bytes(msg.data))


def _hcu(tx: object, t: float, fl_bar: float, failsafe: int) -> ft.Frame:
    values = {f"HCU_Pressure{w}": 0.0 for w in ft.WHEELS}
    values |= {"HCU_Valid": 1, "HCU_FailSafe": failsafe, "HCU_MasterCylinderPressure": 2.0}
    values["HCU_PressureFL"] = fl_bar
    msg = tx.encode(ft.HCU, values, timestamp=t)  # type: ignore[attr-defined]
    return ft.Frame(t, msg.arbitration_id, bytes(msg.data))


def test_release_is_timed_from_the_last_valid_request() -> None:
    tx = CODEC.transmitter()
    frames = [_request(tx, 0.01 * k, 30.0) for k in range(1, 11)]  # the last at 0.10 s
    frames += [_hcu(tx, 0.095, 22.0, 0)]
    frames += [_hcu(tx, 0.105 + 0.01 * k, 22.0 - 4 * k, int(k >= 3)) for k in range(6)]
    bad = _request(tx, 0.102, 30.0)
    frames.append(ft.Frame(bad.t, bad.arbitration_id, bytes([bad.data[0] ^ 0xFF]) + bad.data[1:]))
    frames.sort()
    release = ft.release(CODEC, frames, fault_s=0.103)
    assert release.last_request_s == 0.10  # the corrupted one at 0.102 s does not count
    assert release.controlled_bar == 20.0
    assert release.failsafe_after_s == pytest.approx(0.035)  # the HCU frame at 0.135 s
    assert release.pressure_after_s == pytest.approx(0.055)  # 22 - 20 = 2 bar: 2 - 2 = 0
    with pytest.raises(ValueError, match="no valid brake request"):
        ft.release(CODEC, frames, fault_s=0.0)


def test_rates_and_the_windows_a_babbler_held() -> None:
    frames = [ft.Frame(0.001 * k, 0x000, b"") for k in range(100)]  # 1000/s for 0.1 s
    frames += [ft.Frame(0.05 + 0.01 * k, 0x090, b"") for k in range(5)]  # 100/s from 0.05
    frames += [ft.Frame(0.1 + 0.01 * k, 0x090, b"") for k in range(10)]
    frames.sort()
    assert ft.rates(frames, 0.0, 0.1) == {0x000: 1000.0, 0x090: pytest.approx(50.0)}
    assert ft.saturated(frames, 0x000, capacity_hz=1000.0) == [(0.0, 0.05), (0.05, 0.1)]
    assert ft.saturated(frames, 0x000, capacity_hz=3000.0) == []
    assert ft.rates_in(frames, [(0.0, 0.05)]) == {0x000: pytest.approx(1000.0)}
    with pytest.raises(ValueError, match="an empty window"):
        ft.rates(frames, 1.0, 1.0)
