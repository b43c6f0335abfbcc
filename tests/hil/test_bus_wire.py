"""The modelled wire on a stepped clock: arbitration, frame times, bus load, error frames.

Every time here is given to the model, none is read from a clock: the tests are exact and do
not depend on the machine's speed.
"""

from __future__ import annotations

import heapq
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from espsim.hil.bus.canbits import ERROR_FRAME_BITS, frame_bits
from espsim.hil.bus.wire import Delivered, ErrorFrame, Event, Wire, frame_time

BITRATE = 500_000
TICK = 0.001
"""s: the stepped clock's step, as the server's loop might wake."""


def _wire(error_rate: float = 0.0, seed: int = 0) -> Wire[str]:
    return Wire(BITRATE, error_rate, random.Random(seed))


def _run(wire: Wire[str], until: float, start: float = 0.0) -> list[Event[str]]:
    """Advance ``wire`` on a clock stepped by :data:`TICK` from ``start`` to ``until``."""
    events: list[Event[str]] = []
    for k in range(round((until - start) / TICK) + 1):
        events += wire.advance(start + k * TICK)
    return events


def _delivered(events: list[Event[str]]) -> list[Delivered[str]]:
    return [e for e in events if isinstance(e, Delivered)]


def test_lowest_id_wins_and_each_frame_takes_its_time_on_the_wire() -> None:
    wire = _wire()
    ids = [0x300, 0x100, 0x200, 0x050]
    for frame_id in ids:  # all four wait for the bus together
        wire.push(frame_id, False, bytes(8), "a", 0.0)
    got = _delivered(_run(wire, 0.01))
    assert [d.frame.arbitration_id for d in got] == sorted(ids)
    end = 0.0
    for d in got:
        end += frame_bits(d.frame.arbitration_id, bytes(8)) / BITRATE
        assert d.at == pytest.approx(end, abs=1e-12)


def test_arbitration_order_of_standard_and_extended_frames() -> None:
    """Lowest ID first; a standard frame beats extended ones with its 11-bit base, and those
    go by their full 29-bit identifier, not by arrival."""
    wire = _wire()
    arrivals = [(0x12345678, True), (0x123FFFFF, True), (0x48D, False), (0x12340000, True)]
    for frame_id, extended in arrivals:
        wire.push(frame_id, extended, b"", "a", 0.0)
    order = [heapq.heappop(wire.queue).arbitration_id for _ in arrivals]
    assert order == [0x48D, 0x12340000, 0x12345678, 0x123FFFFF]


def test_a_frame_waits_for_the_bus_and_arbitration_happens_when_it_frees() -> None:
    wire = _wire()
    wire.push(0x400, False, bytes(8), "a", 0.0)
    assert wire.advance(0.0) == []  # on the wire now, not finished
    first_end = frame_time(0x400, bytes(8), False, BITRATE)
    assert wire.wait(0.0) == pytest.approx(first_end)
    later = first_end / 2
    wire.push(0x300, False, b"\x01", "b", later)  # waits behind the frame on the bus
    wire.push(0x100, False, b"\x02", "c", later)  # arrives with it: lower ID, goes first
    assert wire.advance(first_end - 1e-9) == []
    got = _delivered(wire.advance(1.0))
    assert [(d.frame.arbitration_id, d.frame.sender) for d in got] == [
        (0x400, "a"),
        (0x100, "c"),
        (0x300, "b"),
    ]
    assert got[0].at == first_end
    assert got[1].at == pytest.approx(first_end + frame_time(0x100, b"\x02", False, BITRATE))
    assert wire.wait(1.0) is None  # idle


def test_an_idle_bus_starts_a_frame_when_it_is_sent() -> None:
    wire = _wire()
    wire.push(0x123, False, b"\xaa", "a", 0.25)
    assert wire.wait(0.25) == 0.0  # waiting for arbitration: at once
    (done,) = _delivered(wire.advance(1.0))
    assert done.at == pytest.approx(0.25 + frame_time(0x123, b"\xaa", False, BITRATE))


def test_never_faster_than_the_wire_and_a_saturated_bus_is_fully_loaded() -> None:
    """Frames offered twice as fast as the bus carries them: they leave back to back."""
    wire = _wire()
    n = 2000
    duration = frame_time(0x0B0, bytes(8), False, BITRATE)
    for i in range(n):
        wire.push(0x0B0, False, bytes([i % 256] * 8), "a", i * duration / 2)
    got = _delivered(_run(wire, n * duration + 0.01))
    assert [d.frame.data[0] for d in got] == [i % 256 for i in range(n)]  # FIFO within an ID
    ends = [d.at for d in got]
    for before, after, d in zip(ends, ends[1:], got[1:], strict=False):
        bits = frame_bits(0x0B0, d.frame.data)
        assert after - before == pytest.approx(bits / BITRATE, rel=1e-9)
    assert ends[-1] >= n * 111 / BITRATE  # 111 bits an 8-byte frame before stuffing
    assert wire.stats.load() == pytest.approx(1.0)


def test_bus_load_of_a_half_used_bus() -> None:
    wire = _wire()
    n = 100
    duration = frame_time(0x0B0, bytes(8), False, BITRATE)
    for i in range(n):  # one frame every two frame times
        wire.push(0x0B0, False, bytes(8), "a", 2 * i * duration)
    _run(wire, 2 * n * duration + 0.01)
    # busy n frame times between the first start and the last end, (2n - 1) frame times apart
    assert wire.stats.busy_s == pytest.approx(n * duration)
    assert wire.stats.load() == pytest.approx(n / (2 * n - 1))


def test_no_load_before_a_frame_went_through() -> None:
    wire = _wire()
    assert wire.stats.load() is None
    wire.push(0x10, False, b"", "a", 0.0)
    wire.advance(0.0)
    assert wire.stats.load() is None  # started, not finished


def test_an_injected_error_becomes_an_error_frame_and_the_frame_is_sent_again() -> None:
    wire = _wire()
    wire.inject_errors(1)
    wire.push(0x0C0, False, b"\x01\x02", "a", 0.0)
    events = _run(wire, 0.01)
    duration = frame_time(0x0C0, b"\x01\x02", False, BITRATE)
    error_time = ERROR_FRAME_BITS / BITRATE
    assert isinstance(events[0], ErrorFrame)
    assert events[0].at == pytest.approx(duration)
    assert isinstance(events[1], Delivered)
    assert events[1].frame.arbitration_id == 0x0C0
    assert events[1].at == pytest.approx(2 * duration + error_time)
    assert len(events) == 2
    assert wire.stats.error_frames == 1
    assert wire.stats.busy_s == pytest.approx(2 * duration + error_time)


def test_random_errors_are_seeded_and_every_frame_still_arrives_once() -> None:
    def run(seed: int) -> list[Event[str]]:
        wire = _wire(error_rate=0.3, seed=seed)
        for i in range(200):
            wire.push(0x100 + i % 7, False, bytes([i % 256]), "a", i * 1e-4)
        events = _run(wire, 0.2)
        assert wire.stats.error_frames == sum(isinstance(e, ErrorFrame) for e in events)
        return events

    events = run(3)
    assert events == run(3)  # same seed, same errors at the same times
    errors = sum(isinstance(e, ErrorFrame) for e in events)
    assert 20 < errors < 120  # a share near 0.3 of about 280 attempts, not none or all
    assert sorted(d.frame.seq for d in _delivered(events)) == list(range(1, 201))


frames = st.lists(
    st.tuples(
        st.integers(0, 0x7FF),
        st.binary(max_size=8),
        st.floats(0.0, 0.01, allow_nan=False),  # when sent, s
    ),
    min_size=1,
    max_size=40,
)


@given(frames)
def test_arbitration_and_timing_hold_for_any_traffic(
    offered: list[tuple[int, bytes, float]],
) -> None:
    """The wire advanced to each sending time, then the frames sent at that time pushed
    together (as the server does with the frames of one read): frames never overlap, none
    starts before it was sent, each takes its frame time, and whenever the bus frees the
    highest-priority waiting frame goes next."""
    wire = _wire()
    events: list[Event[str]] = []
    for sent in sorted({f[2] for f in offered}):
        events += wire.advance(sent)
        for frame_id, data, _ in (f for f in offered if f[2] == sent):
            wire.push(frame_id, False, data, "a", sent)
    events += wire.advance(1.0)
    got = _delivered(events)
    assert len(got) == len(offered)
    starts = [d.at - frame_time(d.frame.arbitration_id, d.frame.data, False, BITRATE) for d in got]
    previous_end = 0.0
    for i, (d, start) in enumerate(zip(got, starts, strict=True)):
        assert start >= d.frame.queued_at - 1e-12
        assert start >= previous_end - 1e-12
        waiting = [o for o in got[i + 1 :] if o.frame.queued_at <= start]
        assert all(o.frame > d.frame for o in waiting)  # by priority, then arrival
        previous_end = d.at
