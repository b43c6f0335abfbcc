"""No client can stop the bus server: bad lines with the bus model on, random byte streams cut
anywhere, accept errors when file descriptors run out."""

from __future__ import annotations

import contextlib
import json
import random
import socket
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator

import fuzz_frames
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from socketcand_peer import Peer

from espsim.hil.bus import bcm, protocol
from espsim.hil.bus.server import BusServer
from espsim.hil.bus.session import Client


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


# -- fuzzing in process: ≥ 100 000 frames through the server's parser, sessions and wire ------
def _id_word(rng: random.Random) -> bytes:
    """An ID word as a client might write it: mostly valid, sometimes not."""
    pick = rng.random()
    if pick < 0.5:
        return b"%03X" % rng.getrandbits(11)
    if pick < 0.7:  # extended: exactly 8 digits, bit 31 (the EFF flag) sometimes set
        return b"%08X" % (rng.getrandbits(29) | (protocol.EFF_FLAG if rng.random() < 0.2 else 0))
    if pick < 0.85:  # any length 1..10, any hex value (too big for its kind, often)
        return b"%X" % rng.getrandbits(40)
    return rng.choice([b"-1", b"G00", b"", b"0x7FF", b"7ff\x00", b"1" * 40])


def _send_line(rng: random.Random) -> bytes:
    """``< send ID DLC B… >`` with a DLC of 0..15 (or not a number) and 0..16 data words."""
    dlc = rng.randint(0, 15)
    count = dlc if rng.random() < 0.7 else rng.randint(0, 16)
    dlc_word = b"%d" % dlc if rng.random() < 0.95 else rng.choice([b"-1", b"8.0", b"x", b"08"])
    words = [b"%02X" % rng.getrandbits(8) if rng.random() < 0.97 else b"1FF" for _ in range(count)]
    return b"< send " + b" ".join([_id_word(rng), dlc_word, *words]) + b" >"


def _noise(rng: random.Random, brackets: bool) -> bytes:
    """Random bytes between commands; without ``<`` and ``>`` unless ``brackets``."""
    data = rng.randbytes(rng.randint(0, 24))
    return data if brackets else data.replace(b"<", b"").replace(b">", b"")


class _FuzzPeers:
    """A BusServer that is never started: clients on socket pairs, fed by calling its parser,
    its timers and its wire model directly (what one round of its loop does), so a bug raises
    here instead of being caught and counted by the loop."""

    def __init__(self, bitrate: int | None) -> None:
        self.srv = BusServer(port=0, bitrate=bitrate)
        self.peers: list[socket.socket] = []
        self.lines = 0
        """Frame lines the raw receiver was sent."""
        self.tail = b""

    def client(self, mode: protocol.Mode) -> Client:
        ours, theirs = socket.socketpair()
        ours.setblocking(False)
        theirs.setblocking(False)
        self.peers.append(theirs)
        number = len(self.peers)
        client = Client(ours, ("fuzz", number), number)
        self.srv._clients[number] = client
        self.srv._command(client, [b"open", b"vcan0"], 0.0)
        if mode != "bcm":
            self.srv._command(client, [b"rawmode" if mode == "raw" else b"controlmode"], 0.0)
        client.hold_until = 0.0  # no python-can handshake to wait for (session.RAW_SETTLE_S)
        return client

    def feed(self, client: Client, data: bytes, now: float) -> None:
        srv = self.srv
        if client.number in srv._clients:
            client.inbuf += data
            srv._parse(client, now)
        srv._run_timers(now)
        if srv._models:
            srv._advance_models(now)
        for each in list(srv._clients.values()):
            srv._flush(each)
        self.drain()

    def drain(self) -> None:
        """Read what the server wrote; count and check the raw receiver's frame lines."""
        for i, peer in enumerate(self.peers):
            chunks = []
            with contextlib.suppress(BlockingIOError, ConnectionError):
                while chunk := peer.recv(1 << 20):
                    chunks.append(chunk)
            if i == 0:  # the raw receiver
                self.tail = self._frames(self.tail + b"".join(chunks))

    def _frames(self, text: bytes) -> bytes:
        pos = 0
        while True:
            words, pos2 = protocol.next_command(text, pos)
            if words is None:
                return text[pos:]
            pos = pos2
            if words[0] == b"frame":  # < frame ID SEC.USEC B… >: a frame the server accepted
                ident, _ = protocol.parse_id(words[1])
                assert len(words) - 3 <= 8 and ident >= 0
                self.lines += 1

    def close(self) -> None:
        self.srv.close()
        for peer in self.peers:
            peer.close()


@pytest.mark.fuzz
@pytest.mark.parametrize("bitrate", [None, 500_000], ids=["plain", "bus-model"])
def test_fuzz_send_lines_are_each_either_delivered_or_answered(bitrate: int | None) -> None:
    """Random ``send`` lines (IDs of any length and value, DLC 0..15, too few or too many
    bytes) between noise without brackets, cut into random pieces: every line is either a
    frame the other clients get or one ``< error … >`` (frames in + errors = lines sent), and
    nothing raises. 200 examples x 250 lines per bus kind: 100 000 lines in all."""
    tally = {"lines": 0, "accepted": 0}

    @fuzz_frames.FUZZ_SETTINGS
    @given(seed=fuzz_frames.seeds)
    def run(seed: int) -> None:
        rng = random.Random(seed)
        peers = _FuzzPeers(bitrate)
        try:
            rx, tx = peers.client("raw"), peers.client("raw")
            lines = [_send_line(rng) for _ in range(fuzz_frames.BATCH // 2)]
            stream = b"".join(_noise(rng, brackets=False) + line for line in lines)
            now = 1.0
            pos = 0
            while pos < len(stream):
                step = rng.randint(1, 400)
                peers.feed(tx, stream[pos : pos + step], now)
                pos += step
                now += 0.001
            peers.feed(tx, b"", now + 1.0)  # the wire model: everything delivered by now
            accepted = peers.srv.channels["vcan0"].frames_in
            assert accepted + tx.errors == len(lines)
            assert peers.lines == accepted == rx.frames_out
            assert tx.tx_dropped == 0 and tx.queued == 0
            tally["lines"] += len(lines)
            tally["accepted"] += accepted
        finally:
            peers.close()

    start = time.perf_counter()
    run()
    wall = time.perf_counter() - start
    print(f"\nfuzz bus server ({bitrate}): {tally} in {wall:.1f} s")
    assert tally["lines"] >= fuzz_frames.FRAMES_PER_PATH // 2  # per bus kind
    assert 0 < tally["accepted"] < tally["lines"]


WILD = [c for c in COMMANDS if not c.startswith((b"< send", b"< add 0 1 "))]
"""Every other command; not the 1 µs cyclic job (a million frames a second of simulated time,
the same frame: the streams above cover it, here it would only cost time)."""


@pytest.mark.fuzz
@pytest.mark.parametrize("bitrate", [None, 500_000], ids=["plain", "bus-model"])
def test_fuzz_any_stream_in_any_mode_never_raises_and_stays_bounded(bitrate: int | None) -> None:
    """Send lines mixed with every other command (mode switches, BCM jobs and filters,
    statistics), noise with brackets and over-long commands, in random pieces from three
    clients: the parser, sessions, timers and wire model never raise, and per-client buffers,
    jobs and queues stay within their limits. 100 examples x 250 pieces per bus kind."""
    tally = {"frames": 0, "bytes": 0}

    @settings(fuzz_frames.FUZZ_SETTINGS, max_examples=fuzz_frames.EXAMPLES // 2)
    @given(seed=fuzz_frames.seeds)
    def run(seed: int) -> None:
        rng = random.Random(seed)
        peers = _FuzzPeers(bitrate)
        try:
            clients = [peers.client("raw"), peers.client("bcm"), peers.client("control")]
            now = 1.0
            for _ in range(fuzz_frames.BATCH // 2):
                pick = rng.random()
                if pick < 0.6:
                    piece = _send_line(rng)
                    tally["frames"] += 1
                elif pick < 0.85:
                    piece = rng.choice(WILD)
                elif pick < 0.98:
                    piece = _noise(rng, brackets=True)
                else:
                    piece = b"<" + rng.randbytes(protocol.MAX_COMMAND + rng.randint(-5, 5))
                cut = rng.randint(0, len(piece))
                who = rng.choice(clients)
                peers.feed(who, piece[:cut], now)
                peers.feed(who, piece[cut:], now)
                now += rng.choice([0.0, 0.0001, 0.001, 0.01])
                tally["bytes"] += len(piece)
            peers.feed(clients[0], b"", now + 1.0)
            for client in peers.srv._clients.values():
                assert len(client.inbuf) <= protocol.MAX_COMMAND + 65536
                jobs = client.bcm
                assert jobs is None or len(jobs.jobs) + len(jobs.filters) <= bcm.MAX_JOBS
                assert client.queued <= 10_000
            assert peers.srv.failures == 0
        finally:
            peers.close()

    start = time.perf_counter()
    run()
    wall = time.perf_counter() - start
    print(f"\nfuzz bus server wild ({bitrate}): {tally} in {wall:.1f} s")
    assert tally["frames"] >= fuzz_frames.FRAMES_PER_PATH // 8
