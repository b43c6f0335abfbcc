"""A client's session on the bus server: its mode, its BCM jobs and filters, its statistics
timer, and what each command does to them (the sockets and the loop: :mod:`.server`).

Modes as the socketcand daemon has them: ``nobus`` until ``< open CH >``, then ``bcm`` (send
jobs and receive filters: :mod:`.bcm`), ``raw`` (every frame of the channel) or ``control``
(``< stat … >`` every ``< statistics MS >``). Leaving BCM mode ends the client's jobs and
filters, as the daemon's closing of its BCM socket does.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from espsim.hil.bus import protocol
from espsim.hil.bus.bcm import Bcm
from espsim.hil.bus.wire import Wire

RAW_SETTLE_S = 0.02
"""s frames wait after the ``< ok >`` to ``rawmode``: python-can's client reads that reply with
one ``recv()`` and fails when the first frame came with it (on a busy bus, 1 connection in
about 10 under load)."""
MAX_QUEUED = 10_000
"""Frames of one client waiting for the modelled wire (more are refused, like the kernel's
full transmit queue)."""


@dataclass
class Client:
    sock: socket.socket
    address: tuple[Any, ...]
    number: int
    mode: protocol.Mode = "nobus"
    channel: str | None = None
    inbuf: bytearray = field(default_factory=bytearray)
    outbuf: bytearray = field(default_factory=bytearray)
    frames_in: int = 0
    frames_out: int = 0
    errors: int = 0
    """Commands answered with ``< error … >``."""
    writing: bool = False
    """Registered for write readiness (output waiting)."""
    bcm: Bcm | None = None
    stat_interval: float = 0.0
    """s between two ``< stat … >`` lines (0: off)."""
    stat_next: float | None = None
    queued: int = 0
    """Frames of this client waiting for the modelled wire."""
    tx_dropped: int = 0
    """Frames refused because :attr:`queued` was full (the kernel's ENOBUFS)."""
    hold_until: float = 0.0
    """``time.monotonic()`` until which output waits: :data:`RAW_SETTLE_S` after the
    ``rawmode`` reply."""

    @property
    def name(self) -> str:
        return f"client {self.number} {self.address[0]}:{self.address[1]}"


@dataclass
class ChannelStats:
    frames_in: int = 0
    """Frames clients sent."""
    frames_out: int = 0
    """Frame lines written to clients."""
    bytes_in: int = 0
    """Data bytes clients sent."""
    bus_frames: int = 0
    """Frames that went over the bus (once each, however many clients got them)."""
    bus_bytes: int = 0


class Sessions:
    """The command side of :class:`~espsim.hil.bus.server.BusServer`."""

    channels: dict[str, ChannelStats]
    _clients: dict[int, Client]
    bitrate: int | None
    taps: list[Callable[[str, int, bool, bytes, float], None]]

    def _reply(self, client: Client, text: bytes) -> None:
        raise NotImplementedError

    def _model(self, channel: str) -> Wire[Client]:
        raise NotImplementedError

    def _command(self, client: Client, words: list[bytes], now: float) -> None:
        """Carry out one command (``now``: when it arrived, s); ProtocolError: answer it."""
        command = protocol.parse_command(words, client.mode)
        if type(command) is protocol.Send:  # the hot path: a frame
            ident, extended, data = command
            self._transmit(client, ident, extended, data, now)
        elif isinstance(command, protocol.Echo):
            self._reply(client, protocol.ECHO)
        elif isinstance(command, protocol.Open):
            client.channel = command.channel
            client.mode = "bcm"
            client.bcm = Bcm()
            self.channels.setdefault(client.channel, ChannelStats())
            self._reply(client, protocol.OK)
        elif isinstance(command, protocol.Configure):
            self._reply(client, protocol.OK)  # accepted; the bus model's bitrate is the server's
        elif isinstance(command, protocol.Switch):
            client.mode = command.mode
            client.bcm = Bcm() if command.mode == "bcm" else None
            if command.mode == "control" and client.stat_interval > 0:
                client.stat_next = now + client.stat_interval
            self._reply(client, protocol.OK)
            if command.mode == "raw":
                client.hold_until = time.monotonic() + RAW_SETTLE_S
        elif isinstance(command, protocol.Statistics):
            client.stat_interval = command.interval
            client.stat_next = now + command.interval if command.interval > 0 else None
        else:
            self._bcm_command(client, command, now)

    def _bcm_command(self, client: Client, command: protocol.Command, now: float) -> None:
        bcm = client.bcm
        assert bcm is not None  # parse_command gives BCM commands in BCM mode only
        if isinstance(command, protocol.Delete):
            bcm.delete((command.arbitration_id, command.extended), command.receive)
            return
        assert isinstance(command, protocol.Add | protocol.Update | protocol.Filter)
        key = (command.arbitration_id, command.extended)
        if bcm.full() and key not in bcm.jobs and key not in bcm.filters:
            raise protocol.ProtocolError(b"< error too many jobs >")
        if isinstance(command, protocol.Add):
            self._transmit(client, *bcm.add(command, now))
        elif isinstance(command, protocol.Update):
            bcm.update(command)
        else:
            bcm.set_filter(command)

    def _bcm_pass(
        self, client: Client, arbitration_id: int, extended: bool, data: bytes, stamp: float
    ) -> bool:
        """Offer a frame to a BCM-mode client's filters; True if its line was queued."""
        bcm = client.bcm
        if bcm is None or not bcm.receive(arbitration_id, extended, data, stamp):
            return False
        client.outbuf += protocol.format_bcm_frame(arbitration_id, extended, data, stamp)
        return True

    def _transmit(
        self, client: Client, arbitration_id: int, extended: bool, data: bytes, at: float
    ) -> None:
        """A frame ``client`` sends at ``at`` (s) onto its channel."""
        channel = client.channel
        assert channel is not None
        client.frames_in += 1
        stats = self.channels[channel]
        stats.frames_in += 1
        stats.bytes_in += len(data)
        if not self.bitrate:
            self._deliver(channel, client, arbitration_id, extended, data, at)
        elif client.queued >= MAX_QUEUED:
            client.tx_dropped += 1
        else:
            client.queued += 1
            self._model(channel).push(arbitration_id, extended, data, client, at)

    def _deliver(
        self,
        channel: str,
        sender: Client | None,
        arbitration_id: int,
        extended: bool,
        data: bytes,
        stamp: float,
    ) -> None:
        line = None
        for tap in self.taps:
            tap(channel, arbitration_id, extended, data, stamp)
        stats = self.channels[channel]
        stats.bus_frames += 1
        stats.bus_bytes += len(data)
        for other in self._clients.values():
            if other is sender or other.channel != channel:
                continue
            if other.mode == "raw":
                if line is None:
                    line = protocol.format_frame(arbitration_id, extended, data, stamp)
                other.outbuf += line
            elif not (
                other.mode == "bcm" and self._bcm_pass(other, arbitration_id, extended, data, stamp)
            ):
                continue
            other.frames_out += 1
            stats.frames_out += 1

    def _deliver_error(self, channel: str, stamp: float) -> None:
        """An error frame (a bit error: the class of a protocol violation) to raw clients."""
        line = protocol.format_error(stamp)
        for other in self._clients.values():
            if other.mode == "raw" and other.channel == channel:
                other.outbuf += line

    def _run_timers(self, now: float) -> None:
        """Cyclic sends, throttled receive filters and statistics due by ``now`` (s)."""
        for client in list(self._clients.values()):
            if client.bcm is not None:
                sends, passed = client.bcm.due(now)
                for frame in sends:
                    self._transmit(client, *frame)
                for ident, extended, data, stamp in passed:
                    client.outbuf += protocol.format_bcm_frame(ident, extended, data, stamp)
                    client.frames_out += 1
            due = client.stat_next
            if client.mode == "control" and due is not None and due <= now:
                stats = self.channels[client.channel or ""]
                client.outbuf += protocol.format_stat(
                    stats.bus_bytes, stats.bus_frames, stats.bytes_in, stats.frames_in
                )
                due += client.stat_interval
                # late: the next one an interval from now
                client.stat_next = due if due > now else now + client.stat_interval

    def _timer_deadline(self) -> float | None:
        """s: the earliest timer of any client; None if none is running."""
        times: list[float] = []
        for client in self._clients.values():
            if client.bcm is not None and (at := client.bcm.next_deadline()) is not None:
                times.append(at)
            if client.mode == "control" and client.stat_next is not None:
                times.append(client.stat_next)
        return min(times) if times else None
