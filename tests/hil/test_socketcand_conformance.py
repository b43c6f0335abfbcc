"""The bus server against the socketcand protocol (linux-can/socketcand doc/protocol.md and,
where it is silent, the daemon's state_*.c), driven through plain sockets: one test per command
and mode, with the exact replies. Timers (cyclic sends, throttles, statistics) run on a clock
the test steps (``BusServer(clock=...)``, then ``wake()``)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from socketcand_peer import T0, Clock, Peer, pad
from waiting import wait_until

from espsim.hil.bus.server import BusServer


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def server(clock: Clock) -> Iterator[BusServer]:
    with BusServer(port=0, clock=clock) as srv:
        yield srv


@pytest.fixture
def peers(server: BusServer) -> Iterator[list[Peer]]:
    made: list[Peer] = []
    yield made
    for p in made:
        p.close()


def _peer(server: BusServer, peers: list[Peer]) -> Peer:
    p = Peer(server.port)
    peers.append(p)
    return p


def _step(server: BusServer, clock: Clock, to: float, probe: Peer) -> None:
    """Set the clock to ``to`` and let the loop run its timers. The probe's echo round trips
    prove its earlier commands were carried out first and the timers have run after."""
    probe.sync()
    clock.t = to
    server.wake()
    probe.sync()


# -- mode NO_BUS ---------------------------------------------------------------------------------
def test_hi_then_open_answers_ok_and_bcm_is_the_default(
    server: BusServer, peers: list[Peer]
) -> None:
    a = _peer(server, peers)
    assert a.ask(b"< open vcan0 >") == b"< ok >"
    assert server.stats()["clients"][0]["mode"] == "bcm"


def test_bus_set_up_before_open_is_answered_as_the_daemon_does(
    server: BusServer, peers: list[Peer]
) -> None:
    a = _peer(server, peers)
    assert a.ask(b"< vcan0 B 500000 875 0 0 0 0 1 0 >") == b"< ok >"
    assert a.ask(b"< vcan0 C 0 0 0 >") == b"< ok >"
    assert a.ask(b"< vcan0 B 500000 >") == b"< error configuring interface vcan0 >"
    assert a.ask(b"< vcan0 Z 1 >") == b"< configuration operation not supported Z >"
    assert a.ask(b"< open vcan0 >") == b"< ok >"  # the session went on


def test_unknown_commands_before_open(server: BusServer, peers: list[Peer]) -> None:
    a = _peer(server, peers)
    assert a.ask(b"< rawmode >") == b"< error unknown command >"
    assert a.ask(b"< send 123 0 >") == b"< error unknown command >"
    assert a.ask(b"< open " + b"n" * 65 + b" >") == b"< error could not open bus >"
    assert a.ask(b"< echo >") == b"< echo >"


# -- mode RAW ------------------------------------------------------------------------------------
def test_raw_mode_frames_with_an_unpadded_an_8_digit_and_a_bit_31_id(
    server: BusServer, peers: list[Peer], clock: Clock
) -> None:
    tx, rx = _peer(server, peers).opened(mode=b"rawmode"), _peer(server, peers)
    rx.opened(mode=b"rawmode")
    tx.send(
        b"< send b0 2 1 AB >< send 00000123 0 >< send 80000456 1 ff >< send 5 8 1 2 3 4 5 6 7 8 >"
    )
    assert rx.line() == pad(b"< frame 0B0 1000000.000000 01AB >")
    assert rx.line() == pad(b"< frame 00000123 1000000.000000  >")
    assert rx.line() == pad(b"< frame 00000456 1000000.000000 FF >")
    assert rx.line() == pad(b"< frame 005 1000000.000000 0102030405060708 >")
    tx.sync()  # nothing back to the sender


def test_raw_mode_send_errors_and_unknown_commands_keep_the_session(
    server: BusServer, peers: list[Peer]
) -> None:
    a = _peer(server, peers).opened(mode=b"rawmode")
    assert a.ask(b"< send -1 0 >") == b"< error syntax error in send command >"
    assert a.ask(b"< send 123 A 1 2 3 4 5 6 7 8 9 10 >") == (
        b"< error syntax error in send command >"
    )
    assert a.ask(b"< frobnicate >") == b"< error unknown command >"
    assert a.ask(b"< rawmode >") == b"< error unknown command >"  # already raw
    assert a.ask(b"< isotpmode >") == b"< error unknown command >"  # ISO-TP: not implemented
    a.sync()
    assert server.stats()["clients"][0]["errors"] == 5


def test_garbage_before_a_command_is_skipped(server: BusServer, peers: list[Peer]) -> None:
    a = _peer(server, peers)
    a.send(b"\x00\xffjunk\r\n< open vcan0 >trailing")
    assert a.line() == b"< ok >"
    a.sync()


def test_a_long_command_split_across_reads_is_one_command(
    server: BusServer, peers: list[Peer]
) -> None:
    """A send of 300 bytes (spaces inside, as sscanf allows) in two writes, read apart."""
    tx, rx = _peer(server, peers).opened(mode=b"rawmode"), _peer(server, peers)
    rx.opened(mode=b"rawmode")
    command = b"< send 123 1 5" + b" " * 300 + b">"
    tx.send(command[:200])
    sender = server.clients[0]
    wait_until(lambda: len(sender.inbuf) == 200, 2.0, "the server read the first part")
    tx.send(command[200:])
    assert rx.words() == b"< frame 123 1000000.000000 05 >"


def test_switching_modes(server: BusServer, peers: list[Peer]) -> None:
    a = _peer(server, peers).opened()
    assert a.ask(b"< rawmode >") == b"< ok >"
    assert a.ask(b"< bcmmode >") == b"< ok >"
    assert a.ask(b"< controlmode >") == b"< ok >"
    assert a.ask(b"< rawmode >") == b"< ok >"


# -- mode BCM ------------------------------------------------------------------------------------
def test_bcm_send_and_subscribe(server: BusServer, peers: list[Peer]) -> None:
    bcm, raw = _peer(server, peers).opened(), _peer(server, peers).opened(mode=b"rawmode")
    bcm.send(b"< send 1AAAAAAA 2 1 F1 >")
    assert raw.line() == pad(b"< frame 1AAAAAAA 1000000.000000 01F1 >")
    bcm.send(b"< subscribe 0 0 123 >")
    bcm.sync()
    raw.send(b"< send 124 1 1 >< send 123 2 11 22 >< send 123 0 >")
    assert bcm.line() == b"< frame 123 1000000.000000 11 22  >"  # the daemon's BCM line
    assert bcm.line() == b"< frame 123 1000000.000000  >"
    bcm.send(b"< unsubscribe 123 >")
    bcm.sync()
    raw.send(b"< send 123 1 33 >")
    raw.sync()
    bcm.sync()  # nothing arrived before the echo


def test_bcm_frames_are_not_sent_to_a_bcm_client_without_a_subscription(
    server: BusServer, peers: list[Peer]
) -> None:
    bcm, raw = _peer(server, peers).opened(), _peer(server, peers).opened(mode=b"rawmode")
    raw.send(b"< send 123 1 1 >")
    raw.sync()
    bcm.sync()


def test_bcm_add_sends_at_once_and_then_at_its_interval(
    server: BusServer, peers: list[Peer], clock: Clock
) -> None:
    bcm, raw = _peer(server, peers).opened(), _peer(server, peers).opened(mode=b"rawmode")
    bcm.send(b"< add 0 100000 123 2 11 22 >")  # every 100 ms
    assert raw.line() == pad(b"< frame 123 1000000.000000 1122 >")
    _step(server, clock, T0 + 0.35, bcm)
    assert [raw.words() for _ in range(3)] == [
        b"< frame 123 1000000.100000 1122 >",
        b"< frame 123 1000000.200000 1122 >",
        b"< frame 123 1000000.300000 1122 >",
    ]
    bcm.send(b"< update 123 1 33 >")  # new data, the same timer
    _step(server, clock, T0 + 0.45, bcm)
    assert raw.words() == b"< frame 123 1000000.400000 33 >"
    bcm.send(b"< add 1 0 00000123 0 >")  # an extended ID: another job, every second
    assert raw.words() == b"< frame 00000123 1000000.450000 >"
    bcm.send(b"< delete 123 >")
    _step(server, clock, T0 + 1.2, bcm)
    raw.sync()
    _step(server, clock, T0 + 1.5, bcm)
    assert raw.words() == b"< frame 00000123 1000001.450000 >"  # only the extended job is left
    raw.sync()


def test_bcm_jobs_end_when_the_client_leaves_bcm_mode(
    server: BusServer, peers: list[Peer], clock: Clock
) -> None:
    bcm, raw = _peer(server, peers).opened(), _peer(server, peers).opened(mode=b"rawmode")
    bcm.send(b"< add 0 100000 321 0 >")
    assert raw.words() == b"< frame 321 1000000.000000 >"
    assert bcm.ask(b"< rawmode >") == b"< ok >"
    _step(server, clock, T0 + 0.5, bcm)
    raw.sync()


def test_bcm_filter_passes_content_changes_only(server: BusServer, peers: list[Peer]) -> None:
    bcm, raw = _peer(server, peers).opened(), _peer(server, peers).opened(mode=b"rawmode")
    bcm.send(b"< filter 0 0 123 1 F0 >")  # a change in the high nibble of byte 0
    bcm.sync()
    raw.send(
        b"< send 123 2 10 00 >"  # first: passes
        b"< send 123 2 11 FF >"  # masked bits the same: no
        b"< send 123 2 21 FF >"  # changed: passes
        b"< send 123 2 21 00 >"  # no
    )
    raw.sync()
    assert bcm.line() == b"< frame 123 1000000.000000 10 00  >"
    assert bcm.line() == b"< frame 123 1000000.000000 21 FF  >"
    bcm.sync()


def test_bcm_muxfilter_per_multiplex_value(server: BusServer, peers: list[Peer]) -> None:
    bcm, raw = _peer(server, peers).opened(), _peer(server, peers).opened(mode=b"rawmode")
    bcm.send(
        b"< muxfilter 0 0 123 3 FF 00 00 00 00 00 00 00 "
        b"33 FF 00 00 00 00 00 00 56 00 FF 00 00 00 00 00 >"
    )
    bcm.sync()
    raw.send(
        b"< send 123 3 33 01 02 >"  # mux 33 first: passes
        b"< send 123 3 56 01 02 >"  # mux 56 first: passes
        b"< send 123 3 33 01 09 >"  # mux 33, byte 2 not in its mask: no
        b"< send 123 3 56 01 09 >"  # mux 56, byte 2 in its mask: passes
        b"< send 123 3 44 01 02 >"  # no such mux value: no
    )
    raw.sync()
    assert bcm.line() == b"< frame 123 1000000.000000 33 01 02  >"
    assert bcm.line() == b"< frame 123 1000000.000000 56 01 02  >"
    assert bcm.line() == b"< frame 123 1000000.000000 56 01 09  >"
    bcm.sync()


def test_bcm_subscribe_throttled_sends_the_latest_at_the_end_of_the_period(
    server: BusServer, peers: list[Peer], clock: Clock
) -> None:
    bcm, raw = _peer(server, peers).opened(), _peer(server, peers).opened(mode=b"rawmode")
    bcm.send(b"< subscribe 1 0 123 >")  # at most one a second
    bcm.sync()
    raw.send(b"< send 123 1 01 >")
    assert bcm.line() == b"< frame 123 1000000.000000 01  >"
    clock.t = T0 + 0.2
    raw.send(b"< send 123 1 02 >< send 123 1 03 >")
    raw.sync()
    bcm.sync()  # held back
    _step(server, clock, T0 + 1.0, raw)
    assert bcm.line() == b"< frame 123 1000000.200000 03  >"


def test_bcm_filter_with_a_content_mask_and_a_throttle(
    server: BusServer, peers: list[Peer], clock: Clock
) -> None:
    bcm, raw = _peer(server, peers).opened(), _peer(server, peers).opened(mode=b"rawmode")
    bcm.send(b"< filter 0 500000 00000123 1 FF >")
    bcm.sync()
    raw.send(b"< send 00000123 1 01 >")
    assert bcm.line() == b"< frame 00000123 1000000.000000 01  >"
    clock.t = T0 + 0.1
    raw.send(b"< send 00000123 1 01 >< send 00000123 1 02 >")
    raw.sync()
    bcm.sync()
    _step(server, clock, T0 + 0.5, raw)
    assert bcm.line() == b"< frame 00000123 1000000.100000 02  >"


def test_bcm_syntax_errors_and_unknown_commands(server: BusServer, peers: list[Peer]) -> None:
    a = _peer(server, peers).opened()
    assert a.ask(b"< add 0 1000000 123 0 >") == b"< error syntax error in add command >"
    assert a.ask(b"< subscribe 0 0 800 >") == b"< error syntax error in subscribe command >"
    assert a.ask(b"< bcmmode >") == b"< error unknown command >"
    assert a.ask(b"< sendrtr 123 0 >") == b"< error unknown command >"
    assert a.ask(b"< statistics 100 >") == b"< error unknown command >"


# -- mode CONTROL --------------------------------------------------------------------------------
def test_control_mode_statistics_every_interval(
    server: BusServer, peers: list[Peer], clock: Clock
) -> None:
    ctl, raw = _peer(server, peers).opened(), _peer(server, peers).opened(mode=b"rawmode")
    assert ctl.ask(b"< controlmode >") == b"< ok >"
    ctl.send(b"< statistics 500 >")  # no reply
    ctl.sync()
    other = _peer(server, peers).opened(mode=b"rawmode")
    raw.send(b"< send 123 2 1 2 >< send 124 1 1 >")
    other.words()
    other.words()
    _step(server, clock, T0 + 0.5, raw)
    assert ctl.line() == b"< stat 3 2 3 2 >"  # rbytes rpackets tbytes tpackets
    _step(server, clock, T0 + 0.9, raw)
    ctl.sync()
    _step(server, clock, T0 + 1.0, raw)
    assert ctl.line() == b"< stat 3 2 3 2 >"
    ctl.send(b"< statistics 0 >")
    ctl.sync()
    _step(server, clock, T0 + 5.0, raw)
    ctl.sync()
    assert ctl.ask(b"< send 123 0 >") == b"< error unknown command >"
    assert ctl.ask(b"< statistics x >") == b"< error syntax error in statistics command >"
    assert ctl.ask(b"< echo >") == b"< echo >"


def test_control_mode_receives_no_frames(server: BusServer, peers: list[Peer]) -> None:
    ctl, raw = _peer(server, peers).opened(mode=b"controlmode"), _peer(server, peers)
    raw.opened(mode=b"rawmode")
    raw.send(b"< send 123 0 >")
    raw.sync()
    ctl.sync()


# -- error frames --------------------------------------------------------------------------------
def test_an_error_frame_in_raw_mode_is_a_protocol_violation_without_the_flag(
    clock: Clock,
) -> None:
    with BusServer(port=0, bitrate=500_000) as srv:
        tx, rx = Peer(srv.port).opened(mode=b"rawmode"), Peer(srv.port).opened(mode=b"rawmode")
        try:
            srv.inject_errors("vcan0", 1)
            tx.send(b"< send 0C0 1 1 >")
            error = rx.words()
            assert error.startswith(b"< error 008 ") and error.endswith(b" >")
            assert rx.words().startswith(b"< frame 0C0 ")  # sent again
        finally:
            tx.close()
            rx.close()


def test_bcm_jobs_per_client_are_bounded(server: BusServer, peers: list[Peer]) -> None:
    from espsim.hil.bus.bcm import MAX_JOBS

    a = _peer(server, peers).opened()
    a.send(b"".join(b"< subscribe 0 0 %08X >" % i for i in range(MAX_JOBS)))
    a.sync()
    assert a.ask(b"< subscribe 0 0 1FFFFFFF >") == b"< error too many jobs >"
    a.send(b"< subscribe 1 0 00000000 >")  # replacing one of its own is fine
    a.sync()
