"""The socketcand protocol as the bus server speaks it (raw mode): lines in, lines out.

Pure: bytes and values only, no sockets, no clock. The server (:mod:`espsim.hil.bus.server`)
reads commands out of a client's input with :func:`next_command`, interprets each with
:func:`parse_command` in the client's :data:`State`, and writes the lines this module formats.

python-can's client expects ``< hi >`` on connect, ``< ok >`` to ``< open CH >`` and
``< rawmode >``, frames out as ``< frame ID SECONDS.MICROS HEXDATA >`` (three hex digits for
standard IDs, eight for extended, two spaces before ``>`` for an empty frame) and sends frames
as ``< send ID DLC B0 B1 … >`` (hex). Classic CAN only: a DLC above 8 is a protocol error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

MAX_TOKEN = 256
"""bytes: a command longer than this without its closing '>' is garbage."""
LINE = 64
"""bytes: every frame line is padded with spaces to a multiple of this. python-can's client
reads 1024 bytes at a time and logs a warning for every frame a read cuts in two; with lines
that tile 1024 exactly, a read never cuts one."""
HI = b"< hi >"
"""The greeting sent on connect."""
OK = b"< ok >"
"""The reply to ``< open CH >`` and ``< rawmode >``."""
ECHO = b"< echo >"
"""The reply to ``< echo >``."""
ERROR_ID = 0x20000004
"""The identifier of an error frame line (SocketCAN's CAN_ERR_FLAG | CAN_ERR_CRTL)."""
MAX_STANDARD_ID = 0x7FF
MAX_EXTENDED_ID = 0x1FFFFFFF

State = Literal["hello", "open", "raw"]
"""A client's place in the handshake: hello → open (a channel) → raw (frames flow)."""


class ProtocolError(Exception):
    """A client broke the protocol; it is dropped."""


@dataclass(frozen=True)
class Open:
    """``< open CH >``: join the bus ``channel``."""

    channel: str


@dataclass(frozen=True)
class RawMode:
    """``< rawmode >``: start receiving frames."""


@dataclass(frozen=True)
class Echo:
    """``< echo >``: a keep-alive, answered with ``< echo >``."""


class Send(NamedTuple):  # a tuple: one is made per frame (3x faster than a frozen dataclass)
    """``< send ID DLC B0 … >``: a frame for every other client on the channel."""

    arbitration_id: int
    extended: bool
    data: bytes


Command = Open | RawMode | Echo | Send


def next_command(buf: bytes | bytearray, pos: int = 0) -> tuple[list[bytes] | None, int]:
    """The next complete ``< … >`` in ``buf`` from ``pos``, split into words, and the position
    after it; ``(None, keep)`` when no complete command is left (``buf[keep:]`` is the start of
    one still arriving, or nothing). Raises :class:`ProtocolError` for anything but
    whitespace outside ``< >`` and for an unclosed command longer than :data:`MAX_TOKEN`."""
    start = buf.find(b"<", pos)
    if start == -1:
        if buf[pos:].strip():
            raise ProtocolError(f"garbage outside < >: {bytes(buf[pos : pos + 40])!r}")
        return None, len(buf)
    if buf[pos:start].strip():
        raise ProtocolError(f"garbage outside < >: {bytes(buf[pos:start][:40])!r}")
    end = buf.find(b">", start)
    if end == -1:
        if len(buf) - start > MAX_TOKEN:
            raise ProtocolError("command without its closing '>'")
        return None, start
    return bytes(buf[start + 1 : end]).split(), end + 1


def parse_command(words: list[bytes], state: State) -> Command:
    """The command ``words`` (from :func:`next_command`) means for a client in ``state``;
    :class:`ProtocolError` if it is not one that state accepts."""
    if not words:
        raise ProtocolError("empty command")
    verb = words[0]
    if state == "raw" and verb == b"send":
        return parse_send(words)
    if verb == b"open" and state == "hello" and len(words) == 2:
        return Open(words[1].decode("ascii", "replace"))
    if verb == b"rawmode" and state in ("open", "raw") and len(words) == 1:
        return RawMode()
    if verb == b"echo" and len(words) == 1:
        return Echo()
    text = b" ".join(words).decode("ascii", "replace")[:60]
    raise ProtocolError(f"unexpected command '< {text} >' in state {state}")


def parse_send(words: list[bytes]) -> Send:
    """``[b"send", ID, DLC, B0, …]`` (hex words) as a frame; an ID of three digits is a
    standard one, any other length extended."""
    try:
        ident = words[1]
        arbitration_id = int(ident, 16)
        dlc = int(words[2], 16)
        data = bytes(int(b, 16) for b in words[3:])
    except (IndexError, ValueError):
        raise ProtocolError("malformed send command") from None
    extended = len(ident) != 3
    limit = MAX_EXTENDED_ID if extended else MAX_STANDARD_ID
    if arbitration_id > limit or not 0 <= dlc <= 8 or len(data) != dlc:
        raise ProtocolError(f"invalid frame {ident!r} dlc {dlc} with {len(data)} bytes")
    return Send(arbitration_id, extended, data)


def padded(text: str) -> bytes:
    """``< … >`` padded inside, before ``>``, to a multiple of :data:`LINE` bytes."""
    size = -(-(len(text)) // LINE) * LINE
    return (text[:-1] + " " * (size - len(text)) + ">").encode("ascii")


def format_frame(arbitration_id: int, extended: bool, data: bytes, stamp: float) -> bytes:
    """The padded ``< frame … >`` line of a frame received at ``stamp`` (s since the epoch)."""
    ident = f"{arbitration_id:08X}" if extended else f"{arbitration_id:03X}"
    return padded(f"< frame {ident} {stamp:.6f} {data.hex().upper()} >")


def format_error(stamp: float) -> bytes:
    """The padded ``< error … >`` line of an error frame at ``stamp`` (s since the epoch)."""
    return padded(f"< error {ERROR_ID:08X} {stamp:.6f} >")
