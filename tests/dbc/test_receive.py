"""Receive side: E2E checks, counter sequence, timeouts, DLC, unknown IDs; never raises."""

from __future__ import annotations

import can
import pytest
from codec_strategies import corner_values, physical_values
from hypothesis import given
from hypothesis import strategies as st

from espsim.dbc import Codec, MessageStatus, Transmitter
from espsim.dbc.raw import frame, with_bit_flipped, with_crc_corrupted, with_dlc

MESSAGE_NAMES = [spec.name for spec in Codec().network.messages if spec.e2e is not None]
"""The E2E-protected messages (the diagnostic DIAG_* frames carry ISO-TP, no E2E)."""
SAS = "SAS_SteeringAngle"


def _sas(tx: Transmitter, angle: float) -> can.Message:
    return tx.encode(
        SAS, {"SAS_Valid": 1, "SAS_SteeringWheelAngle": angle, "SAS_SteeringWheelSpeed": 0.0}
    )


@pytest.mark.parametrize("name", MESSAGE_NAMES)
@given(data=st.data())
def test_every_single_bit_corruption_is_detected(
    codec: Codec, name: str, data: st.DataObject
) -> None:
    spec = codec.network.message(name)
    tx, rx = codec.transmitter(), codec.receiver()
    good = tx.encode(name, data.draw(physical_values(spec)))
    assert rx.receive(good, 0.00) is MessageStatus.INITIAL
    before = dict(rx[name].values)
    nxt = tx.encode(name, data.draw(physical_values(spec)))
    bit = data.draw(st.integers(0, 8 * spec.length - 1), label="bit")
    assert rx.receive(with_bit_flipped(nxt, bit), 0.01) is MessageStatus.WRONG_CRC
    assert rx[name].values == before, "corrupted data must not be used"
    assert not rx[name].usable


def test_all_single_bit_flips_exhaustively(codec: Codec) -> None:
    for spec in codec.network.messages:
        if spec.e2e is None:  # the diagnostic frames: ISO-TP, no CRC to detect a flip
            continue
        tx = codec.transmitter()
        good = tx.encode(spec.name, corner_values(spec, "alternate"))
        for bit in range(8 * spec.length):
            rx = codec.receiver()
            assert rx.receive(with_bit_flipped(good, bit), 0.0) is MessageStatus.WRONG_CRC, (
                spec.name,
                bit,
            )


def test_frame_replayed_on_another_id_fails_the_crc(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    sas = _sas(tx, 10.0)
    spoofed = frame(codec.network.message("IMU_YawRateAccel").frame_id, sas.data)
    assert rx.receive(spoofed, 0.0) is MessageStatus.WRONG_CRC


def test_corrupted_crc(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    assert rx.receive(with_crc_corrupted(_sas(tx, 1.0)), 0.0) is MessageStatus.WRONG_CRC
    assert rx[SAS].status is MessageStatus.WRONG_CRC
    assert rx[SAS].counts[MessageStatus.WRONG_CRC] == 1
    assert rx[SAS].timestamp is None


def test_repeated_counter_is_detected_and_its_data_dropped(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    assert rx.receive(_sas(tx, 1.0), 0.00) is MessageStatus.INITIAL
    again = tx.encode_raw(
        SAS, {"SAS_SteeringWheelAngle": 2.0, "SAS_Valid": 1}, counter=tx.last_counter(SAS)
    )
    assert rx.receive(again, 0.01) is MessageStatus.REPEATED
    assert rx.value(SAS, "SAS_SteeringWheelAngle") == pytest.approx(1.0)
    assert rx.receive(_sas(tx, 3.0), 0.02) is MessageStatus.OK
    assert rx.value(SAS, "SAS_SteeringWheelAngle") == pytest.approx(3.0)


def test_skipped_counters(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    rx.receive(_sas(tx, 1.0), 0.00)
    tx.skip_counter(SAS, 1)  # one frame lost
    assert rx.receive(_sas(tx, 2.0), 0.02) is MessageStatus.LOST_FRAMES
    assert rx[SAS].usable and rx[SAS].lost_frames == 1
    assert rx.value(SAS, "SAS_SteeringWheelAngle") == pytest.approx(2.0)
    tx.skip_counter(SAS, 2)  # two lost: MaxDeltaCounterInit 2, widened by one per check
    assert rx.receive(_sas(tx, 3.0), 0.03) is MessageStatus.LOST_FRAMES
    assert rx[SAS].lost_frames == 3
    tx.skip_counter(SAS, 3)  # delta 4: wrong sequence, data discarded, resynchronised on it
    assert rx.receive(_sas(tx, 4.0), 0.04) is MessageStatus.WRONG_SEQUENCE
    assert rx.value(SAS, "SAS_SteeringWheelAngle") == pytest.approx(3.0)
    assert not rx[SAS].usable
    # SyncCounterInit (2) frames in sequence are SYNC: values kept, not usable
    for k, angle in enumerate((5.0, 6.0)):
        assert rx.receive(_sas(tx, angle), 0.05 + 0.01 * k) is MessageStatus.SYNC
        assert not rx[SAS].usable
    assert rx.receive(_sas(tx, 7.0), 0.07) is MessageStatus.OK
    assert rx[SAS].usable
    assert rx.value(SAS, "SAS_SteeringWheelAngle") == pytest.approx(7.0)


def test_counter_wraps_from_15_to_0(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    statuses = [rx.receive(_sas(tx, 0.0), i * 0.01) for i in range(40)]
    assert statuses == [MessageStatus.INITIAL] + [MessageStatus.OK] * 39
    assert rx[SAS].lost_frames == 0


def test_timeout_after_exactly_the_configured_time(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver(timeouts={SAS: 0.25})
    rx.receive(_sas(tx, 1.0), now=0.5)
    assert rx.update(0.75) == []  # exactly the timeout: not yet
    assert rx[SAS].status is MessageStatus.INITIAL
    expired = rx.update(0.750001)
    assert [s.name for s in expired] == [SAS]
    assert rx[SAS].status is MessageStatus.TIMEOUT and not rx[SAS].usable
    assert rx.update(0.9) == [], "a timeout is reported once"
    assert rx[SAS].counts[MessageStatus.TIMEOUT] == 1
    # the checks without new data widened MaxDeltaCounter to 15 and exceeded
    # MaxNoNewOrRepeatedData: the jumped counter is taken, as SYNC, then 2 more SYNC frames
    tx.skip_counter(SAS, 7)
    assert rx.receive(_sas(tx, 2.0), now=1.0) is MessageStatus.SYNC
    assert rx.receive(_sas(tx, 2.0), now=1.01) is MessageStatus.SYNC
    assert rx.receive(_sas(tx, 2.0), now=1.02) is MessageStatus.SYNC
    assert rx.receive(_sas(tx, 2.0), now=1.03) is MessageStatus.OK


def test_default_timeout_is_three_cycles(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    assert rx[SAS].timeout_s == pytest.approx(0.030)
    assert rx["ESP_Status"].timeout_s == pytest.approx(0.060)
    rx.receive(_sas(tx, 1.0), now=10.0)
    rx.update(10.0 + 0.030 - 1e-6)
    assert rx[SAS].status is MessageStatus.INITIAL
    rx.update(10.0 + 0.030 + 1e-6)
    assert rx[SAS].status is MessageStatus.TIMEOUT


def test_a_message_never_received_has_no_data_and_no_timeout(codec: Codec) -> None:
    rx = codec.receiver()
    assert rx.update(100.0) == []
    assert rx[SAS].status is MessageStatus.NO_DATA
    with pytest.raises(LookupError, match="no data accepted yet"):
        rx.value(SAS, "SAS_SteeringWheelAngle")


def test_timeout_configuration_errors(codec: Codec) -> None:
    with pytest.raises(LookupError, match="Nope"):
        codec.receiver(timeouts={"Nope": 1.0})
    with pytest.raises(ValueError, match="must be > 0"):
        codec.receiver(timeouts={SAS: 0.0})


@pytest.mark.parametrize("dlc", [0, 1, 7])
def test_wrong_dlc(codec: Codec, dlc: int) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    rx.receive(_sas(tx, 1.0), 0.0)
    assert rx.receive(with_dlc(_sas(tx, 2.0), dlc), 0.01) is MessageStatus.WRONG_DLC
    assert rx.value(SAS, "SAS_SteeringWheelAngle") == pytest.approx(1.0)
    assert rx[SAS].counts[MessageStatus.WRONG_DLC] == 1


def test_unknown_extended_error_and_remote_frames_are_counted(codec: Codec) -> None:
    rx = codec.receiver()
    assert rx.receive(frame(0x123, b"\x00" * 8), 0.0) is None
    assert rx.receive(frame(0x123, b"\x01"), 0.0) is None
    sas_id = codec.network.message(SAS).frame_id
    ext = can.Message(arbitration_id=sas_id, data=bytes(8), is_extended_id=True)
    assert rx.receive(ext, 0.0) is None
    assert rx.receive(can.Message(is_error_frame=True), 0.0) is None
    assert (
        rx.receive(
            can.Message(arbitration_id=sas_id, is_remote_frame=True, is_extended_id=False), 0.0
        )
        is None
    )
    assert rx.unknown_frames == {0x123: 2, sas_id: 1}
    assert rx.error_frames == 1 and rx.remote_frames == 1
    assert rx[SAS].status is MessageStatus.NO_DATA
    assert rx.summary()["unknown_frames"] == {"0x123": 2, f"0x{sas_id:03X}": 1}


def test_out_of_range_raw_values_are_dropped(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    state = tx.encode_raw("ESP_Status", raw={"ESP_State": 6})
    assert rx.receive(state, 0.0) is MessageStatus.OUT_OF_RANGE
    assert rx["ESP_Status"].values == {}
    ok = tx.encode_raw("ESP_Status", raw={"ESP_State": 2})
    assert rx.receive(ok, 0.02) is MessageStatus.OK
    assert rx.value("ESP_Status", "ESP_State") == 2


@given(
    arbitration_id=st.integers(0, 0x7FF),
    data=st.binary(min_size=0, max_size=8),
    known=st.booleans(),
)
def test_garbage_never_raises(codec: Codec, arbitration_id: int, data: bytes, known: bool) -> None:
    rx = codec.receiver()
    if known:
        arbitration_id = codec.network.messages[arbitration_id % len(codec.network)].frame_id
    verdict = rx.receive(frame(arbitration_id, data), 0.0)
    assert verdict is None or isinstance(verdict, MessageStatus)
    spec = codec.network.by_frame_id(arbitration_id)
    if known and spec is not None and len(data) == spec.length and verdict is MessageStatus.OK:
        if spec.e2e is None:  # a diagnostic frame: any 8 bytes are an ISO-TP frame
            assert spec.name.startswith("DIAG_")
        else:
            assert spec.e2e.crc(data) == data[0]


def test_summary_counts_every_verdict(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    rx.receive(_sas(tx, 0.0), 0.00)
    rx.receive(with_crc_corrupted(_sas(tx, 0.0)), 0.01)
    rx.receive(_sas(tx, 0.0), 0.02)
    summary = rx.summary()["messages"][SAS]  # type: ignore[index]
    assert summary == {
        "status": "lost frames",
        "lost_frames": 1,
        "initial": 1,
        "wrong crc": 1,
        "lost frames": 1,
        "e2e_state": "valid",
        "e2e_invalid_entries": 0,
    }
