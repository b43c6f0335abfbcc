"""pytest plugin: ``sil``, ``can_bus``, ``frames`` and ``faults`` fixtures.

Registered through the ``pytest11`` entry point, so any project with espsim installed has them::

    @pytest.mark.sil(scenario="sine-with-dwell", vehicle="article", calibration="article")
    def test_sas_timeout(sil, faults):
        faults.drop("SAS_SteeringAngle", start=1.0)
        sil.expect_dtc("U0126", within=1.1)
        sil.expect_state("Degraded", within=0.1)

``@pytest.mark.sil(...)`` takes the fields of :class:`espsim.hil.testing.sil.SilConfig`. Every
``sil`` gets its own bus channels and is torn down afterwards; the fixture fails the test when
threads, child processes or virtual bus channels are left behind.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import pytest

# The plugin loads with every pytest run of anyone who has espsim installed: it imports only
# pytest here; the rig, the helpers and numpy, python-can and cantools when a test asks.
if TYPE_CHECKING:
    import can

    from espsim.hil.testing.fault_schedule import Faults
    from espsim.hil.testing.frames import Frames
    from espsim.hil.testing.sil import Sil

__all__ = ["Faults", "Frames"]

_HELPERS = {"Faults": "espsim.hil.testing.fault_schedule", "Frames": "espsim.hil.testing.frames"}


def __getattr__(name: str) -> Any:
    """``Faults`` and ``Frames``, importable from here as before, loaded on first use."""
    if name in _HELPERS:
        import importlib

        return getattr(importlib.import_module(_HELPERS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("espsim")
    group.addoption(
        "--sil-processes",
        action="store_true",
        help="run every sil fixture with real plant and ECU processes",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "sil(**config): configure the sil fixture (espsim.hil.testing.sil.SilConfig fields; "
        "mode='processes' for real plant and ECU processes)",
    )


@pytest.fixture
def sil(request: pytest.FixtureRequest) -> Iterator[Sil]:
    """A plant + ECU pair in lockstep, started on first use; leaks fail the test."""
    from espsim.hil.testing.leaks import Before
    from espsim.hil.testing.sil import Sil, SilConfig

    marker = request.node.get_closest_marker("sil")
    config = SilConfig(**(marker.kwargs if marker else {}))
    if request.config.getoption("--sil-processes", default=False):
        config.mode = "processes"
    if config.mode not in ("lockstep", "processes"):
        raise pytest.UsageError(f"sil mode must be lockstep or processes, not {config.mode!r}")
    before = Before()
    running = Sil(config)
    try:
        yield running
    finally:
        running.stop()
    leaks = before.left_behind(running)
    if leaks:
        pytest.fail(f"the test left behind: {'; '.join(leaks)}", pytrace=False)


@pytest.fixture
def can_bus(sil: Sil) -> can.BusABC:
    """A python-can bus on the ECU's side of the SIL: what you send, the ECU receives."""
    sil.start()
    assert sil.can_bus is not None
    return sil.can_bus


@pytest.fixture
def frames(sil: Sil) -> Frames:
    """Send frames on the SIL bus by name, correct or deliberately broken."""
    from espsim.hil.testing.frames import Frames

    return Frames(sil)


@pytest.fixture
def faults(sil: Sil) -> Faults:
    """Schedule faults on the SIL bus."""
    from espsim.hil.testing.fault_schedule import Faults

    return Faults(sil)
