"""Shared test set-up: deterministic Hypothesis, one codec for the session."""

from __future__ import annotations

import pytest
from hypothesis import settings

from espsim.dbc import Codec

pytest_plugins = ["pytester"]

# Seeded: the same examples on every run and machine; CI must not be flaky.
settings.register_profile("espsim", derandomize=True, deadline=None, max_examples=200)
settings.load_profile("espsim")


@pytest.fixture(scope="session")
def codec() -> Codec:
    return Codec()
