"""The broadcast manager of one client (hil/bus/bcm.py) on a stepped clock, without sockets:
what the conformance suite cannot reach in reasonable time."""

from __future__ import annotations

from espsim.hil.bus.bcm import MAX_CATCH_UP, Bcm
from espsim.hil.bus.protocol import Add, Filter


def test_a_late_caller_gets_the_missed_sends_up_to_a_limit_then_the_timer_skips_ahead() -> None:
    bcm = Bcm()
    assert bcm.add(Add(0.001, 0x123, False, b"\x01"), now=0.0) == (0x123, False, b"\x01", 0.0)
    sends, passed = bcm.due(0.0105)
    assert [round(at, 6) for *_, at in sends] == [round(0.001 * k, 6) for k in range(1, 11)]
    assert passed == []
    sends, _ = bcm.due(100.0)  # 100 000 sends late
    assert len(sends) == MAX_CATCH_UP
    assert [round(at, 6) for *_, at in sends[:2]] == [0.011, 0.012]
    deadline = bcm.next_deadline()
    assert deadline is not None and 100.0 < deadline <= 100.001 + 1e-9


def test_an_add_without_interval_sends_once() -> None:
    bcm = Bcm()
    bcm.add(Add(0.0, 0x10, True, b""), now=5.0)
    assert bcm.next_deadline() is None
    assert bcm.due(1e9) == ([], [])


def test_throttle_restarts_while_changes_keep_coming_and_stops_when_they_do_not() -> None:
    """The kernel's throttle timer: restarted after a flush that sent something; stopped (and
    the next frame passes at once) after one that had nothing to send."""
    bcm = Bcm()
    bcm.set_filter(Filter(1.0, 0x5, False, ()))
    assert bcm.receive(0x5, False, b"\x01", 0.0)
    assert not bcm.receive(0x5, False, b"\x02", 0.5)
    assert bcm.due(1.0) == ([], [(0x5, False, b"\x02", 0.5)])
    assert not bcm.receive(0x5, False, b"\x03", 1.5)  # inside the restarted period
    assert bcm.due(2.0) == ([], [(0x5, False, b"\x03", 1.5)])
    assert bcm.due(3.0) == ([], [])  # nothing new: the timer stops
    assert bcm.next_deadline() is None
    assert bcm.receive(0x5, False, b"\x04", 3.2)  # and the next passes at once
