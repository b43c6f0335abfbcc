"""SecOC-style authentication (dbc/secoc.py): key files, the authenticator's layout in the DBC,
the verdicts (wrong MAC, replay, missing authenticator) and freshness across restarts."""

from __future__ import annotations

import os
from pathlib import Path

import cantools
import pytest
from cryptography.hazmat.primitives.ciphers import algorithms
from cryptography.hazmat.primitives.cmac import CMAC

from espsim.dbc import DBC_PATH, Codec, MessageStatus
from espsim.dbc.secoc import (
    FRESHNESS_MODULO,
    AuthKeyError,
    SecOcReceiver,
    SecOcSender,
    load_key,
    state_path,
)

REQUEST = {
    "BrkReq_ControlFL": 1,
    "BrkReq_ControlFR": 0,
    "BrkReq_ControlRL": 0,
    "BrkReq_ControlRR": 0,
    "BrkReq_PressureFL": 80.0,
    "BrkReq_PressureFR": 0.0,
    "BrkReq_PressureRL": 0.0,
    "BrkReq_PressureRR": 0.0,
}


def write_key(folder: Path, seed: int = 1, hex_text: bool = False) -> Path:
    key = bytes((seed * 17 + i) % 256 for i in range(16))
    path = folder / f"key{seed}.{'hex' if hex_text else 'bin'}"
    path.write_bytes(key.hex().encode() + b"\n" if hex_text else key)
    return path


@pytest.fixture
def key(tmp_path: Path) -> Path:
    return write_key(tmp_path)


class Pair:
    """A sender and a receiver of the secured brake request, both with their own state."""

    def __init__(self, codec: Codec, tx_key: Path, rx_key: Path) -> None:
        self.codec = codec
        self.tx = codec.transmitter()
        self.rx = codec.receiver()
        self.sender = SecOcSender(codec.network, tx_key)
        self.receiver = SecOcReceiver(codec.network, rx_key)
        self.pdu_id = codec.network.message("ESP_BrakeRequest").frame_id

    def frames(self) -> tuple[bytes, tuple[int, bytes]]:
        """A genuine request and its authenticator (ID, payload)."""
        pdu = bytes(self.tx.encode("ESP_BrakeRequest", REQUEST).data)
        auth = self.sender.authenticate(self.pdu_id, pdu)
        assert auth is not None
        return pdu, (auth[0], bytes(auth[1]))

    def deliver(self, pdu: bytes, auth: tuple[int, bytes] | None) -> int:
        """What the receiver makes usable from the request and (if given) its authenticator."""
        got = self.receiver.accept(self.pdu_id, pdu)
        assert got == -1  # a secured PDU is never usable on its own
        return got if auth is None else self.receiver.accept(*auth)


def test_key_file_raw_or_hex(tmp_path: Path) -> None:
    raw, text = write_key(tmp_path, 3), write_key(tmp_path, 3, hex_text=True)
    assert load_key(raw) == load_key(text) == raw.read_bytes()
    assert len(load_key(raw)) == 16


@pytest.mark.parametrize(
    ("content", "why"),
    [(None, "cannot read"), (b"", "0 bytes"), (b"x" * 15, "15 bytes"), (b"zz" * 16, "32 bytes")],
)
def test_bad_key_files_name_the_file(tmp_path: Path, content: bytes | None, why: str) -> None:
    path = tmp_path / "the.key"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(AuthKeyError, match=why) as info:
        load_key(path)
    assert str(path) in str(info.value)


def test_unreadable_key_file(tmp_path: Path) -> None:
    with pytest.raises(AuthKeyError, match="cannot read"):
        load_key(tmp_path)  # a directory
    if os.geteuid() != 0:  # root reads anything
        path = write_key(tmp_path)
        path.chmod(0)
        with pytest.raises(AuthKeyError, match="cannot read"):
            load_key(path)


def test_authenticator_layout_as_the_dbc_declares(codec: Codec, key: Path) -> None:
    """The authenticator decodes with cantools: E2E CRC valid, the freshness value's low 20
    bits, and the MAC = first 4 bytes of AES-CMAC(data ID ‖ PDU ‖ 64-bit freshness)."""
    pair = Pair(codec, key, key)
    db = cantools.database.load_file(str(DBC_PATH))
    for expected_fv in (1, 2, 3):
        pdu, (auth_id, payload) = pair.frames()
        assert auth_id == 0x091
        first = MessageStatus.INITIAL if expected_fv == 1 else MessageStatus.OK
        assert pair.rx.receive(_msg(auth_id, payload), 0.0) is first  # E2E holds
        decoded = db.decode_message(auth_id, payload)
        assert decoded["BrkReqAuth_Freshness"] == expected_fv
        cmac = CMAC(algorithms.AES(load_key(key)))
        cmac.update((4240).to_bytes(2, "big") + pdu + expected_fv.to_bytes(8, "big"))
        assert payload[4:] == cmac.finalize()[:4]
        assert decoded["BrkReqAuth_MAC"] == int.from_bytes(payload[4:], "little")


def test_genuine_accepted_wrong_key_forged_and_replayed_rejected(
    codec: Codec, tmp_path: Path
) -> None:
    key = write_key(tmp_path, 1)
    pair = Pair(codec, key, key)
    recorded = [pair.frames() for _ in range(5)]
    for pdu, auth in recorded:
        assert pair.deliver(pdu, auth) == pair.pdu_id
    for pdu, auth in recorded:  # replayed later: each one, oldest first
        assert pair.deliver(pdu, auth) == -1
    stranger = Pair(codec, write_key(tmp_path, 2), key)  # a node with another key
    pdu, auth = stranger.frames()
    assert pair.deliver(pdu, auth) == -1
    pdu, (auth_id, payload) = pair.frames()
    forged = bytearray(pdu)
    forged[2] ^= 0x40  # the pressure changed after the MAC was made
    assert pair.deliver(bytes(forged), (auth_id, payload)) == -1
    pair.deliver(pdu, None)  # no authenticator: never usable
    assert pair.deliver(*pair.frames()) == pair.pdu_id  # the genuine sender goes on
    counts = pair.receiver.summary()["ESP_BrakeRequest"]
    assert counts["ok"] == 6
    assert counts["replayed"] == 5
    assert counts["wrong mac"] == 2
    assert counts["missing auth"] == 1
    assert counts["rejected"] == 8


def test_authenticator_without_request_is_an_orphan(codec: Codec, key: Path) -> None:
    pair = Pair(codec, key, key)
    _, auth = pair.frames()
    assert pair.receiver.accept(*auth) == -1
    assert pair.receiver.summary()["ESP_BrakeRequest"]["orphan auth"] == 1


def test_truncated_freshness_wraps(codec: Codec, key: Path) -> None:
    """Across a wrap of the 20 transmitted bits the receiver rebuilds the complete value."""
    start = 3 * FRESHNESS_MODULO - 3
    state_path(key, "ESP_BrakeRequest", "tx").write_bytes(start.to_bytes(8, "big"))
    state_path(key, "ESP_BrakeRequest", "rx").write_bytes((start - 1).to_bytes(8, "big"))
    pair = Pair(codec, key, key)
    for _ in range(8):
        assert pair.deliver(*pair.frames()) == pair.pdu_id
    assert pair.receiver.latest("ESP_BrakeRequest") == start + 8


def test_sender_restart_goes_on_without_reusing_freshness(codec: Codec, key: Path) -> None:
    pair = Pair(codec, key, key)
    for _ in range(3):
        assert pair.deliver(*pair.frames()) == pair.pdu_id
    pair.sender.close()
    restarted = SecOcSender(codec.network, key)  # the ECU restarts
    pair.sender = restarted
    pdu, auth = pair.frames()
    assert int.from_bytes(auth[1][1:4], "little") >> 4 == 4  # freshness 4, not 1 again
    assert pair.deliver(pdu, auth) == pair.pdu_id


def test_receiver_restart_still_rejects_replays(codec: Codec, key: Path) -> None:
    pair = Pair(codec, key, key)
    recorded = [pair.frames() for _ in range(3)]
    for pdu, auth in recorded:
        assert pair.deliver(pdu, auth) == pair.pdu_id
    pair.receiver.close()
    pair.receiver = SecOcReceiver(codec.network, key)  # the HCU restarts
    for pdu, auth in recorded:
        assert pair.deliver(pdu, auth) == -1
    assert pair.receiver.summary()["ESP_BrakeRequest"]["replayed"] == 3
    assert pair.deliver(*pair.frames()) == pair.pdu_id  # the genuine ESP is obeyed at once


def test_unwritable_state_is_a_clear_error(codec: Codec, tmp_path: Path) -> None:
    key = write_key(tmp_path)
    state_path(key, "ESP_BrakeRequest", "rx").mkdir()
    with pytest.raises(AuthKeyError, match=r"freshness state file .*ESP_BrakeRequest\.fv-rx"):
        SecOcReceiver(codec.network, key)
    state_path(key, "ESP_EngineRequest", "tx").write_bytes(b"abc")
    with pytest.raises(AuthKeyError, match="3 bytes, not 8"):
        SecOcSender(codec.network, key)


def test_plain_messages_pass_through(codec: Codec, key: Path) -> None:
    receiver = SecOcReceiver(codec.network, key)
    hcu = codec.network.message("HCU_BrakePressure").frame_id
    assert receiver.accept(hcu, bytes(8)) == hcu
    assert set(receiver.secured) == {"ESP_BrakeRequest", "ESP_EngineRequest"}


def _msg(arbitration_id: int, data: bytes):  # type: ignore[no-untyped-def]
    import can

    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False)
