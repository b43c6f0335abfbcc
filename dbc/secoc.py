"""Authenticated messages in the style of AUTOSAR SecOC on classic CAN: key, MAC, freshness.

A secured message is split (SecOC's secured PDU collection): the authentic PDU goes out as
before (``ESP_BrakeRequest``, E2E-protected), and right after it its cryptographic PDU, an
authenticator message declared in the DBC (``ESP_BrakeRequestAuth``) with the attribute
``SecOC_AuthenticPdu`` naming the message it secures and ``SecOC_DataId`` its data ID. The
authenticator is E2E-protected like every message (CRC byte 0, alive counter in the low
nibble of byte 1) and carries a 20-bit truncated freshness value (bits 12..31, Intel order)
and a 32-bit truncated MAC (bytes 4..7, the CMAC's first four bytes).

- MAC: AES-128-CMAC over data ID (2 bytes, big endian) ‖ authentic PDU (all its bytes, CRC and
  alive counter included) ‖ the complete 64-bit freshness value (8 bytes, big endian).
- Freshness: a counter per secured message, +1 per frame. The sender keeps it in a state file
  next to the key (``KEY.<message>.fv-tx``, 8 bytes, memory-mapped and updated per frame); the
  receiver keeps the last accepted value (``KEY.<message>.fv-rx``). A restarted sender goes on
  from its last value, a restarted receiver still refuses everything up to its last accepted
  value: a replay is refused across restarts of either side. (The files are written through the
  page cache: a killed process loses nothing; a power loss may.)
- Receiver: the complete freshness value is rebuilt from its 20 low bits (AUTOSAR: the
  latest's upper bits, +1 when the low bits did not increase), so the sender may run ahead of
  the receiver by up to 2^20 - 1 frames (2.9 h at 100 frames/s). Only a strictly increasing
  value is accepted; a frame whose MAC holds for an older value is classed REPLAYED.

Cost per frame: about 0.4 µs for the MAC (one prepared CMAC object copied per frame) and
0.15 µs for the state file. :mod:`cryptography` is imported only when a key is loaded.
"""

from __future__ import annotations

import enum
import mmap
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from espsim.dbc.e2e import COUNTER_MODULO, CRC_BYTE
from espsim.dbc.errors import EspsimError, NetworkDefinitionError
from espsim.dbc.spec import Network

KEY_BYTES = 16
"""AES-128: a key is 16 bytes (in its file raw, or as 32 hexadecimal digits)."""
AUTHENTIC_PDU_ATTRIBUTE = "SecOC_AuthenticPdu"
DATA_ID_ATTRIBUTE = "SecOC_DataId"
FRESHNESS_BITS = 20
"""Truncated freshness value in the authenticator: bits 12..31."""
MAC_BYTES = 4
"""Truncated MAC in the authenticator: 32 bits, bytes 4..7."""
AUTH_LENGTH = 8
FRESHNESS_MODULO = 1 << FRESHNESS_BITS
FRESHNESS_MAX = (1 << 64) - 1
"""The complete freshness value is 64 bits."""


class AuthKeyError(EspsimError):
    """A key or freshness state file that cannot be used (the message names the file)."""


class Verification(enum.Enum):
    """The receiver's verdict on a secured message."""

    OK = "ok"
    WRONG_MAC = "wrong mac"
    """The MAC holds for no acceptable freshness value: forged, wrong key, or altered."""
    REPLAYED = "replayed"
    """The MAC holds, but for a freshness value not above the last accepted one."""
    MISSING_AUTH = "missing auth"
    """An authentic PDU that no authenticator followed before the next one."""
    ORPHAN_AUTH = "orphan auth"
    """An authenticator with no authentic PDU to check."""

    __hash__ = object.__hash__


def load_key(path: str | Path) -> bytes:
    """The 16-byte AES key in ``path``: 16 raw bytes, or 32 hex digits (whitespace around
    them allowed). Raises :class:`AuthKeyError` naming the file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise AuthKeyError(
            f"auth key file {path}: cannot read it ({exc.strerror or exc})"
        ) from None
    if len(data) == KEY_BYTES:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise AuthKeyError(
        f"auth key file {path}: {len(data)} bytes is not an AES-128 key "
        f"(give {KEY_BYTES} raw bytes or {2 * KEY_BYTES} hex digits)"
    )


class FreshnessStore:
    """One 64-bit freshness value kept in an 8-byte file (memory-mapped: a store is a memory
    write, and the page cache keeps it when the process is killed)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
        except OSError as exc:
            raise AuthKeyError(
                f"freshness state file {path}: cannot open it ({exc.strerror or exc})"
            ) from None
        try:
            size = os.fstat(fd).st_size
            if size == 0:
                os.write(fd, bytes(8))
            elif size != 8:
                raise AuthKeyError(
                    f"freshness state file {path}: {size} bytes, not 8 (not espsim's? "
                    "delete it on both sides to pair again)"
                )
            self._map = mmap.mmap(fd, 8)
        except OSError as exc:
            raise AuthKeyError(f"freshness state file {path}: {exc.strerror or exc}") from None
        finally:
            os.close(fd)

    def load(self) -> int:
        return int.from_bytes(self._map[0:8], "big")

    def store(self, value: int) -> None:
        self._map[0:8] = value.to_bytes(8, "big")

    def close(self) -> None:
        self._map.close()


class SecuredMessage:
    """One secured message: its authentic PDU, its authenticator and their MAC."""

    def __init__(self, network: Network, auth_name: str, key: bytes) -> None:
        from cryptography.hazmat.primitives.ciphers import algorithms
        from cryptography.hazmat.primitives.cmac import CMAC

        auth = network.message(auth_name)
        attributes = _attributes(auth.cantools_message)
        pdu_name = str(attributes[AUTHENTIC_PDU_ATTRIBUTE])
        try:
            pdu = network.message(pdu_name)
        except EspsimError:
            raise NetworkDefinitionError(
                f"{auth_name}: {AUTHENTIC_PDU_ATTRIBUTE} {pdu_name!r} is not a message"
            ) from None
        data_id = int(str(attributes.get(DATA_ID_ATTRIBUTE, pdu.frame_id)))
        if auth.length != AUTH_LENGTH or auth.e2e is None or not 0 <= data_id <= 0xFFFF:
            raise NetworkDefinitionError(
                f"{auth_name}: an authenticator is {AUTH_LENGTH} bytes, E2E-protected, with a "
                f"16-bit {DATA_ID_ATTRIBUTE} (has {auth.length} bytes, data ID {data_id})"
            )
        self._e2e = auth.e2e
        self._counter = 0
        self.name = pdu.name
        self.auth_name = auth.name
        self.pdu_id = pdu.frame_id
        self.auth_id = auth.frame_id
        self.data_id = data_id.to_bytes(2, "big")
        self._cmac = CMAC(algorithms.AES(key))
        """Prepared once; copied per frame (0.4 µs, against 1.6 µs for a new object)."""

    def mac(self, pdu: bytes | bytearray, freshness: int) -> bytes:
        """The truncated MAC of ``pdu`` with the complete ``freshness`` value."""
        cmac = self._cmac.copy()
        cmac.update(self.data_id + bytes(pdu) + freshness.to_bytes(8, "big"))
        return cmac.finalize()[:MAC_BYTES]

    def authenticator(self, pdu: bytes | bytearray, freshness: int) -> bytearray:
        """The authenticator's 8 bytes: E2E CRC and counter (advanced here), truncated
        freshness value, truncated MAC."""
        low = freshness % FRESHNESS_MODULO
        counter = self._counter
        self._counter = (counter + 1) % COUNTER_MODULO
        payload = bytearray(((low << 12) | (counter << 8)).to_bytes(4, "little"))
        payload += self.mac(pdu, freshness)
        payload[CRC_BYTE] = self._e2e.crc(payload)
        return payload


def secured_messages(network: Network, key: bytes) -> list[SecuredMessage]:
    """Every secured message the DBC declares (authenticators with ``SecOC_AuthenticPdu``)."""
    return [
        SecuredMessage(network, spec.name, key)
        for spec in network.messages
        if AUTHENTIC_PDU_ATTRIBUTE in _attributes(spec.cantools_message)
    ]


def state_path(key_path: Path, message: str, side: str) -> Path:
    """Where a node keeps a message's freshness: next to the key (``side`` ``tx`` or ``rx``)."""
    return key_path.with_name(f"{key_path.name}.{message}.fv-{side}")


class SecOcSender:
    """The sender's side: the authenticator frame to send after each secured PDU."""

    def __init__(self, network: Network, key_path: str | Path) -> None:
        key_path = Path(key_path)
        key = load_key(key_path)
        self.messages = {m.pdu_id: m for m in secured_messages(network, key)}
        self._stores = {
            m.pdu_id: FreshnessStore(state_path(key_path, m.name, "tx"))
            for m in self.messages.values()
        }
        self._freshness = {pdu_id: store.load() for pdu_id, store in self._stores.items()}

    def authenticate(self, pdu_id: int, pdu: bytes | bytearray) -> tuple[int, bytearray] | None:
        """(authenticator ID, its payload) for a secured PDU just sent; None for others."""
        message = self.messages.get(pdu_id)
        if message is None:
            return None
        freshness = self._freshness[pdu_id] + 1
        if freshness > FRESHNESS_MAX:
            raise AuthKeyError(f"{message.name}: freshness value exhausted; use a new key")
        self._freshness[pdu_id] = freshness
        self._stores[pdu_id].store(freshness)
        return message.auth_id, message.authenticator(pdu, freshness)

    def auth_name(self, pdu_id: int) -> str:
        return self.messages[pdu_id].auth_name

    def close(self) -> None:
        for store in self._stores.values():
            store.close()


class SecOcReceiver:
    """The receiver's side: holds each secured PDU until its authenticator verifies it.

    :meth:`accept` takes every frame that passed the codec's checks and returns the ID of
    the message now usable: a plain message's own ID at once, a secured PDU's ID only when its
    authenticator verified it (from the authenticator's frame), else -1.
    """

    def __init__(self, network: Network, key_path: str | Path) -> None:
        key_path = Path(key_path)
        key = load_key(key_path)
        messages = secured_messages(network, key)
        self._by_pdu = {m.pdu_id: m for m in messages}
        self._by_auth = {m.auth_id: m for m in messages}
        self._stores = {
            m.pdu_id: FreshnessStore(state_path(key_path, m.name, "rx")) for m in messages
        }
        self._latest = {pdu_id: store.load() for pdu_id, store in self._stores.items()}
        self._pending: dict[int, bytes | None] = dict.fromkeys(self._by_pdu)
        self.counts: dict[str, dict[Verification, int]] = {
            m.name: dict.fromkeys(Verification, 0) for m in messages
        }

    @property
    def secured(self) -> Iterable[str]:
        return self.counts.keys()

    def accept(self, arbitration_id: int, data: bytes | bytearray) -> int:
        """The ID of the message usable after this frame, or -1 (see the class)."""
        message = self._by_pdu.get(arbitration_id)
        if message is not None:
            if self._pending[arbitration_id] is not None:
                self.counts[message.name][Verification.MISSING_AUTH] += 1
            self._pending[arbitration_id] = bytes(data)
            return -1
        message = self._by_auth.get(arbitration_id)
        if message is None:
            return arbitration_id
        verdict = self.verify(message, data)
        self.counts[message.name][verdict] += 1
        return message.pdu_id if verdict is Verification.OK else -1

    def verify(self, message: SecuredMessage, data: bytes | bytearray) -> Verification:
        """Check an authenticator against the pending PDU; accept its freshness when OK."""
        pdu = self._pending[message.pdu_id]
        if pdu is None:
            return Verification.ORPHAN_AUTH
        self._pending[message.pdu_id] = None
        latest = self._latest[message.pdu_id]
        low = int.from_bytes(data[0:4], "little") >> 12
        candidate = latest - latest % FRESHNESS_MODULO + low
        if candidate <= latest:  # the low bits wrapped (or did not advance)
            candidate += FRESHNESS_MODULO
        mac = bytes(data[4:AUTH_LENGTH])
        if candidate <= FRESHNESS_MAX and message.mac(pdu, candidate) == mac:
            self._latest[message.pdu_id] = candidate
            self._stores[message.pdu_id].store(candidate)
            return Verification.OK
        older = candidate - FRESHNESS_MODULO  # a genuine frame from the last window: a replay
        if older >= 0 and message.mac(pdu, older) == mac:
            return Verification.REPLAYED
        return Verification.WRONG_MAC

    def latest(self, name: str) -> int:
        """The last accepted freshness value of secured message ``name``."""
        for pdu_id, message in self._by_pdu.items():
            if message.name == name:
                return self._latest[pdu_id]
        raise KeyError(name)

    def summary(self) -> dict[str, dict[str, int]]:
        """Verdicts per secured message, for reports (``rejected``: all but ``ok``)."""
        out: dict[str, dict[str, int]] = {}
        for name, counts in self.counts.items():
            entry = {v.value: n for v, n in counts.items()}
            entry["rejected"] = sum(n for v, n in counts.items() if v is not Verification.OK)
            out[name] = entry
        return out

    def close(self) -> None:
        for store in self._stores.values():
            store.close()


def _attributes(message: Any) -> dict[str, object]:
    """A cantools message's DBC attributes, name -> value."""
    dbc = message.dbc
    if dbc is None:
        return {}
    return {name: attribute.value for name, attribute in dbc.attributes.items()}
