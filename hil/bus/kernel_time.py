"""When the kernel received the bytes of a TCP read: Linux's ``SO_TIMESTAMPNS``.

The bus server stamps frames with it, so a server woken late by the scheduler does not shift
the times in the logs. Elsewhere (no ``SO_TIMESTAMPNS``) :func:`of` returns None and the server
uses the time of the read.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import sys

SO_TIMESTAMPNS = 35 if sys.platform.startswith("linux") else None
"""Linux's SO_TIMESTAMPNS (= SCM_TIMESTAMPNS): a struct timespec per read, CLOCK_REALTIME."""
_TIMESPEC = struct.Struct("@qq")
ANCILLARY_SIZE = socket.CMSG_SPACE(_TIMESPEC.size)
"""The ancillary buffer a ``recvmsg`` needs for it, bytes."""


def enable(sock: socket.socket) -> None:
    """Ask for the receive time with every read of ``sock`` (where the platform can)."""
    if SO_TIMESTAMPNS is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)


def of(ancillary: list[tuple[int, int, bytes]]) -> float | None:
    """The SCM_TIMESTAMPNS of a ``recvmsg`` (s since the epoch), None without one."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            seconds, nanoseconds = _TIMESPEC.unpack_from(data)
            return float(seconds + nanoseconds * 1e-9)
    return None
