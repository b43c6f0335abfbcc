"""socketcand lines, parsed and formatted without a socket, by the daemon's rules
(linux-can/socketcand, doc/protocol.md and state_*.c); python-can's own client converters are
the other end of every round trip."""

from __future__ import annotations

import can
import pytest
from can.interfaces.socketcand.socketcand import (
    convert_ascii_message_to_can_message,
    convert_can_message_to_ascii_message,
)
from hypothesis import given
from hypothesis import strategies as st

from espsim.hil.bus.protocol import (
    ECHO,
    HI,
    LINE,
    MAX_COMMAND,
    OK,
    UNKNOWN,
    Add,
    Command,
    Configure,
    Delete,
    Echo,
    Filter,
    Mode,
    Open,
    ProtocolError,
    Send,
    Statistics,
    Switch,
    Update,
    discard,
    format_bcm_frame,
    format_error,
    format_frame,
    format_stat,
    next_command,
    parse_command,
)

MODES: tuple[Mode, ...] = ("nobus", "bcm", "raw", "control")

standard = st.builds(
    lambda i, d: can.Message(arbitration_id=i, data=d, is_extended_id=False),
    st.integers(0, 0x7FF),
    st.binary(max_size=8),
)
extended = st.builds(
    lambda i, d: can.Message(arbitration_id=i, data=d, is_extended_id=True),
    st.integers(0, 0x1FFFFFFF),
    st.binary(max_size=8),
)
messages = standard | extended


def _commands(stream: bytes) -> list[list[bytes]]:
    """Every command in ``stream``, read as the server reads a client's input."""
    pos, out = 0, []
    while True:
        words, pos = next_command(stream, pos)
        if words is None:
            return out
        out.append(words)


def _parse(line: bytes, mode: Mode = "raw") -> Command:
    (words,) = _commands(line)
    return parse_command(words, mode)


@given(messages)
def test_what_python_can_sends_parses_to_the_same_frame(msg: can.Message) -> None:
    line = convert_can_message_to_ascii_message(msg).encode("ascii")
    assert _parse(line) == Send(msg.arbitration_id, msg.is_extended_id, bytes(msg.data))


@given(messages, st.floats(0, 4e9, allow_nan=False))
def test_a_frame_line_reads_back_in_python_can_as_the_same_frame(
    msg: can.Message, stamp: float
) -> None:
    line = format_frame(msg.arbitration_id, msg.is_extended_id, bytes(msg.data), stamp)
    assert len(line) % LINE == 0
    assert line.startswith(b"< frame ") and line.endswith(b" >")
    got = convert_ascii_message_to_can_message(line.decode("ascii"))
    assert (got.arbitration_id, got.is_extended_id, bytes(got.data)) == (
        msg.arbitration_id,
        msg.is_extended_id,
        bytes(msg.data),
    )
    assert got.timestamp == pytest.approx(stamp, abs=1e-6)


def test_the_daemons_id_rule_extended_only_with_eight_digits() -> None:
    """state_raw.c: ``element_length(buf, 2) == 8`` sets the EFF flag; anything else is a
    standard ID (SavvyCAN and Kayak write IDs unpadded)."""
    assert _parse(b"< send 010 0 >") == Send(0x10, False, b"")
    assert _parse(b"< send 10 0 >") == Send(0x10, False, b"")
    assert _parse(b"< send b0 1 1 >") == Send(0x0B0, False, b"\x01")
    assert _parse(b"< send 0000123 0 >") == Send(0x123, False, b"")  # seven digits: standard
    assert _parse(b"< send 00000010 0 >") == Send(0x10, True, b"")
    assert _parse(b"< send 1AAAAAAA 2 1 F1 >") == Send(0x1AAAAAAA, True, b"\x01\xf1")


def test_bit_31_the_eff_flag_is_accepted_and_masked() -> None:
    assert _parse(b"< send 80000123 1 ff >") == Send(0x123, True, b"\xff")
    assert _parse(b"< send 9FFFFFFF 0 >") == Send(0x1FFFFFFF, True, b"")


def test_the_dlc_is_decimal() -> None:
    assert _parse(b"< send 123 08 1 2 3 4 5 6 7 8 >") == Send(0x123, False, bytes(range(1, 9)))
    for bad in (b"< send 123 A >", b"< send 123 0x1 1 >", b"< send 123 -0 >"):
        with pytest.raises(ProtocolError) as err:
            _parse(bad)
        assert err.value.reply == b"< error syntax error in send command >"


def test_frame_line_bytes() -> None:
    line = format_frame(0x0B0, False, b"\x01\xab", 12.5)
    text = b"< frame 0B0 12.500000 01AB"
    assert line == text + b" " * (LINE - len(text) - 1) + b">"
    empty = format_frame(0x1ABCDEF, True, b"", 1.0)
    assert empty.startswith(b"< frame 01ABCDEF 1.000000  ")  # two spaces: no data
    assert len(format_frame(0x1FFFFFFF, True, b"\xff" * 8, 4e9)) == LINE


def test_bcm_frame_line_bytes_are_the_daemons() -> None:
    """state_bcm.c: each byte ``%02X `` then `` >``; not padded."""
    assert format_bcm_frame(0x123, False, b"\x11\x22", 23.424242) == (
        b"< frame 123 23.424242 11 22  >"
    )
    assert format_bcm_frame(0x1AAAAAAA, True, b"", 1.0) == b"< frame 1AAAAAAA 1.000000  >"


def test_an_error_line_is_the_class_without_the_flag_and_reads_back_as_an_error_frame() -> None:
    line = format_error(100.25)
    assert line.startswith(b"< error 008 100.250000 ")  # CAN_ERR_PROT, not 20000008
    assert len(line) == LINE
    got = convert_ascii_message_to_can_message(line.decode("ascii"))
    assert got.is_error_frame
    assert got.timestamp == pytest.approx(100.25)


def test_stat_line() -> None:
    assert format_stat(16, 2, 8, 1) == b"< stat 16 2 8 1 >"
    assert format_stat(2**32 + 5, 0, 0, 0) == b"< stat 5 0 0 0 >"  # the daemon's %u


def test_commands_in_each_mode() -> None:
    assert (HI, OK, ECHO) == (b"< hi >", b"< ok >", b"< echo >")
    assert _parse(b"< open vcan0 >", "nobus") == Open("vcan0")
    assert _parse(b"< vcan0 B 500000 875 0 0 0 0 1 0 >", "nobus") == Configure("vcan0", "B")
    assert _parse(b"< vcan0 C 0 1 0 >", "nobus") == Configure("vcan0", "C")
    assert _parse(b"< rawmode >", "bcm") == Switch("raw")
    assert _parse(b"< bcmmode >", "raw") == Switch("bcm")
    assert _parse(b"< controlmode >", "raw") == Switch("control")
    assert _parse(b"< rawmode >", "control") == Switch("raw")
    for mode in MODES:
        assert _parse(b"< echo >", mode) == Echo()
    assert _parse(b"< send 123 0 >", "bcm") == Send(0x123, False, b"")
    assert _parse(b"< add 1 0 123 8 11 22 33 44 55 66 77 88 >", "bcm") == Add(
        1.0, 0x123, False, bytes.fromhex("1122334455667788")
    )
    assert _parse(b"< add 0 20000 123 4 42 42 42 42 >", "bcm") == Add(0.02, 0x123, False, b"BBBB")
    assert _parse(b"< update 123 3 11 22 33 >", "bcm") == Update(0x123, False, b"\x11\x22\x33")
    assert _parse(b"< delete 123 >", "bcm") == Delete(0x123, False, receive=False)
    assert _parse(b"< unsubscribe 12345678 >", "bcm") == Delete(0x12345678, True, receive=True)
    assert _parse(b"< subscribe 0 0 123 >", "bcm") == Filter(0.0, 0x123, False, ())
    assert _parse(b"< filter 1 500000 123 8 FF 00 F8 00 00 00 00 00 >", "bcm") == Filter(
        1.5, 0x123, False, (0xFF00F80000000000,)
    )
    assert _parse(b"< filter 0 0 123 1 FF >", "bcm") == Filter(
        0.0, 0x123, False, (0xFF00000000000000,)
    )
    mux = b"< muxfilter 0 0 123 2 FF 00 00 00 00 00 00 00 33 FF FF FF FF FF FF FF >"
    assert _parse(mux, "bcm") == Filter(0.0, 0x123, False, (0xFF00000000000000, 0x33FFFFFFFFFFFFFF))
    assert _parse(b"< statistics 1000 >", "control") == Statistics(1.0)


@pytest.mark.parametrize(
    ("line", "mode", "reply"),
    [
        (b"< send 123 1 0 >", "nobus", UNKNOWN),  # no frames before open
        (b"< rawmode >", "nobus", UNKNOWN),  # no bus yet
        (b"< open vcan0 >", "bcm", UNKNOWN),  # one bus per connection
        (b"< open vcan0 >", "raw", UNKNOWN),
        (b"< open >", "nobus", b"< error could not open bus >"),
        (b"< open " + b"x" * 65 + b" >", "nobus", b"< error could not open bus >"),
        (b"< vcan0 B 1 2 >", "nobus", b"< error configuring interface vcan0 >"),
        (b"< vcan0 C 0 2 0 >", "nobus", b"< error configuring interface vcan0 >"),
        (b"< vcan0 X 1 >", "nobus", b"< configuration operation not supported X >"),
        (b"< rawmode >", "raw", UNKNOWN),  # no change of mode: state_changed() is false
        (b"< bcmmode >", "bcm", UNKNOWN),
        (b"< isotpmode >", "bcm", UNKNOWN),  # ISO-TP: not implemented
        (b"< rawmode now >", "bcm", UNKNOWN),
        (b"< echo echo >", "raw", UNKNOWN),
        (b"< frobnicate >", "raw", UNKNOWN),
        (b"< fdsend 123 0 0 >", "raw", UNKNOWN),  # classic CAN only
        (b"< add 0 0 123 0 >", "raw", UNKNOWN),  # BCM commands in BCM mode only
        (b"< statistics 10 >", "raw", UNKNOWN),
        (b"< send 123 0 >", "control", UNKNOWN),
        (b"<   >", "raw", UNKNOWN),  # empty
        (b"< send 12 >", "raw", b"< error syntax error in send command >"),  # no DLC
        (b"< send >", "raw", b"< error syntax error in send command >"),
        (b"< send -1 0 >", "raw", b"< error syntax error in send command >"),
        (b"< send 0x10 0 >", "raw", b"< error syntax error in send command >"),
        (b"< send 1_0 0 >", "raw", b"< error syntax error in send command >"),
        (b"< send 7FF 9 1 2 3 4 5 6 7 8 9 >", "raw", b"< error syntax error in send command >"),
        (b"< send 800 1 0 >", "raw", b"< error syntax error in send command >"),  # std > 7FF
        (b"< send 123456789 0 >", "raw", b"< error syntax error in send command >"),
        (b"< send 20000000 0 >", "raw", b"< error syntax error in send command >"),  # > 29 bits
        (b"< send 123 2 1 >", "raw", b"< error syntax error in send command >"),
        (b"< send 123 1 1 2 >", "raw", b"< error syntax error in send command >"),
        (b"< send 123 1 100 >", "raw", b"< error syntax error in send command >"),
        (b"< send 123 1 zz >", "raw", b"< error syntax error in send command >"),
        (b"< send 123 1 -1 >", "raw", b"< error syntax error in send command >"),
        (b"< send xyz 0 >", "bcm", b"< error syntax error in send command >"),
        (b"< add 0 1000000 123 0 >", "bcm", b"< error syntax error in add command >"),
        (b"< add 0 -1 123 0 >", "bcm", b"< error syntax error in add command >"),
        (b"< add 1 0 123 >", "bcm", b"< error syntax error in add command >"),
        (b"< update 123 2 1 >", "bcm", b"< error syntax error in update command >"),
        (b"< delete >", "bcm", b"< error syntax error in delete command >"),
        (b"< subscribe 0 0 >", "bcm", b"< error syntax error in subscribe command >"),
        (b"< filter 0 0 123 9 >", "bcm", b"< error syntax error in filter command >"),
        (
            b"< muxfilter 0 0 123 1 FF 0 0 0 0 0 0 0 >",
            "bcm",
            b"< error syntax error in muxfilter command >",
        ),
        (b"< muxfilter 0 0 123 2 FF >", "bcm", b"< error syntax error in muxfilter command >"),
        (b"< unsubscribe 1 2 >", "bcm", b"< error syntax error in unsubscribe command >"),
        (b"< statistics x >", "control", b"< error syntax error in statistics command >"),
    ],
)
def test_rejected_commands_get_the_daemons_reply(line: bytes, mode: Mode, reply: bytes) -> None:
    with pytest.raises(ProtocolError) as err:
        _parse(line, mode)
    assert err.value.reply == reply


@pytest.mark.parametrize(
    ("stream", "commands"),
    [
        (b"hello world\n", []),
        (b"< echo > x", [[b"echo"]]),
        (b"x < echo >", [[b"echo"]]),
        (b"\x00\xff< echo >>garbage< echo >", [[b"echo"], [b"echo"]]),
    ],
)
def test_garbage_around_commands_is_skipped(stream: bytes, commands: list[list[bytes]]) -> None:
    """receive_command() in socketcand.c: everything before a '<' is dropped."""
    assert _commands(stream) == commands


def test_an_unfinished_command_is_kept_until_it_grows_longer_than_the_daemons_buffer() -> None:
    assert next_command(b" \n< echo >  < send 1", 0) == ([b"echo"], 10)
    assert next_command(b" \n< echo >  < send 1", 10) == (None, 12)  # from the '<'
    assert next_command(b"  \n", 0) == (None, 3)  # no '<': all consumed
    assert next_command(b"<" + b"x" * (MAX_COMMAND - 1), 0) == (None, 0)
    long = b"ab<" + b"x" * MAX_COMMAND
    with pytest.raises(ProtocolError) as err:
        next_command(long, 0)
    assert err.value.reply == b"< error command too long >"
    assert discard(long, 0) == len(long)
    assert discard(long + b"< echo >", 0) == len(long)


@given(st.lists(messages, max_size=10), st.data())
def test_a_stream_cut_anywhere_gives_the_same_commands(
    sent: list[can.Message], data: st.DataObject
) -> None:
    """Commands split across reads at any byte, read as the server reads them."""
    stream = b"".join(convert_can_message_to_ascii_message(m).encode("ascii") for m in sent)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=6)))
    buf, got = bytearray(), []
    for start, end in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        buf += stream[start:end]
        pos = 0
        while True:
            words, pos = next_command(buf, pos)
            if words is None:
                break
            got.append(parse_command(words, "raw"))
        del buf[:pos]
    assert got == [Send(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in sent]
    assert not buf


@given(st.binary(max_size=300), st.sampled_from(MODES))
def test_any_input_is_parsed_or_answered(raw: bytes, mode: Mode) -> None:
    """Nothing a client sends makes the parser fail otherwise; every error has a reply line;
    what it leaves unread is the start of a command still arriving."""
    pos = 0
    replies = []
    while True:
        words, pos = next_command(raw, pos)
        if words is None:
            break
        try:
            parse_command(words, mode)
        except ProtocolError as exc:
            replies.append(exc.reply)
    assert all(r.startswith(b"< ") and r.endswith(b" >") for r in replies)
    rest = raw[pos:]
    assert rest == b"" or (rest.startswith(b"<") and b">" not in rest)
