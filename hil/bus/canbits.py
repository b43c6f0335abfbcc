"""Classic CAN frame length on the wire, with the real stuff bits (ISO 11898-1).

The stuffed part (SOF to the end of the CRC) is built as one integer; the CRC-15 comes from
crccheck's ``Crc15Can``. Leading zero bits do not change a CRC with initial value 0, so the
bit stream is zero-padded to whole bytes for crccheck.
"""

from __future__ import annotations

from functools import lru_cache

from crccheck.crc import Crc15Can

UNSTUFFED_TAIL_BITS = 1 + 2 + 7 + 3
"""CRC delimiter, ACK slot and delimiter, end of frame, interframe space."""
ERROR_FRAME_BITS = 6 + 8 + 3
"""Error flag, error delimiter, interframe space (the shortest error frame)."""


def _crc15(value: int, length: int) -> int:
    """CRC-15/CAN of the ``length`` bits of ``value`` (most significant first)."""
    return int(Crc15Can.calc(value.to_bytes((length + 7) // 8, "big")))


def stuff_bits(bits: list[int]) -> int:
    """Number of stuff bits a transmitter inserts (one after five equal bits in a row)."""
    count, run, last = 0, 0, -1
    for bit in bits:
        if bit == last:
            run += 1
        else:
            run, last = 1, bit
        if run == 5:
            count += 1
            last = 1 - bit  # the stuff bit is the opposite level and starts a new run
            run = 1
    return count


@lru_cache(maxsize=4096)
def frame_bits(
    arbitration_id: int, data: bytes, extended: bool = False, remote: bool = False
) -> int:
    """Bits a data or remote frame occupies on the bus, interframe space included."""
    dlc = len(data)
    if extended:  # SOF, base ID, SRR, IDE, extension, RTR, r1, r0
        value = (arbitration_id >> 18) << 23 | 0b11 << 21 | (arbitration_id & 0x3FFFF) << 3
        value |= int(remote) << 2
        length = 1 + 11 + 2 + 18 + 3
    else:  # SOF, ID, RTR, IDE, r0
        value = arbitration_id << 3 | int(remote) << 2
        length = 1 + 11 + 3
    value = value << 4 | dlc
    length += 4
    if not remote and dlc:
        value = value << (8 * dlc) | int.from_bytes(data, "big")
        length += 8 * dlc
    value = value << 15 | _crc15(value, length)
    length += 15
    bits = [int(c) for c in format(value, f"0{length}b")]
    return length + stuff_bits(bits) + UNSTUFFED_TAIL_BITS
