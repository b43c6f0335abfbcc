"""Noticing a lost bus: a socketcand server that closed the connection (it stopped or was
killed) or a socket that failed. python-can's socketcand client does not say so: its ``recv``
returns None for ever once the server has gone, and its ``send`` raises a bare
``BrokenPipeError``. A node loop calls :meth:`BusWatch.check` and ends with
:class:`BusLostError` (``espsim: error: lost the bus ...``, exit 1).

There is no reconnect: a bus server that comes back has lost every client's state (filters,
BCM jobs) and the nodes' E2E counters and timeouts have run on, so a node that silently
carried on would hide the loss. Whoever started the node restarts it.
"""

from __future__ import annotations

import logging
import socket

import can

from espsim.dbc.errors import EspsimError

CHECK_INTERVAL_S = 0.0
"""s: how often a node loop looks at its connection at most (one non-blocking ``recv`` peek,
about a microsecond; 0: at every check, so the loss is seen before python-can's ``recv`` trips
over it)."""
SOCKETCAND_LOGGER = "can.interfaces.socketcand.socketcand"


def _not_a_receive_failure(record: logging.LogRecord) -> bool:
    """python-can logs a failed receive with a traceback before it raises; the watching loop
    says what happened in one line instead."""
    return not str(record.msg).startswith("Failed to receive")


class BusLostError(EspsimError, RuntimeError):
    """The bus went away under a running node."""


def bus_name(bus: can.BusABC) -> str:
    """``socketcand on vcan0@127.0.0.1:29536``, or the interface's own description."""
    return str(getattr(bus, "channel_info", "") or type(bus).__name__)


def lost(bus: can.BusABC, why: str) -> BusLostError:
    return BusLostError(f"lost the bus {bus_name(bus)}: {why}")


def _socket_of(bus: can.BusABC) -> socket.socket | None:
    # python-can keeps the socketcand socket private (see espsim.hil.bus.opening.OneWrite)
    sock = getattr(bus, "_SocketCanDaemonBus__socket", None)
    return sock if isinstance(sock, socket.socket) else None


def lost_reason(bus: can.BusABC) -> str | None:
    """Why ``bus`` is gone (``connection closed by the server``, ``Connection reset by
    peer``), or None while it is there (or for a bus this cannot tell about). Frames not yet
    read count as there: the connection is lost only once they are taken."""
    sock = _socket_of(bus)
    if sock is None:
        return None
    try:
        data = sock.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)
    except (BlockingIOError, InterruptedError):
        return None  # connected, nothing to read
    except OSError as exc:
        return exc.strerror or str(exc)
    return None if data else "connection closed by the server"


class BusWatch:
    """Checks a bus at most every ``interval_s`` of the caller's clock."""

    def __init__(self, bus: can.BusABC, interval_s: float = CHECK_INTERVAL_S) -> None:
        self.bus = bus
        self.interval_s = interval_s
        self._next = 0.0
        self.active = _socket_of(bus) is not None
        if self.active:
            logger = logging.getLogger(SOCKETCAND_LOGGER)
            if _not_a_receive_failure not in logger.filters:
                logger.addFilter(_not_a_receive_failure)

    def check(self, now: float) -> None:
        """Raise :class:`BusLostError` if the bus has gone."""
        if not self.active or now < self._next:
            return
        self._next = now + self.interval_s
        why = lost_reason(self.bus)
        if why is not None:
            raise lost(self.bus, why)

    def explain(self, exc: Exception) -> BusLostError | None:
        """The loss behind a failed send or receive (``exc``), None if the bus is there."""
        why = lost_reason(self.bus) if self.active else None
        cause = exc.__cause__ or exc
        if why is None and isinstance(cause, ConnectionError):
            why = cause.strerror or type(cause).__name__
        return None if why is None else lost(self.bus, why)
