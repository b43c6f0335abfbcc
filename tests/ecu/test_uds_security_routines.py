"""UDS SecurityAccess (0x27) and RoutineControl 0x0200, the brake actuator test (0x31)."""

from __future__ import annotations

import pytest
from uds_fake import FakeEcu, ask, nrc, positive, server, unlock
from udsoncan import services

from espsim.ecu.uds.security import emulator_key


def _seed(srv: object, now: float = 0.0) -> bytes:
    out = srv.handle(b"\x27\x01", now)  # type: ignore[attr-defined]
    response = positive(out)
    data = services.SecurityAccess.interpret_response(
        response, services.SecurityAccess.Mode.RequestSeed
    ).service_data
    assert data.security_level_echo == 1
    seed: bytes = data.seed
    return seed


def test_the_emulator_key_algorithm() -> None:
    assert emulator_key(0x00000000) == 0x1E4B70AD  # rotl7(0x5A3C96E1)
    assert emulator_key(0x12345678) == ((0x4808C099 << 7) | (0x4808C099 >> 25)) & 0xFFFFFFFF
    assert emulator_key(0x5A3C96E1) == 0


def test_seed_key_unlocks_and_an_unlocked_level_returns_the_zero_seed() -> None:
    srv, _ = server()
    assert nrc(srv, "2701") == 0x7F  # default session
    ask(srv, "1003")
    seed = _seed(srv)
    assert len(seed) == 4 and seed != bytes(4)
    key = emulator_key(int.from_bytes(seed, "big")).to_bytes(4, "big")
    response = positive(srv.handle(b"\x27\x02" + key, 0.0))
    services.SecurityAccess.interpret_response(response, services.SecurityAccess.Mode.SendKey)
    assert srv.security.unlocked
    assert _seed(srv) == bytes(4)
    ask(srv, "1003")  # a session change locks again
    assert not srv.security.unlocked


def test_seeds_are_reproducible_with_the_configured_rng_seed() -> None:
    a, _ = server(security_seed=7)
    b, _ = server(security_seed=7)
    ask(a, "1003")
    ask(b, "1003")
    assert _seed(a) == _seed(b)


def test_wrong_keys_then_the_delay() -> None:
    srv, _ = server()
    ask(srv, "1003")
    assert nrc(srv, "270200000000") == 0x24  # no seed requested
    for expected in (0x35, 0x35, 0x36):
        seed = _seed(srv, 1.0)
        wrong = (emulator_key(int.from_bytes(seed, "big")) ^ 1).to_bytes(4, "big")
        assert nrc(srv, "2702" + wrong.hex(), 1.0) == expected
    assert nrc(srv, "2701", 1.0) == 0x37
    ask(srv, "3e80", 6.0)  # keep the session
    assert nrc(srv, "2701", 10.9) == 0x37
    seed = _seed(srv, 11.0)  # 10 s after the third wrong key
    key = emulator_key(int.from_bytes(seed, "big")).to_bytes(4, "big")
    assert ask(srv, "2702" + key.hex(), 11.0) == "6702"


def test_a_seed_is_used_once_and_bad_requests() -> None:
    srv, _ = server()
    ask(srv, "1003")
    seed = _seed(srv)
    wrong = bytes(4) if emulator_key(int.from_bytes(seed, "big")) else b"\x00\x00\x00\x01"
    assert nrc(srv, "2702" + wrong.hex()) == 0x35
    key = emulator_key(int.from_bytes(seed, "big")).to_bytes(4, "big")
    assert nrc(srv, "2702" + key.hex()) == 0x24  # the seed was used by the wrong key
    assert nrc(srv, "270300") == 0x12
    assert nrc(srv, "270100") == 0x13
    assert nrc(srv, "27020102") == 0x13


def _start(wheel: int = 1, bar: float = 40.0, seconds: float = 2.0) -> str:
    return f"310102 00{wheel:02x}{round(bar * 10):04x}{round(seconds * 100):04x}".replace(" ", "")


def test_actuator_test_runs_for_its_time_and_reports_results() -> None:
    srv, ecu = server()
    unlock(srv, 10.0)
    response = positive(srv.handle(bytes.fromhex(_start()), 10.0))
    data = services.RoutineControl.interpret_response(response).service_data
    assert (data.control_type_echo, data.routine_id_echo) == (1, 0x0200)
    assert data.routine_status_record == b"\x01"  # running
    assert ecu.test == (1, 40.0, 12.0)
    assert nrc(srv, _start(), 10.5) == 0x24  # already running
    assert ask(srv, "31030200", 11.0) == "7103020001 01 0190 0064".replace(" ", "")
    srv.poll(11.999)
    assert ecu.test is not None
    srv.poll(12.0)
    assert ecu.test is None
    assert ask(srv, "31030200", 12.1) == "71030200020101900000"  # completed
    assert nrc(srv, "31020200", 12.2) == 0x24  # nothing to stop


def test_stop_releases_at_once_and_leaving_the_session_stops_it() -> None:
    srv, ecu = server()
    unlock(srv)
    ask(srv, _start(3, 100.0, 60.0))
    assert ecu.test is not None
    assert ask(srv, "31020200", 0.5) == "7102020003"
    assert ecu.test is None
    ask(srv, _start(0, 10.0, 5.0), 1.0)
    ask(srv, "1001", 2.0)
    assert ecu.test is None
    assert ask(srv, "31030200", 2.1)[:10] == "7103020003"  # type: ignore[index]  # stopped


def test_the_ecu_ending_the_test_early_is_an_abort() -> None:
    srv, ecu = server()
    unlock(srv)
    ask(srv, _start(), 0.0)
    ecu.test = None  # the car moved: the ESP dropped it
    srv.poll(0.5)
    assert ask(srv, "31030200", 0.6)[:10] == "7103020004"  # type: ignore[index]


@pytest.mark.parametrize(
    ("setup", "request_hex", "code"),
    [
        ("default", _start(), 0x7E),
        ("default", "31020200", 0x7E),
        ("extended", _start(), 0x33),
        ("unlocked", _start(4), 0x31),  # wheel 4
        ("unlocked", _start(0, 100.1), 0x31),
        ("unlocked", _start(0, 0.0), 0x31),
        ("unlocked", _start(0, 10.0, 0.0), 0x31),
        ("unlocked", _start(0, 10.0, 60.01), 0x31),
        ("unlocked", "3101020000", 0x13),
        ("unlocked", "3101030001020304", 0x31),  # unknown routine
        ("unlocked", "31040200", 0x12),
        ("unlocked", "310102", 0x13),
        ("unlocked", "31030200", 0x24),  # no results before a start
        ("moving", _start(), 0x22),
        ("refusing", _start(), 0x22),
    ],
)
def test_actuator_test_conditions(setup: str, request_hex: str, code: int) -> None:
    ecu = FakeEcu()
    ecu.stands = setup != "moving"
    ecu.refuse = setup == "refusing"
    srv, _ = server(ecu)
    if setup == "extended":
        ask(srv, "1003")
    elif setup != "default":
        unlock(srv)
    assert nrc(srv, request_hex) == code
    assert ecu.test is None
