"""A virtual CAN bus served over TCP in the socketcand protocol (raw mode).

Separate processes — espsim's nodes, ``python -m can.logger``, ``python -m can.viewer``,
``cantools monitor`` — share one bus through python-can's built-in ``socketcand`` client:
``-i socketcand -c vcan0 --bus-kwargs host=127.0.0.1 port=29536``. The channel name picks the
bus, so one server carries many independent buses.

It follows python-can's client exactly: ``< hi >`` on connect, ``< ok >`` to ``< open CH >``
and ``< rawmode >``, each reply alone and no frame before ``rawmode`` is acknowledged; frames
out as ``< frame ID SECONDS.MICROS HEXDATA >`` (three hex digits for standard IDs, eight for
extended, two spaces before ``>`` for an empty frame); frames in as ``< send ID DLC B0 B1 … >``.
A frame goes to every other client on its channel (like SocketCAN, not back to its sender).
Classic CAN only: a DLC above 8 is a protocol error.

Frames are timestamped when the kernel received them (``SO_TIMESTAMPNS`` on Linux), not when
the server got round to reading them: a server woken late by the scheduler does not shift the
times in the logs, and the jitter measured from them is the senders'. Elsewhere, the time of
the read.

A client that sends garbage, falls behind by more than ``max_backlog`` bytes, or disconnects
mid-frame is dropped without affecting the others. Every frame in and out is counted.

Optionally (``bitrate``) the bus is modelled: frames wait for the bus, the lowest identifier
wins arbitration, each takes its real time on the wire (stuff bits included), the bus load is
measured, and error frames can be injected (the hit frame is retransmitted).
"""

from __future__ import annotations

import contextlib
import heapq
import logging
import random
import selectors
import socket
import struct
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from espsim.hil.bus.canbits import ERROR_FRAME_BITS, frame_bits

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 29536
_QUICKACK: int | None = getattr(socket, "TCP_QUICKACK", None)
_SO_TIMESTAMPNS = 35 if sys.platform.startswith("linux") else None
"""Linux's SO_TIMESTAMPNS (= SCM_TIMESTAMPNS): a struct timespec per read, CLOCK_REALTIME."""
_TIMESPEC = struct.Struct("@qq")
_ANCILLARY = socket.CMSG_SPACE(_TIMESPEC.size)
MAX_TOKEN = 256
"""bytes: a command longer than this without its closing '>' is garbage."""
LINE = 64
"""bytes: every frame line is padded with spaces to a multiple of this. python-can's client
reads 1024 bytes at a time and logs a warning for every frame a read cuts in two; with lines
that tile 1024 exactly, a read never cuts one."""


def _padded(text: str) -> bytes:
    """``< … >`` padded inside, before ``>``, to a multiple of :data:`LINE` bytes."""
    size = -(-(len(text)) // LINE) * LINE
    return (text[:-1] + " " * (size - len(text)) + ">").encode("ascii")


def _kernel_time(ancillary: list[tuple[int, int, bytes]]) -> float | None:
    """The SCM_TIMESTAMPNS of a ``recvmsg`` (s since the epoch), None without one."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            seconds, nanoseconds = _TIMESPEC.unpack_from(data)
            return float(seconds + nanoseconds * 1e-9)
    return None


class ProtocolError(Exception):
    """A client broke the protocol; it is dropped."""


@dataclass
class Client:
    sock: socket.socket
    address: tuple[Any, ...]
    number: int
    state: str = "hello"  # hello → open → raw
    channel: str | None = None
    inbuf: bytearray = field(default_factory=bytearray)
    outbuf: bytearray = field(default_factory=bytearray)
    frames_in: int = 0
    frames_out: int = 0
    writing: bool = False
    """Registered for write readiness (output waiting)."""

    @property
    def name(self) -> str:
        return f"client {self.number} {self.address[0]}:{self.address[1]}"


@dataclass
class ChannelStats:
    frames_in: int = 0
    frames_out: int = 0
    error_frames: int = 0
    busy_s: float = 0.0
    first_frame: float | None = None
    last_frame: float | None = None

    def load(self) -> float | None:
        """Share of the time the modelled bus was busy, between its first and last frame."""
        if self.first_frame is None or self.last_frame is None:
            return None
        span = self.last_frame - self.first_frame
        return self.busy_s / span if span > 0 else None


@dataclass(order=True)
class _Pending:
    priority: tuple[int, int, int]
    seq: int
    arbitration_id: int = field(compare=False)
    extended: bool = field(compare=False)
    data: bytes = field(compare=False)
    sender: Client = field(compare=False)
    queued_at: float = field(compare=False)


class _BusModel:
    """One channel's wire: arbitration queue, the frame on the bus, error injection."""

    def __init__(self, bitrate: int, error_rate: float, rng: random.Random) -> None:
        self.bitrate = bitrate
        self.error_rate = error_rate
        self.rng = rng
        self.queue: list[_Pending] = []
        self.current: _Pending | None = None
        self.done_at = 0.0
        self.forced_errors = 0
        self.seq = 0

    def push(
        self, arbitration_id: int, extended: bool, data: bytes, sender: Client, now: float
    ) -> None:
        # dominant bits win: lower ID first; a standard frame beats an extended one with the
        # same 11-bit base ID; extended frames with the same base go by their 18-bit extension
        base = arbitration_id >> 18 if extended else arbitration_id
        priority = (base, 1 if extended else 0, arbitration_id)
        self.seq += 1
        heapq.heappush(
            self.queue, _Pending(priority, self.seq, arbitration_id, extended, data, sender, now)
        )


class BusServer:
    """Serve virtual CAN buses to socketcand clients; ``serve_forever`` or ``start`` a thread."""

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        bitrate: int | None = None,
        error_rate: float = 0.0,
        seed: int = 0,
        max_backlog: int = 4 * 1024 * 1024,
    ) -> None:
        if host not in ("127.0.0.1", "localhost", "::1"):
            log.warning("bus server binds %s: reachable from other hosts", host)
        self.bitrate = bitrate
        self.error_rate = error_rate
        self.max_backlog = max_backlog
        self._rng = random.Random(seed)
        self._listener = socket.create_server((host, port), reuse_port=False)
        self._listener.setblocking(False)
        self.host, self.port = self._listener.getsockname()[:2]
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ, None)
        self._clients: dict[int, Client] = {}
        self._numbers = 0
        self.channels: dict[str, ChannelStats] = {}
        self._models: dict[str, _BusModel] = {}
        self.dropped_clients: list[dict[str, Any]] = []
        self._stop = threading.Event()
        self._lock = threading.Lock()
        """Held while the server thread handles events, and by calls from other threads
        (``stats``, ``inject_errors``) that read or change the same tables."""
        self._thread: threading.Thread | None = None
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._selector.register(self._wake_r, selectors.EVENT_READ, "wake")

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> BusServer:
        """Serve in a daemon thread (for tests and the lockstep harness)."""
        self._thread = threading.Thread(target=self.serve_forever, name="espsim-bus", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.close()

    def close(self) -> None:
        for client in list(self._clients.values()):
            self._close(client)
        for sock in (self._listener, self._wake_r, self._wake_w):
            with contextlib.suppress(KeyError, ValueError):
                self._selector.unregister(sock)
            sock.close()
        self._selector.close()

    def __enter__(self) -> BusServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def clients(self) -> list[Client]:
        return list(self._clients.values())

    def inject_errors(self, channel: str, count: int = 1) -> None:
        """Corrupt the next ``count`` frames on ``channel`` (bus model only): each becomes an
        error frame and is sent again."""
        with self._lock:
            self._model(channel).forced_errors += count

    def stats(self) -> dict[str, Any]:
        """Frames in and out per channel and per client, bus load, dropped clients."""
        with self._lock:
            return self._stats()

    def _stats(self) -> dict[str, Any]:
        return {
            "channels": {
                name: {
                    "frames_in": c.frames_in,
                    "frames_out": c.frames_out,
                    "error_frames": c.error_frames,
                    "bus_load": c.load(),
                }
                for name, c in self.channels.items()
            },
            "clients": [
                {
                    "client": c.name,
                    "channel": c.channel,
                    "frames_in": c.frames_in,
                    "frames_out": c.frames_out,
                }
                for c in self._clients.values()
            ],
            "dropped_clients": list(self.dropped_clients),
        }

    # -- the loop -----------------------------------------------------------------------------
    def serve_forever(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                timeout = self._next_timeout()
            ready = self._selector.select(timeout)
            with self._lock:
                self._handle(ready)

    def _handle(self, ready: list[tuple[selectors.SelectorKey, int]]) -> None:
        """One round of the loop: the ready sockets, the bus models, pending output."""
        for key, events in ready:
            if key.data is None:
                self._accept()
            elif key.data == "wake":
                with contextlib.suppress(OSError):
                    self._wake_r.recv(64)
            else:
                client: Client = key.data
                if client.sock.fileno() < 0:
                    continue
                if events & selectors.EVENT_READ:
                    self._read(client)
                if events & selectors.EVENT_WRITE and client.number in self._clients:
                    self._flush(client)
        if self._models:
            self._advance_models(time.time())
        for client in list(self._clients.values()):
            if client.outbuf:
                self._flush(client)

    def _next_timeout(self) -> float | None:
        if not self._models:
            return 0.5
        now = time.time()
        due = [m.done_at - now for m in self._models.values() if m.current is not None]
        if any(m.queue and m.current is None for m in self._models.values()):
            return 0.0
        return max(0.0, min(due)) if due else 0.5

    def _accept(self) -> None:
        try:
            sock, address = self._listener.accept()
        except OSError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if _SO_TIMESTAMPNS is not None:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
        self._numbers += 1
        client = Client(sock, address, self._numbers)
        self._clients[client.number] = client
        self._selector.register(sock, selectors.EVENT_READ, client)
        self._reply(client, b"< hi >")
        log.info("%s connected", client.name)

    def _read(self, client: Client) -> None:
        try:
            chunk, ancillary, _, _ = client.sock.recvmsg(65536, _ANCILLARY)
        except (BlockingIOError, InterruptedError):
            return
        except ConnectionResetError:  # closed with frames still unread: a normal goodbye
            self._drop(client, "disconnected", quiet=True)
            return
        except OSError as exc:
            self._drop(client, f"receive failed: {exc}")
            return
        if not chunk:
            reason = "disconnected mid-command" if client.inbuf.strip() else "disconnected"
            self._drop(client, reason, quiet=not client.inbuf.strip())
            return
        if _QUICKACK is not None:  # ACK at once: a client's Nagle then never waits 40 ms
            with contextlib.suppress(OSError):
                client.sock.setsockopt(socket.IPPROTO_TCP, _QUICKACK, 1)
        client.inbuf += chunk
        received = _kernel_time(ancillary)
        try:
            self._parse(client, time.time() if received is None else received)
        except ProtocolError as exc:
            self._drop(client, str(exc))

    def _parse(self, client: Client, now: float) -> None:
        """Every complete command in the client's input; ``now``: when it arrived (s)."""
        buf = client.inbuf
        pos = 0
        while True:
            start = buf.find(b"<", pos)
            if start == -1:
                if buf[pos:].strip():
                    raise ProtocolError(f"garbage outside < >: {bytes(buf[pos : pos + 40])!r}")
                pos = len(buf)
                break
            if buf[pos:start].strip():
                raise ProtocolError(f"garbage outside < >: {bytes(buf[pos:start][:40])!r}")
            end = buf.find(b">", start)
            if end == -1:
                if len(buf) - start > MAX_TOKEN:
                    raise ProtocolError("command without its closing '>'")
                pos = start
                break
            self._command(client, bytes(buf[start + 1 : end]).split(), now)
            pos = end + 1
        del buf[:pos]

    def _command(self, client: Client, words: list[bytes], now: float) -> None:
        if not words:
            raise ProtocolError("empty command")
        verb = words[0]
        if client.state == "raw" and verb == b"send":
            self._frame_in(client, words, now)
        elif verb == b"open" and client.state == "hello" and len(words) == 2:
            client.channel = words[1].decode("ascii", "replace")
            client.state = "open"
            self.channels.setdefault(client.channel, ChannelStats())
            self._reply(client, b"< ok >")
        elif verb == b"rawmode" and client.state in ("open", "raw") and len(words) == 1:
            client.state = "raw"
            self._reply(client, b"< ok >")
        elif verb == b"echo" and len(words) == 1:
            self._reply(client, b"< echo >")
        else:
            text = b" ".join(words).decode("ascii", "replace")[:60]
            raise ProtocolError(f"unexpected command '< {text} >' in state {client.state}")

    def _frame_in(self, client: Client, words: list[bytes], now: float) -> None:
        try:
            ident = words[1]
            arbitration_id = int(ident, 16)
            dlc = int(words[2], 16)
            data = bytes(int(b, 16) for b in words[3:])
        except (IndexError, ValueError):
            raise ProtocolError("malformed send command") from None
        extended = len(ident) != 3
        limit = 0x1FFFFFFF if extended else 0x7FF
        if arbitration_id > limit or not 0 <= dlc <= 8 or len(data) != dlc:
            raise ProtocolError(f"invalid frame {ident!r} dlc {dlc} with {len(data)} bytes")
        client.frames_in += 1
        assert client.channel is not None
        stats = self.channels[client.channel]
        stats.frames_in += 1
        if self.bitrate:
            self._model(client.channel).push(arbitration_id, extended, data, client, now)
        else:
            self._deliver(client.channel, client, arbitration_id, extended, data, now)

    def _deliver(
        self,
        channel: str,
        sender: Client | None,
        arbitration_id: int,
        extended: bool,
        data: bytes,
        stamp: float,
    ) -> None:
        ident = f"{arbitration_id:08X}" if extended else f"{arbitration_id:03X}"
        line = _padded(f"< frame {ident} {stamp:.6f} {data.hex().upper()} >")
        stats = self.channels[channel]
        for other in self._clients.values():
            if other is not sender and other.state == "raw" and other.channel == channel:
                other.outbuf += line
                other.frames_out += 1
                stats.frames_out += 1

    def _deliver_error(self, channel: str, stamp: float) -> None:
        line = _padded(f"< error 20000004 {stamp:.6f} >")
        for other in self._clients.values():
            if other.state == "raw" and other.channel == channel:
                other.outbuf += line

    # -- the modelled wire --------------------------------------------------------------------
    def _model(self, channel: str) -> _BusModel:
        model = self._models.get(channel)
        if model is None:
            if not self.bitrate:
                raise ValueError("error injection needs the bus model (a bitrate)")
            model = _BusModel(self.bitrate, self.error_rate, self._rng)
            self._models[channel] = model
            self.channels.setdefault(channel, ChannelStats())
        return model

    def _advance_models(self, now: float) -> None:
        for channel, model in self._models.items():
            stats = self.channels[channel]
            while True:
                if model.current is not None:
                    if now < model.done_at:
                        break
                    frame = model.current
                    model.current = None
                    hit = model.forced_errors > 0 or (
                        model.error_rate > 0 and model.rng.random() < model.error_rate
                    )
                    if hit:
                        if model.forced_errors:
                            model.forced_errors -= 1
                        stats.error_frames += 1
                        error_time = ERROR_FRAME_BITS / model.bitrate
                        stats.busy_s += error_time
                        self._deliver_error(channel, model.done_at)
                        # automatic retransmission: back into arbitration after the error frame
                        heapq.heappush(model.queue, frame)
                        model.done_at += error_time
                        continue
                    self._deliver(
                        channel,
                        frame.sender,
                        frame.arbitration_id,
                        frame.extended,
                        frame.data,
                        model.done_at,
                    )
                    stats.last_frame = model.done_at
                if not model.queue:
                    break
                frame = heapq.heappop(model.queue)
                start = max(model.done_at, frame.queued_at)
                if start > now:
                    heapq.heappush(model.queue, frame)
                    break
                duration = frame_bits(frame.arbitration_id, frame.data, frame.extended) / (
                    model.bitrate
                )
                if stats.first_frame is None:
                    stats.first_frame = start
                stats.busy_s += duration
                model.current = frame
                model.done_at = start + duration

    # -- output -------------------------------------------------------------------------------
    def _reply(self, client: Client, text: bytes) -> None:
        """A handshake reply, flushed at once and alone (python-can reads each with one recv)."""
        client.outbuf += text
        self._flush(client)

    def _flush(self, client: Client) -> None:
        if not client.outbuf:
            return
        try:
            sent = client.sock.send(client.outbuf)
        except (BlockingIOError, InterruptedError):
            sent = 0
        except (ConnectionResetError, BrokenPipeError):  # the client went away: a goodbye
            self._drop(client, "disconnected", quiet=True)
            return
        except OSError as exc:
            self._drop(client, f"send failed: {exc}")
            return
        del client.outbuf[:sent]
        if len(client.outbuf) > self.max_backlog:
            self._drop(client, f"stalled: {len(client.outbuf)} bytes not read")
            return
        writing = bool(client.outbuf)
        if writing != client.writing:  # a system call: only when the interest changes
            client.writing = writing
            events = selectors.EVENT_READ | (selectors.EVENT_WRITE if writing else 0)
            with contextlib.suppress(KeyError, ValueError):
                self._selector.modify(client.sock, events, client)

    def _drop(self, client: Client, reason: str, quiet: bool = False) -> None:
        if client.number not in self._clients:
            return
        if not quiet:
            log.warning("dropping %s: %s", client.name, reason)
            self.dropped_clients.append({"client": client.name, "reason": reason})
        self._close(client)

    def _close(self, client: Client) -> None:
        self._clients.pop(client.number, None)
        with contextlib.suppress(KeyError, ValueError):
            self._selector.unregister(client.sock)
        client.sock.close()
