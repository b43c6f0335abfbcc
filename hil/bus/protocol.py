"""The socketcand protocol as the real daemon speaks it: commands in, lines out.

Pure: bytes and values only, no sockets, no clock. The server (:mod:`espsim.hil.bus.server`)
takes commands out of a client's input with :func:`next_command`, interprets each with
:func:`parse_command` in the client's :data:`Mode` and writes the lines this module formats.
The reference is linux-can/socketcand (``doc/protocol.md``; where it is silent, the daemon's
``state_*.c``): after ``< hi >`` the client opens a bus (``nobus`` → ``bcm``), and may switch
with ``< rawmode >``, ``< bcmmode >`` and ``< controlmode >``.

The daemon's rules, followed here: an ID is extended only when it has exactly 8 hex digits
(bit 31, the kernel's EFF flag, is accepted and masked), any other length is a standard ID; a
DLC is decimal, 0-8, and the data bytes (hex) must match it; interval fields are decimal
seconds and microseconds. An unknown command is answered ``< error unknown command >`` and
the session goes on. Deliberate differences (each in the README table): a malformed command is
answered with ``< error … >`` too (the daemon only logs it); garbage between commands is
skipped (as the daemon does) and a command may be split across any number of reads; frame
lines in raw mode are padded to :data:`LINE` bytes for python-can.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal, NamedTuple

MAX_COMMAND = 2 * 4095 + 100
"""bytes: the daemon's MAXLEN. An unclosed command longer than this is discarded."""
LINE = 64
"""bytes: every raw-mode frame line is padded with spaces to a multiple of this. python-can's
client reads 1024 bytes at a time and logs a warning for every frame a read cuts in two; with
lines that tile 1024 exactly, a read never cuts one."""
MAX_BUSNAME = 64
"""characters of a bus name in ``< open NAME >``. The daemon allows 16 (its MAX_BUSNAME: a
kernel interface name); espsim's buses are names, not interfaces, and its own harness names
them ``sil-<pid>-<n>-plant`` and longer, so it allows 64."""
HI = b"< hi >"
OK = b"< ok >"
ECHO = b"< echo >"
UNKNOWN = b"< error unknown command >"
TOO_LONG = b"< error command too long >"
ERR_PROT = 0x008
"""SocketCAN's error class of a protocol violation (CAN_ERR_PROT): a bit error is one."""
MAX_STANDARD_ID = 0x7FF
MAX_EXTENDED_ID = 0x1FFFFFFF
EFF_FLAG = 0x80000000
MAX_INTERVAL_S = 400 * 24 * 3600
"""s: the kernel's BCM_TIMER_SEC_MAX (a longer interval is rejected)."""
MAX_MUX_FRAMES = 257
"""The mux mask and up to 256 content filters (the daemon's limit)."""

Mode = Literal["nobus", "bcm", "raw", "control"]
"""A client's mode: nobus until ``< open >``, then bcm (the default), raw or control."""
SWITCHES: dict[bytes, Mode] = {b"rawmode": "raw", b"bcmmode": "bcm", b"controlmode": "control"}

_HEX = re.compile(rb"[0-9A-Fa-f]+\Z")
_DEC = re.compile(rb"[0-9]+\Z")
_DIGITS = "0123456789abcdefABCDEF"
_BYTE = {d.encode(): int(d, 16) for d in _DIGITS} | {
    (hi + lo).encode(): int(hi + lo, 16) for hi in _DIGITS for lo in _DIGITS
}
"""Every data-byte word the daemon's ``%hhx`` reads (one or two hex digits): its value."""


class ProtocolError(Exception):
    """A command the client's mode does not accept: :attr:`reply` answers it and the session
    goes on."""

    def __init__(self, reply: bytes) -> None:
        super().__init__(reply.decode("ascii"))
        self.reply = reply


def _syntax(command: str) -> ProtocolError:
    return ProtocolError(f"< error syntax error in {command} command >".encode("ascii"))


@dataclass(frozen=True)
class Open:
    """``< open CH >``: join the bus ``channel`` (in BCM mode)."""

    channel: str


@dataclass(frozen=True)
class Configure:
    """``< CH B … >`` or ``< CH C … >`` before ``open``: bus set-up, answered ``< ok >``."""

    channel: str
    operation: str


@dataclass(frozen=True)
class Switch:
    """``< rawmode >``, ``< bcmmode >``, ``< controlmode >``."""

    mode: Mode


@dataclass(frozen=True)
class Echo:
    """``< echo >``: answered with ``< echo >``."""


class Send(NamedTuple):  # a tuple: one is made per frame (3x faster than a frozen dataclass)
    """``< send ID DLC B0 … >``: a frame for every other client on the channel."""

    arbitration_id: int
    extended: bool
    data: bytes


@dataclass(frozen=True)
class Add:
    """``< add SEC USEC ID DLC B0 … >``: send now and every ``interval`` s (0: once)."""

    interval: float
    arbitration_id: int
    extended: bool
    data: bytes


@dataclass(frozen=True)
class Update:
    """``< update ID DLC B0 … >``: new data for a send job, its timer untouched."""

    arbitration_id: int
    extended: bool
    data: bytes


@dataclass(frozen=True)
class Delete:
    """``< delete ID >`` (send job) or ``< unsubscribe ID >`` (receive filter)."""

    arbitration_id: int
    extended: bool
    receive: bool


@dataclass(frozen=True)
class Filter:
    """``subscribe`` (``masks`` empty: every frame), ``filter`` (one content mask) or
    ``muxfilter`` (the mux mask, then one content mask per mux value); masks are 8 data bytes
    as big-endian integers. ``throttle``: s between two frames passed (0: no throttling)."""

    throttle: float
    arbitration_id: int
    extended: bool
    masks: tuple[int, ...]


@dataclass(frozen=True)
class Statistics:
    """``< statistics MS >`` (control mode): ``< stat … >`` every ``interval`` s (0: off)."""

    interval: float


Command = Open | Configure | Switch | Echo | Send | Add | Update | Delete | Filter | Statistics


def next_command(buf: bytes | bytearray, pos: int = 0) -> tuple[list[bytes] | None, int]:
    """The next complete ``< … >`` in ``buf`` from ``pos``, split into words, and the position
    after it; ``(None, keep)`` when none is complete (``buf[keep:]`` is the start of one still
    arriving, or nothing). Anything before a ``<`` is skipped, as the daemon does. Raises
    :class:`ProtocolError` (:data:`TOO_LONG`) for a command longer than :data:`MAX_COMMAND`
    (closed or not); the caller then goes on from :func:`discard`."""
    start = buf.find(b"<", pos)
    if start == -1:
        return None, len(buf)
    end = buf.find(b">", start, start + MAX_COMMAND + 1)
    if end == -1:
        if len(buf) - start > MAX_COMMAND:
            raise ProtocolError(TOO_LONG)
        return None, start
    return bytes(buf[start + 1 : end]).split(), end + 1


def discard(buf: bytes | bytearray, pos: int) -> int:
    """Where reading goes on after an over-long command at or after ``pos``: its next ``<``."""
    start = buf.find(b"<", pos)
    following = buf.find(b"<", start + 1)
    return len(buf) if following == -1 else following


@lru_cache(maxsize=4096)  # a bus carries few IDs: most frames find theirs here
def parse_id(word: bytes) -> tuple[int, bool]:
    """An ID word as the daemon reads it: hex; extended with exactly 8 digits (bit 31, the EFF
    flag, masked), otherwise standard. ValueError if not hex or out of range for its kind."""
    if not _HEX.match(word):
        raise ValueError(word)
    value = int(word, 16)
    if len(word) == 8:
        value &= ~EFF_FLAG
        if value > MAX_EXTENDED_ID:
            raise ValueError(word)
        return value, True
    if value > MAX_STANDARD_ID:
        raise ValueError(word)
    return value, False


def _decimal(word: bytes, limit: int) -> int:
    if not _DEC.match(word) or int(word) > limit:
        raise ValueError(word)
    return int(word)


def _bytes(words: list[bytes]) -> bytes:
    try:
        return bytes(map(_BYTE.__getitem__, words))
    except KeyError:
        raise ValueError(words) from None


def _frame(words: list[bytes]) -> tuple[int, bool, bytes]:
    """``[ID, DLC, B0, …]``: the DLC decimal, 0-8, and exactly that many hex bytes."""
    arbitration_id, extended = parse_id(words[0])
    dlc = _decimal(words[1], 8)
    data = _bytes(words[2:])
    if len(data) != dlc:
        raise ValueError(words)
    return arbitration_id, extended, data


def _interval(sec: bytes, usec: bytes) -> float:
    return _decimal(sec, MAX_INTERVAL_S) + _decimal(usec, 999_999) / 1e6


def parse_command(words: list[bytes], mode: Mode) -> Command:
    """The command ``words`` (from :func:`next_command`) means for a client in ``mode``;
    :class:`ProtocolError` with the reply if that mode does not accept it."""
    if not words:
        raise ProtocolError(UNKNOWN)
    verb = words[0]
    if mode == "raw" and verb == b"send":  # the hot path first
        return parse_send(words)
    if verb == b"echo" and len(words) == 1:
        return Echo()
    if mode == "nobus":
        return _nobus(words)
    if len(words) == 1 and verb in SWITCHES and SWITCHES[verb] != mode:
        return Switch(SWITCHES[verb])
    try:
        if mode == "bcm" and (command := _bcm(verb, words)) is not None:
            return command
        if mode == "control" and verb == b"statistics":
            if len(words) != 2:
                raise ValueError(words)
            return Statistics(_decimal(words[1], 2**32 - 1) / 1000.0)
    except (IndexError, ValueError):
        raise _syntax(verb.decode("ascii", "replace")[:20]) from None
    raise ProtocolError(UNKNOWN)


def _nobus(words: list[bytes]) -> Command:
    verb = words[0]
    if verb == b"open":
        if len(words) != 2 or len(words[1]) > MAX_BUSNAME:
            raise ProtocolError(b"< error could not open bus >")
        return Open(words[1].decode("ascii", "replace"))
    if len(words) >= 2 and words[1] in (b"B", b"C") and len(verb) <= MAX_BUSNAME:
        channel = verb.decode("ascii", "replace")
        wanted = 8 if words[1] == b"B" else 3
        limit = 2**32 - 1 if words[1] == b"B" else 1
        try:
            if len(words) != 2 + wanted:
                raise ValueError(words)
            for word in words[2:]:
                _decimal(word, limit)
        except ValueError:
            raise ProtocolError(f"< error configuring interface {channel} >".encode()) from None
        return Configure(channel, words[1].decode("ascii"))
    if len(words) >= 2 and len(words[1]) == 1 and len(verb) <= MAX_BUSNAME:
        op = words[1].decode("ascii", "replace")
        raise ProtocolError(f"< configuration operation not supported {op} >".encode())
    raise ProtocolError(UNKNOWN)


def _bcm(verb: bytes, words: list[bytes]) -> Command | None:
    """A BCM command, None if ``verb`` is none (``ValueError``/``IndexError``: a syntax error
    in that command)."""
    if verb == b"send":
        return parse_send(words)
    if verb == b"add":
        return Add(_interval(words[1], words[2]), *_frame(words[3:]))
    if verb == b"update":
        return Update(*_frame(words[1:]))
    if verb in (b"delete", b"unsubscribe"):
        if len(words) != 2:
            raise ValueError(words)
        return Delete(*parse_id(words[1]), receive=verb == b"unsubscribe")
    if verb == b"subscribe":
        if len(words) != 4:
            raise ValueError(words)
        return Filter(_interval(words[1], words[2]), *parse_id(words[3]), ())
    if verb == b"filter":
        arbitration_id, extended, data = _frame(words[3:])
        mask = int.from_bytes(data.ljust(8, b"\0"), "big")
        return Filter(_interval(words[1], words[2]), arbitration_id, extended, (mask,))
    if verb == b"muxfilter":
        throttle = _interval(words[1], words[2])
        arbitration_id, extended = parse_id(words[3])
        count = _decimal(words[4], MAX_MUX_FRAMES)
        data = _bytes(words[5:])
        if count < 2 or len(data) != 8 * count:
            raise ValueError(words)
        masks = tuple(int.from_bytes(data[i : i + 8], "big") for i in range(0, len(data), 8))
        return Filter(throttle, arbitration_id, extended, masks)
    return None


def parse_send(words: list[bytes]) -> Send:
    """``[b"send", ID, DLC, B0, …]`` as a frame (:func:`parse_id`, decimal DLC, hex bytes)."""
    try:
        return Send(*_frame(words[1:]))
    except (IndexError, ValueError):
        raise _syntax("send") from None


def padded(text: str) -> bytes:
    """``< … >`` padded inside, before ``>``, to a multiple of :data:`LINE` bytes."""
    size = -(-(len(text)) // LINE) * LINE
    return (text[:-1] + " " * (size - len(text)) + ">").encode("ascii")


def _ident(arbitration_id: int, extended: bool) -> str:
    return f"{arbitration_id:08X}" if extended else f"{arbitration_id:03X}"


def format_frame(arbitration_id: int, extended: bool, data: bytes, stamp: float) -> bytes:
    """The raw-mode ``< frame … >`` line (data as one hex word) received at ``stamp`` (s since
    the epoch), padded for python-can."""
    return padded(f"< frame {_ident(arbitration_id, extended)} {stamp:.6f} {data.hex().upper()} >")


def format_bcm_frame(arbitration_id: int, extended: bool, data: bytes, stamp: float) -> bytes:
    """The BCM-mode ``< frame … >`` line, byte for byte the daemon's: each data byte a word
    followed by a space, then `` >``."""
    body = "".join(f"{b:02X} " for b in data)
    return f"< frame {_ident(arbitration_id, extended)} {stamp:.6f} {body} >".encode("ascii")


def format_error(stamp: float, error_class: int = ERR_PROT) -> bytes:
    """The raw-mode ``< error CLASS … >`` line of an error frame at ``stamp`` (s since the
    epoch): the class without the error flag, as the daemon sends it; padded."""
    return padded(f"< error {error_class:03X} {stamp:.6f} >")


def format_stat(rbytes: int, rpackets: int, tbytes: int, tpackets: int) -> bytes:
    """``< stat RBYTES RPACKETS TBYTES TPACKETS >`` (control mode), 32-bit unsigned like the
    daemon's."""
    m = 2**32
    return f"< stat {rbytes % m} {rpackets % m} {tbytes % m} {tpackets % m} >".encode("ascii")
