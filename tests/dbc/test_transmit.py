"""Transmit side: round trips at the range limits, range errors, counters, CRC, raw path."""

from __future__ import annotations

import math

import cantools.autosar.end_to_end as cantools_e2e
import pytest
from codec_strategies import corner_values, physical_values
from hypothesis import given
from hypothesis import strategies as st

from espsim.dbc import (
    Codec,
    EspsimError,
    MessageStatus,
    SignalError,
    SignalRangeError,
    UnknownMessageError,
)
from espsim.dbc.spec import MessageSpec

MESSAGE_NAMES = [spec.name for spec in Codec().network.messages if spec.e2e is not None]
"""The E2E-protected messages (the diagnostic DIAG_* frames carry ISO-TP, no E2E)."""


def _close(spec: MessageSpec, sent: dict[str, float], got: dict[str, float]) -> None:
    for sig in spec.signals:
        assert got[sig.name] == pytest.approx(sent[sig.name], abs=sig.scale / 2 + 1e-9), sig.name


@pytest.mark.parametrize("corner", ["min", "max", "alternate"])
@pytest.mark.parametrize("name", MESSAGE_NAMES)
def test_round_trip_at_range_limits(codec: Codec, name: str, corner: str) -> None:
    spec = codec.network.message(name)
    values = corner_values(spec, corner)
    tx, rx = codec.transmitter(), codec.receiver()
    frame = tx.encode(name, values)
    assert frame.arbitration_id == spec.frame_id and not frame.is_extended_id
    assert frame.dlc == spec.length
    assert rx.receive(frame, now=1.0) is MessageStatus.INITIAL
    _close(spec, values, rx[name].values)


@pytest.mark.parametrize("name", MESSAGE_NAMES)
@given(data=st.data())
def test_round_trip_of_random_values(codec: Codec, name: str, data: st.DataObject) -> None:
    spec = codec.network.message(name)
    values = data.draw(physical_values(spec))
    rx = codec.receiver()
    assert rx.receive(codec.transmitter().encode(name, values), now=0.0) is MessageStatus.INITIAL
    _close(spec, values, rx[name].values)


@pytest.mark.parametrize("name", MESSAGE_NAMES)
def test_values_beyond_the_limits_are_rejected_with_a_clear_message(
    codec: Codec, name: str
) -> None:
    spec = codec.network.message(name)
    tx = codec.transmitter()
    for sig in spec.signals:
        for bad in (sig.maximum + sig.scale, sig.minimum - sig.scale):
            values = corner_values(spec, "min")
            values[sig.name] = bad
            with pytest.raises(SignalRangeError) as info:
                tx.encode(name, values)
            text = str(info.value)
            assert f"{name}.{sig.name}" in text
            assert repr(bad) in text
            assert f"[{sig.minimum:g}, {sig.maximum:g}]" in text
            assert info.value.signal == sig.name and info.value.value == bad
    assert tx.next_counter(name) == 0, "a refused frame must not use up a counter value"


def test_out_of_range_example_text(codec: Codec) -> None:
    values = corner_values(codec.network.message("SAS_SteeringAngle"), "min")
    values["SAS_SteeringWheelAngle"] = 900.0
    with pytest.raises(
        SignalRangeError,
        match=r"SAS_SteeringAngle\.SAS_SteeringWheelAngle = "
        r"900\.0 deg is outside its allowed range \[-780, 780\] deg",
    ):
        codec.transmitter().encode("SAS_SteeringAngle", values)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_rejected(codec: Codec, bad: float) -> None:
    values = corner_values(codec.network.message("IMU_YawRateAccel"), "min")
    values["IMU_YawRate"] = bad
    with pytest.raises(SignalRangeError, match="IMU_YawRate"):
        codec.transmitter().encode("IMU_YawRateAccel", values)


def test_signal_set_errors_name_the_signals(codec: Codec) -> None:
    tx = codec.transmitter()
    values = corner_values(codec.network.message("ESP_BrakeRequest"), "min")
    missing = dict(values)
    del missing["BrkReq_PressureRR"]
    with pytest.raises(SignalError, match="ESP_BrakeRequest: missing BrkReq_PressureRR"):
        tx.encode("ESP_BrakeRequest", missing)
    with pytest.raises(SignalError, match="unknown Bogus"):
        tx.encode("ESP_BrakeRequest", {**values, "Bogus": 1.0})
    with pytest.raises(SignalError, match="BrkReq_Counter filled in by the codec"):
        tx.encode("ESP_BrakeRequest", {**values, "BrkReq_Counter": 3})
    with pytest.raises(SignalError, match="'Maybe' is not a named value"):
        tx.encode("ESP_BrakeRequest", {**values, "BrkReq_ControlFL": "Maybe"})


def test_unknown_message_is_a_lookup_error(codec: Codec) -> None:
    with pytest.raises(UnknownMessageError) as info:
        codec.transmitter().encode("NoSuchMessage", {})
    assert isinstance(info.value, LookupError) and isinstance(info.value, EspsimError)
    assert "NoSuchMessage" in str(info.value)


def test_named_values_encode(codec: Codec) -> None:
    tx, rx = codec.transmitter(), codec.receiver()
    spec = codec.network.message("WSS_WheelSpeeds")
    values: dict[str, float | str] = {s.name: 50.0 for s in spec.signals}
    values["WSS_SpeedRL"] = "Invalid"
    assert rx.receive(tx.encode("WSS_WheelSpeeds", values), 0.0) is MessageStatus.INITIAL
    got = rx["WSS_WheelSpeeds"].values
    assert got["WSS_SpeedFL"] == pytest.approx(50.0)
    assert got["WSS_SpeedRL"] == spec.signal("WSS_SpeedRL").to_physical(8191)


@pytest.mark.parametrize("name", MESSAGE_NAMES)
def test_counter_advances_wraps_and_crc_matches_cantools(codec: Codec, name: str) -> None:
    spec = codec.network.message(name)
    assert spec.e2e is not None
    tx = codec.transmitter()
    values = corner_values(spec, "alternate")
    for i in range(40):
        frame = tx.encode(name, values)
        assert frame.data[1] & 0x0F == i % 16
        data_id = spec.e2e.data_ids[i % 16]
        expected = cantools_e2e.compute_profile2_crc(bytes(frame.data), data_id)
        assert frame.data[0] == expected
        assert cantools_e2e.check_profile2_crc(bytes(frame.data), data_id)


def test_counters_are_per_message_and_per_transmitter(codec: Codec) -> None:
    tx = codec.transmitter()
    sas = corner_values(codec.network.message("SAS_SteeringAngle"), "min")
    tx.encode("SAS_SteeringAngle", sas)
    tx.encode("SAS_SteeringAngle", sas)
    assert tx.next_counter("SAS_SteeringAngle") == 2
    assert tx.last_counter("SAS_SteeringAngle") == 1
    assert tx.next_counter("IMU_YawRateAccel") == 0
    assert codec.transmitter().next_counter("SAS_SteeringAngle") == 0
    tx.skip_counter("SAS_SteeringAngle", 15)
    assert tx.next_counter("SAS_SteeringAngle") == 1


def test_timestamp_is_passed_through(codec: Codec) -> None:
    values = corner_values(codec.network.message("SAS_SteeringAngle"), "min")
    assert codec.transmitter().encode("SAS_SteeringAngle", values, timestamp=12.5).timestamp == 12.5


class TestRawPath:
    def test_out_of_range_raw_value_with_valid_e2e(self, codec: Codec) -> None:
        tx, rx = codec.transmitter(), codec.receiver()
        frame = tx.encode_raw(
            "SAS_SteeringAngle", raw={"SAS_SteeringWheelAngle": 7801, "SAS_Valid": 1}
        )
        assert rx.receive(frame, 0.0) is MessageStatus.OUT_OF_RANGE

    def test_physical_values_are_not_range_checked(self, codec: Codec) -> None:
        tx = codec.transmitter()
        frame = tx.encode_raw("SAS_SteeringAngle", {"SAS_SteeringWheelAngle": 1000.0})
        spec = codec.network.message("SAS_SteeringAngle")
        decoded = spec.cantools_message.decode(bytes(frame.data), decode_choices=False)
        assert decoded["SAS_SteeringWheelAngle"] == pytest.approx(1000.0)

    def test_chosen_counter_does_not_advance_the_sequence(self, codec: Codec) -> None:
        tx = codec.transmitter()
        frame = tx.encode_raw("IMU_YawRateAccel", counter=9)
        assert frame.data[1] & 0x0F == 9
        assert tx.next_counter("IMU_YawRateAccel") == 0
        assert tx.encode_raw("IMU_YawRateAccel").data[1] & 0x0F == 0
        assert tx.next_counter("IMU_YawRateAccel") == 1

    def test_forced_crc(self, codec: Codec) -> None:
        tx = codec.transmitter()
        good = tx.encode_raw("IMU_YawRateAccel", counter=3)
        bad = tx.encode_raw("IMU_YawRateAccel", counter=3, crc=good.data[0] ^ 0x55)
        assert bad.data[0] == good.data[0] ^ 0x55 and bad.data[1:] == good.data[1:]

    def test_raw_value_must_fit_its_bits(self, codec: Codec) -> None:
        with pytest.raises(SignalError, match=r"raw value 4096 does not fit in 12 unsigned"):
            codec.transmitter().encode_raw("ESP_BrakeRequest", raw={"BrkReq_PressureFL": 4096})
        with pytest.raises(SignalError, match="no payload signal"):
            codec.transmitter().encode_raw("ESP_BrakeRequest", raw={"Nope": 1})
        with pytest.raises(SignalError, match="counter 16"):
            codec.transmitter().encode_raw("ESP_BrakeRequest", counter=16)
