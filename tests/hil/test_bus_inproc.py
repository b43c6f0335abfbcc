"""The in-process lockstep bus: python-can's filters apply, frames go to the others only, and a
recv never waits."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from espsim.hil.bus.inproc import InProcessBus
from espsim.hil.loop.lockstep import unique_channel, virtual_buses


@pytest.fixture
def pair() -> Iterator[tuple[can.BusABC, can.BusABC]]:
    with virtual_buses(2, kind="inproc") as (a, b):
        yield a, b


def _frame(frame_id: int, extended: bool = False) -> can.Message:
    return can.Message(arbitration_id=frame_id, data=b"\x01", is_extended_id=extended)


def _drain(bus: can.BusABC) -> list[tuple[int, bool]]:
    """Everything ``bus`` has, read as the lockstep nodes read: until recv gives None."""
    got = []
    while (msg := bus.recv(timeout=0.0)) is not None:
        got.append((msg.arbitration_id, msg.is_extended_id))
    return got


def test_frames_go_to_every_other_bus_on_the_channel_not_back(
    pair: tuple[can.BusABC, can.BusABC],
) -> None:
    a, b = pair
    sent = _frame(0x123)
    a.send(sent)
    assert b.recv(0.0) is sent  # the same object: no copies
    assert a.recv(0.0) is None
    with virtual_buses(1, kind="inproc") as (elsewhere,):
        a.send(sent)
        assert elsewhere.recv(0.0) is None  # another channel
    assert _drain(b) == [(0x123, False)]


def test_can_filters_given_when_opened_apply() -> None:
    channel = unique_channel("filters")
    sender = InProcessBus(channel)
    only = InProcessBus(channel, can_filters=[{"can_id": 0x100, "can_mask": 0x7F0}])
    try:
        for frame_id in (0x200, 0x105, 0x300, 0x10F, 0x110):
            sender.send(_frame(frame_id))
        # the matching frames all come in one drain, the others between them skipped
        assert _drain(only) == [(0x105, False), (0x10F, False)]
    finally:
        sender.shutdown()
        only.shutdown()


def test_set_filters_applies_from_then_on(pair: tuple[can.BusABC, can.BusABC]) -> None:
    a, b = pair
    b.set_filters([{"can_id": 0x0B0, "can_mask": 0x7FF, "extended": False}])
    for frame_id, extended in ((0x0B0, False), (0x0B0, True), (0x0C0, False)):
        a.send(_frame(frame_id, extended))
    assert _drain(b) == [(0x0B0, False)]
    b.set_filters(None)
    for frame_id, extended in ((0x0B0, True), (0x0C0, False)):
        a.send(_frame(frame_id, extended))
    assert _drain(b) == [(0x0B0, True), (0x0C0, False)]


@pytest.mark.parametrize("filters", [None, [{"can_id": 0x7FF, "can_mask": 0x7FF}]])
@pytest.mark.parametrize("timeout", [None, 0.0, 30.0])
def test_recv_on_an_empty_bus_returns_none_at_once(
    pair: tuple[can.BusABC, can.BusABC],
    filters: list[can.typechecking.CanFilter] | None,
    timeout: float | None,
) -> None:
    """A lockstep bus has no other thread to wait for: recv never blocks, whatever the
    timeout (python-can's BusABC.recv would wait out a timeout, or forever for None)."""
    a, b = pair
    b.set_filters(filters)
    a.send(_frame(0x001))  # filtered out, or the one frame
    results: list[can.Message | None] = []
    reader = threading.Thread(
        target=lambda: results.extend([b.recv(timeout), b.recv(timeout)]), daemon=True
    )
    reader.start()
    reader.join(10.0)
    assert not reader.is_alive()
    assert results[1] is None
    assert (results[0] is None) == (filters is not None)


filters = st.lists(
    st.fixed_dictionaries(
        {"can_id": st.integers(0, 0x1FFFFFFF), "can_mask": st.integers(0, 0x1FFFFFFF)},
        optional={"extended": st.booleans()},
    ),
    min_size=1,
    max_size=3,
)
frames = st.lists(
    st.one_of(
        st.tuples(st.integers(0, 0x7FF), st.just(False)),
        st.tuples(st.integers(0, 0x1FFFFFFF), st.just(True)),
    ),
    max_size=20,
)


@given(filters, frames)
def test_a_filtered_bus_gets_exactly_the_frames_its_filters_match(
    chosen: list[can.typechecking.CanFilter], sent: list[tuple[int, bool]]
) -> None:
    def matches(frame_id: int, extended: bool) -> bool:  # SocketCAN's rule, as python-can's docs
        return any(
            (f["can_id"] ^ frame_id) & f["can_mask"] == 0
            and f.get("extended", extended) == extended
            for f in chosen
        )

    with virtual_buses(2, kind="inproc") as (a, b):
        b.set_filters(chosen)
        for frame_id, extended in sent:
            a.send(_frame(frame_id, extended))
        assert _drain(b) == [f for f in sent if matches(*f)]
