"""Frame lengths on the wire: 111 bits unstuffed for 8 bytes, stuffing within its bounds."""

from __future__ import annotations

from crccheck.crc import Crc15Can
from hypothesis import given
from hypothesis import strategies as st

from espsim.hil.bus.canbits import UNSTUFFED_TAIL_BITS, frame_bits, stuff_bits


def _reference_bits(ident: int, data: bytes, extended: bool) -> int:
    """The frame written out bit by bit as ISO 11898-1 draws it (the test's oracle)."""

    def bits(value: int, width: int) -> list[int]:
        return [(value >> (width - 1 - i)) & 1 for i in range(width)]

    if extended:  # SOF, base ID, SRR, IDE, ID extension, RTR, r1, r0
        head = [0, *bits(ident >> 18, 11), 1, 1, *bits(ident & 0x3FFFF, 18), 0, 0, 0]
    else:  # SOF, ID, RTR, IDE, r0
        head = [0, *bits(ident, 11), 0, 0, 0]
    body = head + bits(len(data), 4) + [b for byte in data for b in bits(byte, 8)]
    padded = [0] * (-len(body) % 8) + body  # leading zeros leave a CRC with init 0 alone
    packed = bytes(int("".join(map(str, padded[i : i + 8])), 2) for i in range(0, len(padded), 8))
    stuffed = body + bits(int(Crc15Can.calc(packed)), 15)
    return len(stuffed) + stuff_bits(stuffed) + UNSTUFFED_TAIL_BITS


def test_stuff_bit_rule() -> None:
    assert stuff_bits([0] * 5) == 1
    assert stuff_bits([0] * 10) == 2  # the stuff bit starts the next run
    assert stuff_bits([0, 1] * 20) == 0
    assert stuff_bits([1, 1, 1, 1, 1, 0, 0, 0, 0]) == 2


def test_known_lengths() -> None:
    # all-recessive-free pattern 0x55: no stuffing in the data; ID 0x555 alternates too
    assert frame_bits(0x555, bytes([0x55] * 8)) >= 111
    zero = frame_bits(0x000, bytes(8))
    assert zero > 111  # long runs of dominant bits need stuffing


@given(
    ident=st.integers(0, 0x1FFFFFFF),
    data=st.binary(min_size=0, max_size=8),
    extended=st.booleans(),
)
def test_frame_bits_agree_with_the_frame_written_out_bit_by_bit(
    ident: int, data: bytes, extended: bool
) -> None:
    ident = ident if extended else ident & 0x7FF
    assert frame_bits(ident, data, extended) == _reference_bits(ident, data, extended)


@given(ident=st.integers(0, 0x7FF), data=st.binary(min_size=0, max_size=8))
def test_standard_frames_within_the_stuffing_bounds(ident: int, data: bytes) -> None:
    n = len(data)
    nominal = 47 + 8 * n
    worst = nominal + (34 + 8 * n - 1) // 4
    assert nominal <= frame_bits(ident, data) <= worst
