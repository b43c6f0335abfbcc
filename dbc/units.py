"""Physical constants and unit factors shared by every package: defined once, here."""

from __future__ import annotations

from typing import Final

GRAVITY: Final = 9.81
"""Standard gravity as the models and evaluations use it, m/s²."""

KPH_PER_MPS: Final = 3.6
"""km/h per m/s: ``speed_kph = speed_mps * KPH_PER_MPS``."""


def round_half_even(x: float) -> int:
    """``round(x)`` for a finite float (half to even, the same int to the bit), as compiled
    code: the builtin is an interpreted call from mypyc's code (3.5 % of a lockstep run)."""
    t = int(x)  # toward zero
    if x < 0.0 and float(t) != x:
        t -= 1  # floor
    d = x - float(t)  # the fractional part, exact for |x| < 2**52
    if d > 0.5 or (d == 0.5 and t % 2 == 1):
        return t + 1
    return t
