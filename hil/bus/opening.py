"""Opening python-can buses from command-line arguments, with a clear error when none is set."""

from __future__ import annotations

import argparse
import socket
from typing import Any

import can
import can.cli

from espsim.dbc.errors import EspsimError

HINT = (
    "give a bus: -i socketcand -c vcan0 --bus-kwargs host=127.0.0.1 port=29536 (the espsim bus "
    "server), -i socketcan -c vcan0 (Linux), or set python-can's config file or CAN_INTERFACE"
)


class BusConfigError(EspsimError, ValueError):
    """No usable bus settings."""


def low_latency(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` with python-can's ``tcp_tune`` on for a socketcand bus unless it says otherwise.

    Without it Nagle's algorithm holds a frame sent right after another until the server has
    read and acknowledged the first, i.e. until the server process is scheduled: two frames
    sent back to back through the bus server arrived 153 µs apart (median; p99 628 µs, max
    4.5 ms) without it and together with it.
    """
    if config.get("interface") == "socketcand":
        return {"tcp_tune": True, **config}
    return config


def probe_socketcand(host: str, port: int, timeout: float = 2.0) -> None:
    """Fail fast when no server listens (python-can's client retries for 10 s, logging a
    warning for every attempt)."""
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise BusConfigError(
            f"no socketcand server at {host}:{port} ({exc.strerror or exc}); start one with "
            f"`espsim bus --port {port}`"
        ) from None


class OneWrite:
    """Makes the frames a socketcand bus sends between :meth:`begin` and :meth:`end` leave in
    one TCP write (``TCP_CORK``), so the server wakes once for all of them and cannot delay the
    sender between two of them. Does nothing for other buses."""

    def __init__(self, bus: can.BusABC) -> None:
        # python-can keeps the socket private; without it (another interface or version) this
        # is a no-op
        sock = getattr(bus, "_SocketCanDaemonBus__socket", None)
        cork = getattr(socket, "TCP_CORK", None)
        self._sock = sock if isinstance(sock, socket.socket) and cork is not None else None
        self._cork = cork or 0
        self.active = self._sock is not None

    def begin(self) -> None:
        self._set(1)

    def end(self) -> None:
        """Send what was held back, at once."""
        self._set(0)

    def _set(self, value: int) -> None:
        if self._sock is not None:
            try:
                self._sock.setsockopt(socket.IPPROTO_TCP, self._cork, value)
            except OSError:  # closed under us: the bus reports that itself on its next send
                self._sock = None


def open_bus(args: argparse.Namespace) -> can.BusABC:
    """python-can's own precedence: the arguments, then environment and config files."""
    extra = getattr(args, "bus_kwargs", None) or {}
    if getattr(args, "interface", None) == "socketcand":
        if "host" in extra:
            probe_socketcand(str(extra["host"]), int(extra.get("port", 29536)))
        args.bus_kwargs = {"tcp_tune": True, **extra}  # see low_latency
    try:
        return can.cli.create_bus_from_namespace(args)
    except argparse.ArgumentError as exc:  # python-can wraps the real cause
        cause = exc.__cause__ or exc
        raise BusConfigError(f"cannot open the CAN bus: {cause}; {HINT}") from None
