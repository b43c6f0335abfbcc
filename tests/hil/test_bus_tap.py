"""The bus server records inside itself (``espsim bus --record``): every frame of one channel
as it delivers it, with the timestamp its clients get."""

from __future__ import annotations

from pathlib import Path

import can
from waiting import wait_until

from espsim.hil.bus.server import BusServer
from espsim.hil.bus.tap import FrameTap
from espsim.hil.report.recorder import open_log


def _client(srv: BusServer, channel: str) -> can.BusABC:
    return can.Bus(interface="socketcand", channel=channel, host="127.0.0.1", port=srv.port)


def test_a_tap_records_its_channel_as_the_clients_receive_it(tmp_path: Path) -> None:
    path = tmp_path / "bus.log"
    writer = open_log(path)
    assert writer is not None
    tap = FrameTap("rec", writer)
    sent = [
        can.Message(arbitration_id=0x0B0, data=bytes(range(8)), is_extended_id=False),
        can.Message(arbitration_id=0x12345678, data=b"\xff", is_extended_id=True),
        can.Message(arbitration_id=0x001, data=b"", is_extended_id=False),
    ]
    with BusServer(port=0) as server:
        server.taps.append(tap)
        a, b, other = _client(server, "rec"), _client(server, "rec"), _client(server, "other")
        try:
            for msg in sent:
                a.send(msg)
            other.send(can.Message(arbitration_id=0x7FF, data=b"\x01", is_extended_id=False))
            got = [b.recv(2.0) for _ in sent]
            wait_until(
                lambda: server.stats()["channels"].get("other", {}).get("frames_in") == 1,
                5.0,
                "the other channel's frame at the server",
            )
        finally:
            for bus in (a, b, other):
                bus.shutdown()
    tap.stop()
    recorded = list(can.LogReader(str(path)))
    assert tap.frames == len(sent)  # the other channel is not recorded
    key = [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in sent]
    assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in recorded] == key
    # the clients' time (microseconds on the wire) is the recording's
    assert [round(m.timestamp, 6) for m in got] == [round(m.timestamp, 6) for m in recorded]  # type: ignore[union-attr]


def test_a_log_that_cannot_be_written_is_a_clear_error(tmp_path: Path) -> None:
    import pytest

    from espsim.dbc.errors import EspsimError

    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(EspsimError, match="cannot write the log"):
        open_log(blocker / "run.log")
