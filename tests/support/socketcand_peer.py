"""A socketcand client on a plain socket (not python-can) for the bus-server tests, and a
clock the tests step."""

from __future__ import annotations

import socket

T0 = 1_000_000.0
"""s: where a test's clock starts."""


class Clock:
    """A clock the test sets (s since the epoch)."""

    def __init__(self, t: float = T0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class Peer:
    """A client on a plain socket: writes commands, reads exact ``< … >`` lines."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.buf = b""
        assert self.line() == b"< hi >"

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def line(self) -> bytes:
        """The next line, its padding kept."""
        while b">" not in self.buf:
            chunk = self.sock.recv(4096)
            assert chunk, "connection closed"
            self.buf += chunk
        end = self.buf.index(b">") + 1
        line, self.buf = self.buf[:end], self.buf[end:]
        return line

    def words(self) -> bytes:
        """The next line with its padding (runs of spaces) folded to one space."""
        return b" ".join(self.line().split())

    def ask(self, command: bytes) -> bytes:
        self.send(command)
        return self.line()

    def sync(self) -> None:
        """Every earlier line has been read: an echo round trip."""
        self.send(b"< echo >")
        assert self.line() == b"< echo >"

    def drain(self) -> list[bytes]:
        """An echo round trip; the lines that came before its answer."""
        self.send(b"< echo >")
        lines = []
        while (line := self.line()) != b"< echo >":
            lines.append(line)
        return lines

    def opened(self, channel: bytes = b"vcan0", mode: bytes | None = None) -> Peer:
        assert self.ask(b"< open " + channel + b" >") == b"< ok >"
        if mode is not None:
            assert self.ask(b"< " + mode + b" >") == b"< ok >"
        return self

    def close(self) -> None:
        self.sock.close()


def pad(text: bytes) -> bytes:
    """A raw-mode frame line as the server pads it: spaces before '>' to a multiple of 64."""
    size = -(-len(text) // 64) * 64
    return text[:-1] + b" " * (size - len(text)) + b">"
