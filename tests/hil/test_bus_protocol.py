"""socketcand lines, parsed and formatted without a socket; python-can's own client converters
are the other end of every round trip."""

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
    MAX_TOKEN,
    OK,
    Echo,
    Open,
    ProtocolError,
    RawMode,
    Send,
    State,
    format_error,
    format_frame,
    next_command,
    parse_command,
)

STATES: tuple[State, ...] = ("hello", "open", "raw")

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


def _parse(line: bytes, state: State = "raw") -> Send | Open | RawMode | Echo:
    (words,) = _commands(line)
    return parse_command(words, state)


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


def test_three_hex_digits_make_a_standard_id_any_other_count_an_extended_one() -> None:
    """The rule python-can's client reads frame lines by, too."""
    assert _parse(b"< send 010 0 >") == Send(0x10, False, b"")
    assert _parse(b"< send 10 0 >") == Send(0x10, True, b"")
    assert _parse(b"< send 0010 0 >") == Send(0x10, True, b"")


def test_frame_line_bytes() -> None:
    line = format_frame(0x0B0, False, b"\x01\xab", 12.5)
    text = b"< frame 0B0 12.500000 01AB"
    assert line == text + b" " * (LINE - len(text) - 1) + b">"
    empty = format_frame(0x1ABCDEF, True, b"", 1.0)
    assert empty.startswith(b"< frame 01ABCDEF 1.000000  ")  # two spaces: no data
    assert len(format_frame(0x1FFFFFFF, True, b"\xff" * 8, 4e9)) == LINE


def test_an_error_line_reads_back_in_python_can_as_an_error_frame() -> None:
    line = format_error(100.25)
    assert len(line) == LINE
    got = convert_ascii_message_to_can_message(line.decode("ascii"))
    assert got.is_error_frame
    assert got.timestamp == pytest.approx(100.25)


def test_handshake_in_each_state() -> None:
    assert (HI, OK, ECHO) == (b"< hi >", b"< ok >", b"< echo >")
    assert _parse(b"< open vcan0 >", "hello") == Open("vcan0")
    assert _parse(b"< rawmode >", "open") == RawMode()
    assert _parse(b"< rawmode >", "raw") == RawMode()
    for state in STATES:
        assert _parse(b"< echo >", state) == Echo()


@pytest.mark.parametrize(
    ("line", "state"),
    [
        (b"< send 123 1 0 >", "hello"),  # no frames before rawmode
        (b"< send 123 1 0 >", "open"),
        (b"< rawmode >", "hello"),  # no channel yet
        (b"< open vcan0 >", "open"),  # one channel per connection
        (b"< open vcan0 >", "raw"),
        (b"< open >", "hello"),
        (b"< open a b >", "hello"),
        (b"< rawmode now >", "open"),
        (b"< echo echo >", "raw"),
        (b"< frobnicate >", "raw"),
        (b"< hi >", "hello"),
        (b"<   >", "raw"),  # empty
        (b"< send 12 >", "raw"),  # no DLC
        (b"< send >", "raw"),
        (b"< send 7FF 9 1 2 3 4 5 6 7 8 9 >", "raw"),  # classic CAN: DLC up to 8
        (b"< send 800 1 0 >", "raw"),  # three digits: a standard ID, at most 7FF
        (b"< send 20000000 0 >", "raw"),  # beyond 29 bits
        (b"< send 123 2 1 >", "raw"),  # fewer bytes than the DLC
        (b"< send 123 1 1 2 >", "raw"),  # more
        (b"< send 123 1 100 >", "raw"),  # not a byte
        (b"< send 123 1 zz >", "raw"),  # not hex
        (b"< send xyz 0 >", "raw"),
    ],
)
def test_rejected_commands(line: bytes, state: State) -> None:
    with pytest.raises(ProtocolError):
        _parse(line, state)


@pytest.mark.parametrize(
    "stream",
    [b"hello world\n", b"< echo > x", b"x < echo >", b"<" + b"x" * 400, b"< echo >>"],
)
def test_garbage_around_commands_is_rejected(stream: bytes) -> None:
    with pytest.raises(ProtocolError):
        _commands(stream)


def test_an_unfinished_command_is_kept_until_it_grows_too_long() -> None:
    assert next_command(b" \n< echo >  < send 1", 0) == ([b"echo"], 10)
    assert next_command(b" \n< echo >  < send 1", 10) == (None, 12)  # from the '<'
    assert next_command(b"  \n", 0) == (None, 3)  # whitespace only: all consumed
    assert next_command(b"<" + b"x" * (MAX_TOKEN - 1), 0) == (None, 0)  # MAX_TOKEN bytes
    with pytest.raises(ProtocolError):
        next_command(b"<" + b"x" * MAX_TOKEN, 0)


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


@given(st.binary(max_size=300), st.sampled_from(STATES))
def test_any_input_is_parsed_or_rejected_as_a_protocol_error(raw: bytes, state: State) -> None:
    """Nothing a client sends makes the parser fail otherwise; what it leaves unread is the
    start of a command still arriving."""
    pos = 0
    try:
        while True:
            words, pos = next_command(raw, pos)
            if words is None:
                break
            parse_command(words, state)
    except ProtocolError:
        return
    rest = raw[pos:]
    assert rest == b"" or (rest.startswith(b"<") and b">" not in rest)
