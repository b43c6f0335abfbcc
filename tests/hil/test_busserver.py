"""The bus server, tested with python-can's own socketcand client (and raw sockets for abuse)."""

from __future__ import annotations

import itertools
import logging
import socket
import sys
import time
from collections.abc import Iterator

import can
import pytest
from waiting import wait_until

from espsim.hil.bus.canbits import frame_bits
from espsim.hil.bus.server import BusServer
from espsim.hil.loop.lockstep import virtual_buses


@pytest.fixture
def server() -> Iterator[BusServer]:
    with BusServer(port=0) as srv:
        yield srv


def _client(srv: BusServer, channel: str = "vcan0") -> can.BusABC:
    return can.Bus(interface="socketcand", channel=channel, host="127.0.0.1", port=srv.port)


def _raw(srv: BusServer) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", srv.port), timeout=2.0)
    assert sock.recv(64) == b"< hi >"
    return sock


def _handshake(sock: socket.socket, channel: str = "vcan0") -> None:
    sock.sendall(f"< open {channel} >".encode())
    assert sock.recv(64) == b"< ok >"
    sock.sendall(b"< rawmode >")
    assert sock.recv(64) == b"< ok >"


def test_frames_between_python_can_clients(
    server: BusServer, caplog: pytest.LogCaptureFixture
) -> None:
    a, b = _client(server), _client(server)
    try:
        sent = [
            can.Message(arbitration_id=0x0B0, data=bytes(range(8)), is_extended_id=False),
            can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False),
            can.Message(arbitration_id=0x12345678, data=b"\xff", is_extended_id=True),
            can.Message(arbitration_id=0x001, data=b"\x00\x0a", is_extended_id=False),
        ]
        for msg in sent:
            a.send(msg)
        got = [b.recv(2.0) for _ in sent]
        assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in got] == [  # type: ignore[union-attr]
            (m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in sent
        ]
        assert a.recv(0.2) is None, "no echo to the sender"
        assert all(abs(m.timestamp - time.time()) < 5 for m in got)  # type: ignore[union-attr]
    finally:
        a.shutdown()
        b.shutdown()
    stats = server.stats()["channels"]["vcan0"]
    assert (stats["frames_in"], stats["frames_out"]) == (4, 4)
    assert "incomplete" not in caplog.text


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_TIMESTAMPNS is Linux's")
@pytest.mark.realtime
def test_a_frame_is_timestamped_when_it_arrived_not_when_the_server_read_it(
    server: BusServer,
) -> None:
    """The server is kept from reading for 0.3 s (its lock held, as by a long stall): the frame
    still carries the time it was sent, from the kernel, not the time it was read."""
    a, b = _client(server), _client(server)
    try:
        with server._lock:  # the serving thread waits here before reading any socket
            sent_at = time.time()
            a.send(can.Message(arbitration_id=0x0C0, data=b"\x01", is_extended_id=False))
            time.sleep(0.3)
        read_at = time.time()
        msg = b.recv(2.0)
        assert msg is not None
        assert sent_at - 0.005 <= msg.timestamp < sent_at + 0.05
        assert msg.timestamp < read_at - 0.2
    finally:
        a.shutdown()
        b.shutdown()


def test_many_frames_are_never_cut_for_the_client(
    server: BusServer, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING, logger="can.interfaces.socketcand.socketcand")
    a, b = _client(server), _client(server)
    try:
        for i in range(3000):
            a.send(
                can.Message(
                    arbitration_id=0x100 + i % 64,
                    data=bytes([i % 256] * (i % 9)),
                    is_extended_id=False,
                )
            )
        got = []
        while len(got) < 3000 and (msg := b.recv(2.0)) is not None:
            got.append(msg)
    finally:
        a.shutdown()
        b.shutdown()
    assert len(got) == 3000
    assert [len(m.data) for m in got] == [i % 9 for i in range(3000)]
    assert "incomplete message" not in caplog.text


def test_channels_are_separate_buses(server: BusServer) -> None:
    a, b, c = _client(server, "one"), _client(server, "one"), _client(server, "two")
    try:
        a.send(can.Message(arbitration_id=0x10, data=b"\x01", is_extended_id=False))
        assert b.recv(2.0) is not None
        assert c.recv(0.3) is None
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_no_frame_before_rawmode_is_acknowledged(server: BusServer) -> None:
    sender = _client(server)
    sock = _raw(server)
    try:
        sock.sendall(b"< open vcan0 >")
        assert sock.recv(64) == b"< ok >"
        sender.send(can.Message(arbitration_id=0x10, data=b"\x01", is_extended_id=False))
        wait_until(
            lambda: server.stats()["channels"].get("vcan0", {}).get("frames_in") == 1,
            2.0,
            "the server took the frame",
        )
        sock.sendall(b"< rawmode >")
        assert sock.recv(64) == b"< ok >"  # alone: the earlier frame was not queued for it
        sender.send(can.Message(arbitration_id=0x11, data=b"\x02", is_extended_id=False))
        line = sock.recv(256)
        assert line.startswith(b"< frame 011 ")
        assert len(line) % 64 == 0  # padded: python-can's 1024-byte reads never cut a frame
    finally:
        sock.close()
        sender.shutdown()


@pytest.mark.parametrize(
    ("garbage", "reply"),
    [
        (b"hello world\n", b""),
        (b"< send 12 >", b"< error syntax error in send command >"),
        (b"< send 7FF 9 1 2 3 4 5 6 7 8 9 >", b"< error syntax error in send command >"),
        (b"< send 800 1 0 >", b"< error syntax error in send command >"),
        (b"< frobnicate >", b"< error unknown command >"),
        (b"<" + b"x" * 9000, b"< error command too long >"),
    ],
)
def test_a_client_sending_garbage_is_answered_and_kept_others_unaffected(
    server: BusServer, garbage: bytes, reply: bytes
) -> None:
    a, b = _client(server), _client(server)
    bad = _raw(server)
    try:
        _handshake(bad)
        bad.sendall(garbage + b"< echo >")
        got = b""
        while not got.endswith(b"< echo >"):
            got += bad.recv(256)
        assert got == reply + b"< echo >"  # answered, and the session goes on
        assert not server.dropped_clients
        a.send(can.Message(arbitration_id=0x20, data=b"\x05", is_extended_id=False))
        msg = b.recv(2.0)
        assert msg is not None and msg.arbitration_id == 0x20
        line = bad.recv(256)
        assert line.startswith(b"< frame 020 ")
    finally:
        bad.close()
        a.shutdown()
        b.shutdown()


def test_disconnect_mid_frame(server: BusServer) -> None:
    b = _client(server)
    half = _raw(server)
    try:
        _handshake(half)
        half.sendall(b"< send 123 2 1")  # and then gone
        half.close()
        deadline = time.time() + 2.0
        while not server.dropped_clients and time.time() < deadline:
            time.sleep(0.01)
        assert server.dropped_clients[0]["reason"] == "disconnected mid-command"
        assert b.recv(0.3) is None  # the half frame went nowhere
        assert len(server.clients) == 1
    finally:
        b.shutdown()


@pytest.mark.realtime
def test_a_stalled_client_is_dropped_others_get_everything() -> None:
    with BusServer(port=0, max_backlog=256 * 1024) as srv:
        a, b = _client(srv), _client(srv)
        stalled = _raw(srv)
        try:
            _handshake(stalled)
            payload = can.Message(arbitration_id=0x30, data=bytes(8), is_extended_id=False)
            n = 80_000  # 5 MB of frame lines: more than the kernel buffers hold
            received = 0
            for i in range(n):  # the stalled client never reads
                a.send(payload)
                if i % 200 == 0:
                    while b.recv(0.0) is not None:
                        received += 1
            while received < n and b.recv(2.0) is not None:
                received += 1
            assert received == n  # the reader that keeps up gets everything
            assert any("stalled" in d["reason"] for d in srv.dropped_clients)
            assert len(srv.clients) == 2
        finally:
            stalled.close()
            a.shutdown()
            b.shutdown()


def test_binding_another_address_warns(caplog: pytest.LogCaptureFixture) -> None:
    with BusServer(host="127.0.0.2", port=0) as srv:
        assert srv.host == "127.0.0.2"
    assert "reachable from other hosts" in caplog.text


@pytest.mark.realtime
def test_bus_model_times_arbitration_and_load() -> None:
    """End to end through the server; the model itself on a stepped clock: test_bus_wire.py."""
    bitrate = 500_000
    with BusServer(port=0, bitrate=bitrate) as srv:
        b = _client(srv)
        raw = _raw(srv)
        try:
            _handshake(raw)
            ids = [0x300, 0x100, 0x200, 0x050]
            # one write: all four wait for the bus together, the lowest ID wins each time
            raw.sendall(b"".join(f"< send {i:03X} 8 0 0 0 0 0 0 0 0 >".encode() for i in ids))
            got = [b.recv(2.0) for _ in ids]
            order = [m.arbitration_id for m in got]  # type: ignore[union-attr]
            assert order == sorted(ids)
            gaps = [y.timestamp - x.timestamp for x, y in itertools.pairwise(got)]  # type: ignore[union-attr]
            for gap, msg in zip(gaps, got[1:], strict=True):
                bits = frame_bits(msg.arbitration_id, bytes(msg.data))  # type: ignore[union-attr]
                assert gap == pytest.approx(bits / bitrate, abs=2e-6)
            load = srv.stats()["channels"]["vcan0"]["bus_load"]
            # back to back from the first to the last (epoch times: microsecond rounding)
            assert load == pytest.approx(1.0, rel=1e-3)
        finally:
            raw.close()
            b.shutdown()


def test_injected_error_frame_and_retransmission() -> None:
    with BusServer(port=0, bitrate=500_000) as srv:
        a, b = _client(srv), _client(srv)
        try:
            srv.inject_errors("vcan0", 1)
            a.send(can.Message(arbitration_id=0x0C0, data=b"\x01\x02", is_extended_id=False))
            first, second = b.recv(2.0), b.recv(2.0)
            assert first is not None and first.is_error_frame
            assert second is not None and second.arbitration_id == 0x0C0  # sent again
            assert srv.stats()["channels"]["vcan0"]["error_frames"] == 1
        finally:
            a.shutdown()
            b.shutdown()


def test_espsim_opens_socketcand_buses_with_nagle_off(server: BusServer) -> None:
    """python-can's tcp_tune (TCP_NODELAY): without it a second frame sent at once waits for
    the server's ACK. On for espsim's buses unless the user says otherwise."""
    import argparse

    from espsim.hil.bus.opening import low_latency, open_bus

    assert low_latency({"interface": "socketcand", "host": "h"})["tcp_tune"] is True
    assert low_latency({"interface": "socketcand", "tcp_tune": False})["tcp_tune"] is False
    assert "tcp_tune" not in low_latency({"interface": "virtual", "channel": "x"})
    for given, nodelay in (({}, 1), ({"tcp_tune": False}, 0)):
        args = argparse.Namespace(
            interface="socketcand",
            channel="vcan0",
            bus_kwargs={"host": "127.0.0.1", "port": server.port, **given},
        )
        bus = open_bus(args)
        try:
            sock = bus._SocketCanDaemonBus__socket  # type: ignore[attr-defined]
            assert bool(sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY)) is bool(nodelay)
        finally:
            bus.shutdown()


@pytest.mark.skipif(not hasattr(socket, "TCP_CORK"), reason="TCP_CORK is Linux's")
@pytest.mark.realtime
def test_frames_sent_in_one_write_arrive_together(server: BusServer) -> None:
    """OneWrite (espsim.hil.bus.opening) holds the first frame back until the block ends (the
    real-time loops use it for each poll): the server then wakes once and both frames carry
    one time."""
    from espsim.hil.bus.opening import OneWrite

    a, b = _client(server), _client(server)
    try:
        batch = OneWrite(a)
        assert batch.active
        batch.begin()
        a.send(can.Message(arbitration_id=0x090, data=b"\x01", is_extended_id=False))
        time.sleep(0.05)
        a.send(can.Message(arbitration_id=0x1A0, data=b"\x02", is_extended_id=False))
        assert b.recv(0.02) is None  # held back while the block is open
        batch.end()
        first, second = b.recv(2.0), b.recv(2.0)
        assert first is not None and second is not None
        assert (first.arbitration_id, second.arbitration_id) == (0x090, 0x1A0)
        assert abs(second.timestamp - first.timestamp) < 0.005  # not 50 ms apart
    finally:
        a.shutdown()
        b.shutdown()
    batch.begin()  # its socket is closed now: no error from here, the bus reports it
    batch.end()
    with virtual_buses(1) as (bus,):
        other = OneWrite(bus)
        assert not other.active
        other.begin()
        other.end()  # no-ops
