"""SecurityAccess (0x27) level 1: seed, key, attempt counter and delay. Pure.

The key algorithm is an **emulator's, not a production algorithm** (anyone reading this can
compute it): ``key = rotl32(seed XOR 0x5A3C96E1, 7)`` on the big-endian 32-bit seed and key.
Three wrong keys in a row: the third is answered 0x36 (exceededNumberOfAttempts) and every
seed request for the next 10 s with 0x37 (requiredTimeDelayNotExpired). A key without a fresh
seed (none requested, or already used) is 0x24 (requestSequenceError). Unlocked, a seed
request returns the zero seed. The level locks again when the session changes.
"""

from __future__ import annotations

import random

from espsim.ecu.uds.codes import (
    EXCEEDED_NUMBER_OF_ATTEMPTS,
    INVALID_KEY,
    REQUEST_SEQUENCE_ERROR,
    REQUIRED_TIME_DELAY_NOT_EXPIRED,
    NrcError,
)

KEY_XOR = 0x5A3C96E1
KEY_ROTATE = 7
MAX_ATTEMPTS = 3
DELAY_S = 10.0


def emulator_key(seed: int) -> int:
    """The level-1 key of ``seed`` (32-bit): (seed XOR 0x5A3C96E1) rotated left by 7 bits."""
    x = (seed ^ KEY_XOR) & 0xFFFFFFFF
    return ((x << KEY_ROTATE) | (x >> (32 - KEY_ROTATE))) & 0xFFFFFFFF


class SecurityLevel:
    """Level 1's state; ``rng_seed`` makes the seeds reproducible (tests)."""

    def __init__(self, rng_seed: int | None = None, delay_s: float = DELAY_S) -> None:
        self._rng = random.Random(rng_seed)
        self.delay_s = delay_s
        self.unlocked = False
        self._seed: int | None = None
        self._failures = 0
        self._locked_until: float | None = None

    def lock(self) -> None:
        """Back to locked (session change, reset); the attempt counter and delay stay."""
        self.unlocked = False
        self._seed = None

    def request_seed(self, now: float) -> bytes:
        """The 4-byte seed (zero while unlocked)."""
        if self._locked_until is not None:
            if now < self._locked_until:
                raise NrcError(REQUIRED_TIME_DELAY_NOT_EXPIRED)
            self._locked_until = None
            self._failures = 0
        if self.unlocked:
            return bytes(4)
        seed = 0
        while seed == 0:
            seed = self._rng.getrandbits(32)
        self._seed = seed
        return seed.to_bytes(4, "big")

    def send_key(self, key: bytes, now: float) -> None:
        """Unlock with ``key`` (4 bytes) or raise the NRC."""
        if self._seed is None:
            raise NrcError(REQUEST_SEQUENCE_ERROR)
        seed, self._seed = self._seed, None
        if int.from_bytes(key, "big") == emulator_key(seed):
            self.unlocked = True
            self._failures = 0
            return
        self._failures += 1
        if self._failures >= MAX_ATTEMPTS:
            self._locked_until = now + self.delay_s
            raise NrcError(EXCEEDED_NUMBER_OF_ATTEMPTS)
        raise NrcError(INVALID_KEY)
