"""Hypothesis strategies and value helpers for the codec tests."""

from __future__ import annotations

from hypothesis import strategies as st

from espsim.dbc.spec import MessageSpec, SignalSpec


def raw_in_range(sig: SignalSpec) -> st.SearchStrategy[int]:
    """Raw values whose physical value lies in [minimum, maximum]."""
    lo = round((sig.minimum - sig.offset) / sig.scale)
    hi = round((sig.maximum - sig.offset) / sig.scale)
    return st.integers(min(lo, hi), max(lo, hi))


def physical_values(spec: MessageSpec) -> st.SearchStrategy[dict[str, float]]:
    """Valid physical values for every payload signal, exactly representable."""
    return st.fixed_dictionaries(
        {sig.name: raw_in_range(sig).map(sig.to_physical) for sig in spec.signals}
    )


def corner_values(spec: MessageSpec, corner: str) -> dict[str, float]:
    """All signals at their minimum, maximum, or alternating."""
    values = {}
    for i, sig in enumerate(spec.signals):
        if corner == "min" or (corner == "alternate" and i % 2 == 0):
            values[sig.name] = sig.minimum
        else:
            values[sig.name] = sig.maximum
    return values
