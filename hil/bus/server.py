"""A virtual CAN bus served over TCP in the socketcand protocol, as the real daemon speaks it.

Separate processes — espsim's nodes, ``python -m can.logger``, ``python -m can.viewer``,
``cantools monitor`` — share one bus through python-can's built-in ``socketcand`` client:
``-i socketcand -c vcan0 --bus-kwargs host=127.0.0.1 port=29536``. The channel name picks the
bus, so one server carries many independent buses.

It follows python-can's client exactly (the lines: :mod:`espsim.hil.bus.protocol`): each
handshake reply alone, no frame before ``rawmode`` is acknowledged nor in the 20 ms after it
(frames wait). A frame goes to every other client on its channel (like SocketCAN, not back
to its sender): in raw mode all of them, in BCM mode (the daemon's default after ``open``)
those its filters pass (:mod:`espsim.hil.bus.session`, :mod:`espsim.hil.bus.bcm`). Cyclic
sends, throttles and statistics run on the server's ``clock`` (a test may pass its own and
step it, then :meth:`BusServer.wake` the loop).

Frames are timestamped when the kernel received them (``SO_TIMESTAMPNS`` on Linux), not when
the server got round to reading them: a server woken late by the scheduler does not shift the
times in the logs, and the jitter measured from them is the senders'. Elsewhere, the time of
the read.

A bad or unknown command is answered ``< error … >`` and the session goes on; garbage outside
``< >`` is skipped. A client that falls behind by more than ``max_backlog`` bytes, or
disconnects mid-frame, is dropped without affecting the others; a failure while serving one
client drops that client, never the server. When accepting fails (no file descriptors left)
the listener rests, 50 ms doubling up to 1 s, instead of spinning. Every frame in and out is
counted; ``taps`` see each frame delivered (:mod:`espsim.hil.bus.tap` records them).

With ``bitrate`` the bus is modelled (:mod:`espsim.hil.bus.wire`, given the time by this
loop): arbitration, real frame times, bus load, injected error frames; at most
:data:`~espsim.hil.bus.session.MAX_QUEUED` frames of one client wait for the wire (more are
refused, like the kernel's full transmit queue).
"""

from __future__ import annotations

import contextlib
import logging
import random
import selectors
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from espsim.hil.bus import kernel_time, protocol
from espsim.hil.bus.session import ChannelStats, Client, Sessions
from espsim.hil.bus.wire import Delivered, Wire

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 29536
_QUICKACK: int | None = getattr(socket, "TCP_QUICKACK", None)
Tap = Callable[[str, int, bool, bytes, float], None]
BACKOFF_S = (0.05, 1.0)
"""s: the first and the longest rest of the listener after a failed accept."""


class BusServer(Sessions):
    """Serve virtual CAN buses to socketcand clients; ``serve_forever`` or ``start`` a thread.
    ``clock``: s since the epoch for timers and frame times (kernel receive times are used
    only with the default, ``time.time``)."""

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        bitrate: int | None = None,
        error_rate: float = 0.0,
        seed: int = 0,
        max_backlog: int = 4 * 1024 * 1024,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if host not in ("127.0.0.1", "localhost", "::1"):
            log.warning("bus server binds %s: reachable from other hosts", host)
        self.bitrate = bitrate
        self.error_rate = error_rate
        self.max_backlog = max_backlog
        self._clock = clock
        self._kernel_stamps = clock is time.time
        self.accept_errors = 0
        self.failures = 0
        """Rounds or clients whose handling raised (logged; the server served on)."""
        self._backoff = 0.0
        self._accept_resume: float | None = None
        """time.monotonic() at which the resting listener accepts again."""
        self._rng = random.Random(seed)
        self._listener = socket.create_server((host, port), reuse_port=False)
        self._listener.setblocking(False)
        self.host, self.port = self._listener.getsockname()[:2]
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ, None)
        self._clients: dict[int, Client] = {}
        self._numbers = 0
        self.channels: dict[str, ChannelStats] = {}
        self._models: dict[str, Wire[Client]] = {}
        self.dropped_clients: list[dict[str, Any]] = []
        self.taps: list[Tap] = []
        """Called with (channel, id, extended, data, time) for every frame delivered."""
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

    def wake(self) -> None:
        """Make the loop run a round now (after stepping a test's clock)."""
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")

    def stop(self) -> None:
        self._stop.set()
        self.wake()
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
            self._model(channel).inject_errors(count)

    def stats(self) -> dict[str, Any]:
        """Frames in and out per channel and per client, bus load, dropped clients."""
        with self._lock:
            return self._stats()

    def _stats(self) -> dict[str, Any]:
        wires = {name: model.stats for name, model in self._models.items()}
        return {
            "channels": {
                name: {
                    "frames_in": c.frames_in,
                    "frames_out": c.frames_out,
                    "bus_frames": c.bus_frames,
                    "error_frames": wires[name].error_frames if name in wires else 0,
                    "bus_load": wires[name].load() if name in wires else None,
                }
                for name, c in self.channels.items()
            },
            "clients": [
                {
                    "client": c.name,
                    "channel": c.channel,
                    "mode": c.mode,
                    "frames_in": c.frames_in,
                    "frames_out": c.frames_out,
                    "errors": c.errors,
                    "tx_dropped": c.tx_dropped,
                }
                for c in self._clients.values()
            ],
            "accept_errors": self.accept_errors,
            "server_errors": self.failures,
            "dropped_clients": list(self.dropped_clients),
        }

    # -- the loop -----------------------------------------------------------------------------
    def serve_forever(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                timeout = self._next_timeout()
            ready = self._selector.select(timeout)
            with self._lock:
                try:
                    self._handle(ready)
                except Exception:  # no client's input may end the server
                    self.failures += 1
                    log.exception("bus server round failed; serving on")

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
                try:
                    if events & selectors.EVENT_READ:
                        self._read(client)
                    if events & selectors.EVENT_WRITE and client.number in self._clients:
                        self._flush(client)
                except Exception as exc:  # a bug one client's input found: drop that client
                    self.failures += 1
                    log.exception("serving %s failed", client.name)
                    self._drop(client, f"server error: {exc!r}")
        now = self._clock()
        self._run_timers(now)
        if self._models:
            self._advance_models(now)
        if self._accept_resume is not None and time.monotonic() >= self._accept_resume:
            self._accept_resume = None
            self._selector.register(self._listener, selectors.EVENT_READ, None)
        for client in list(self._clients.values()):
            if client.outbuf:
                self._flush(client)

    def _next_timeout(self) -> float:
        now = self._clock()
        waits = [w for m in self._models.values() if (w := m.wait(now)) is not None]
        if (at := self._timer_deadline()) is not None:
            waits.append(at - now)
        if self._accept_resume is not None:
            waits.append(self._accept_resume - time.monotonic())
        mono = time.monotonic()
        held = [c.hold_until for c in self._clients.values() if c.outbuf and c.hold_until > mono]
        if held:  # output held after a rawmode reply: flush it when the hold ends
            waits.append(min(held) - mono)
        return max(0.0, min(waits)) if waits else 0.5

    def _accept(self) -> None:
        try:
            sock, address = self._listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:  # EMFILE, ENFILE, ENOBUFS...: rest instead of spinning
            self.accept_errors += 1
            self._backoff = min(max(2 * self._backoff, BACKOFF_S[0]), BACKOFF_S[1])
            if self.accept_errors == 1 or self._backoff == BACKOFF_S[1]:
                log.warning("accept failed (%s): resting %.2f s", exc, self._backoff)
            self._selector.unregister(self._listener)
            self._accept_resume = time.monotonic() + self._backoff
            return
        self._backoff = 0.0
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        kernel_time.enable(sock)
        self._numbers += 1
        client = Client(sock, address, self._numbers)
        self._clients[client.number] = client
        self._selector.register(sock, selectors.EVENT_READ, client)
        self._reply(client, protocol.HI)
        log.info("%s connected", client.name)

    def _read(self, client: Client) -> None:
        try:
            chunk, ancillary, _, _ = client.sock.recvmsg(65536, kernel_time.ANCILLARY_SIZE)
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
        received = kernel_time.of(ancillary) if self._kernel_stamps else None
        self._parse(client, self._clock() if received is None else received)

    def _parse(self, client: Client, now: float) -> None:
        """Every complete command in the client's input; ``now``: when it arrived (s). A bad
        one is answered and skipped."""
        buf = client.inbuf
        pos = 0
        while client.number in self._clients:
            try:
                words, pos = protocol.next_command(buf, pos)
            except protocol.ProtocolError as exc:  # an unclosed command too long to keep
                self._answer(client, exc.reply)
                pos = protocol.discard(buf, pos)
                continue
            if words is None:
                break
            try:
                self._command(client, words, now)
            except protocol.ProtocolError as exc:
                self._answer(client, exc.reply)
        del buf[:pos]

    def _answer(self, client: Client, reply: bytes) -> None:
        client.errors += 1
        log.debug("%s: %s", client.name, reply.decode("ascii", "replace"))
        self._reply(client, reply)

    # -- the modelled wire --------------------------------------------------------------------
    def _model(self, channel: str) -> Wire[Client]:
        model = self._models.get(channel)
        if model is None:
            if not self.bitrate:
                raise ValueError("error injection needs the bus model (a bitrate)")
            model = Wire[Client](self.bitrate, self.error_rate, self._rng)
            self._models[channel] = model
            self.channels.setdefault(channel, ChannelStats())
        return model

    def _advance_models(self, now: float) -> None:
        for channel, model in self._models.items():
            for event in model.advance(now):
                if isinstance(event, Delivered):
                    frame = event.frame
                    frame.sender.queued -= 1
                    self._deliver(
                        channel,
                        frame.sender,
                        frame.arbitration_id,
                        frame.extended,
                        frame.data,
                        event.at,
                    )
                else:
                    self._deliver_error(channel, event.at)

    # -- output -------------------------------------------------------------------------------
    def _reply(self, client: Client, text: bytes) -> None:
        """A handshake reply, flushed at once and alone (python-can reads each with one recv)."""
        client.outbuf += text
        self._flush(client)

    def _flush(self, client: Client) -> None:
        if not client.outbuf or client.hold_until > time.monotonic():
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
