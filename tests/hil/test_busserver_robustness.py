"""No client can stop the bus server: bad lines with the bus model on, random byte streams cut
anywhere, accept errors when file descriptors run out."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import textwrap
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from socketcand_peer import Peer

from espsim.hil.bus import bcm, protocol
from espsim.hil.bus.server import BusServer


@pytest.mark.parametrize("bitrate", [None, 500_000])
def test_a_negative_id_is_answered_and_the_server_serves_on(bitrate: int | None) -> None:
    """``< send -1 0 >`` once raised OverflowError in the frame-length code (bus model on) and
    ended the server thread; without the model it went out as ``< frame -0000001 … >``."""
    with BusServer(port=0, bitrate=bitrate) as srv:
        bad = Peer(srv.port).opened(mode=b"rawmode")
        rx = Peer(srv.port).opened(mode=b"rawmode")
        try:
            for line in (b"< send -1 0 >", b"< send -0 0 >", b"< send 123 -1 >"):
                assert bad.ask(line) == b"< error syntax error in send command >"
            bad.send(b"< send 0A0 1 7 >")
            assert rx.words().startswith(b"< frame 0A0 ")
            late = Peer(srv.port)  # a new client still gets its < hi >
            late.close()
            assert srv._thread is not None and srv._thread.is_alive()
        finally:
            bad.close()
            rx.close()


def test_a_failing_client_is_dropped_and_the_server_serves_on(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A bug a client's input finds (here: made to happen) drops that client only."""
    with BusServer(port=0) as srv:
        rx = Peer(srv.port).opened(mode=b"rawmode")
        bad = Peer(srv.port).opened()

        def broken(*args: object) -> None:
            raise RuntimeError("bug")

        monkeypatch.setattr(bcm.Bcm, "set_filter", broken)
        bad.send(b"< subscribe 0 0 123 >")
        assert bad.sock.recv(64) == b""  # dropped
        tx = Peer(srv.port).opened(mode=b"rawmode")
        tx.send(b"< send 0A0 0 >")
        assert rx.words().startswith(b"< frame 0A0 ")
        assert "server error" in srv.stats()["dropped_clients"][0]["reason"]
        assert srv.stats()["server_errors"] == 1
        for p in (rx, bad, tx):
            p.close()


ACCEPT_ERRORS = textwrap.dedent(
    """
    import json, resource, socket, sys, time
    from espsim.hil.bus.server import BusServer

    with BusServer(port=0) as srv:
        socks = [socket.socket() for _ in range(3)]
        highest = max(s.fileno() for s in socks)
        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        resource.setrlimit(resource.RLIMIT_NOFILE, (highest + 1, hard))  # no fd left to accept
        for s in socks:
            s.connect(("127.0.0.1", srv.port))
        time.sleep(1.0)
        errors = srv.stats()["accept_errors"]
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))
        socks[0].settimeout(5.0)
        hi = socks[0].recv(64).decode()
        print(json.dumps({"errors": errors, "hi": hi}))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_NOFILE semantics")
def test_accept_errors_back_off_instead_of_spinning() -> None:
    """Out of file descriptors, each accept fails (EMFILE) while connections wait: the listener
    rests (50 ms doubling to 1 s) and serves them once descriptors are back. A spinning loop
    fails hundreds of thousands of times a second."""
    out = subprocess.run(
        [sys.executable, "-c", ACCEPT_ERRORS], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert 1 <= result["errors"] <= 10  # 50+100+200+400 ms: 5 tries in the second
    assert result["hi"] == "< hi >"


COMMANDS = [
    b"< open vcan0 >",
    b"< open vcan1 >",
    b"< rawmode >",
    b"< bcmmode >",
    b"< controlmode >",
    b"< isotpmode >",
    b"< statistics 1 >",
    b"< send -1 0 >",
    b"< send 7FF 8 1 2 3 4 5 6 7 8 >",
    b"< send 80000000 0 >",
    b"< send 1FFFFFFF 1 ff >",
    b"< add 0 1000 123 1 1 >",
    b"< add 0 1 7FF 0 >",
    b"< update 123 2 1 2 >",
    b"< delete 123 >",
    b"< subscribe 0 0 123 >",
    b"< filter 0 10 123 1 ff >",
    b"< muxfilter 0 0 123 2 FF 0 0 0 0 0 0 0 1 FF FF FF FF FF FF FF >",
    b"< unsubscribe 123 >",
    b"< echo >",
    b"< vcan0 B 1 2 3 4 5 6 7 8 >",
]
streams = st.lists(
    st.sampled_from(COMMANDS) | st.binary(max_size=40) | st.just(b"<" + b"x" * 9000),
    max_size=12,
).map(b"".join)


@pytest.fixture(scope="module", params=[None, 500_000], ids=["plain", "bus-model"])
def shared_server(request: pytest.FixtureRequest) -> Iterator[BusServer]:
    with BusServer(port=0, bitrate=request.param) as srv:
        yield srv


@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(stream=streams, data=st.data())
def test_random_streams_cut_anywhere_never_stop_the_server(
    shared_server: BusServer, stream: bytes, data: st.DataObject
) -> None:
    """Any bytes, written in pieces cut at random points, by a client that then leaves: the
    server thread lives, two other clients on the channel keep exchanging frames, and what
    the server keeps per client stays bounded."""
    srv = shared_server
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=5)))
    rx = Peer(srv.port).opened(mode=b"rawmode")
    tx = Peer(srv.port).opened(mode=b"rawmode")
    wild = socket.create_connection(("127.0.0.1", srv.port), timeout=2.0)
    try:
        for start, end in zip([0, *cuts], [*cuts, len(stream)], strict=True):
            wild.sendall(stream[start:end])
        tx.drain()
        with srv._lock:
            for client in srv._clients.values():
                assert len(client.inbuf) <= protocol.MAX_COMMAND + 65536
                jobs = client.bcm
                assert jobs is None or len(jobs.jobs) + len(jobs.filters) <= bcm.MAX_JOBS
                assert client.queued <= 10_000
        wild.close()
        tx.send(b"< send 5A5 1 5A >")
        line = rx.words()
        while not line.startswith(b"< frame 5A5 "):  # the wild client's frames come first
            line = rx.words()
        assert srv._thread is not None and srv._thread.is_alive()
        assert srv.failures == 0  # nothing raised, not even caught
    finally:
        wild.close()
        rx.close()
        tx.close()
