"""The shared unit helpers."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from espsim.dbc.units import round_half_even

HALVES = st.integers(-(2**40), 2**40).map(lambda n: n / 2)
"""Exact halves, where the rounding rule shows."""


@given(st.one_of(st.floats(allow_nan=False, allow_infinity=False), HALVES))
def test_round_half_even_is_the_builtin_round(x: float) -> None:
    assert round_half_even(x) == round(x)
    assert type(round_half_even(x)) is int


def test_round_half_even_edges() -> None:
    for x, expected in [(0.5, 0), (1.5, 2), (2.5, 2), (-0.5, 0), (-1.5, -2), (-2.5, -2)]:
        assert round_half_even(x) == expected
    assert round_half_even(0.49999999999999994) == 0  # x + 0.5 would round up to 1.0
    assert round_half_even(-0.0) == 0
