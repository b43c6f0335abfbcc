"""The fault vocabulary: one immutable class per kind, a registry by name, clear errors."""

from __future__ import annotations

import dataclasses
import math

import pytest

from espsim.dbc import Codec
from espsim.hil.testing.faults import (
    FAULTS,
    Babble,
    BitFlip,
    BusOff,
    Delay,
    Drop,
    FaultError,
    Freeze,
    FreezeCounter,
    Noise,
    Offset,
    SignalFault,
    StuckAt,
    make_fault,
)
from espsim.hil.testing.injector import FaultInjector, ScheduledFault


def test_the_registry_names_every_kind_once() -> None:
    assert list(FAULTS) == [
        "drop",
        "delay",
        "freeze_counter",
        "corrupt_crc",
        "bit_flip",
        "value",
        "freeze",
        "offset",
        "gain",
        "random",
        "babble",
        "bus_off",
    ]
    assert all(cls.kind == name for name, cls in FAULTS.items())
    assert FAULTS["value"] is StuckAt and FAULTS["random"] is Noise


def test_make_fault_by_name() -> None:
    fault = make_fault(
        "offset", message="IMU_YawRateAccel", signal="IMU_YawRate", offset=20.0, start_s=1.0
    )
    assert fault == Offset(
        message="IMU_YawRateAccel", signal="IMU_YawRate", offset=20.0, start_s=1.0
    )
    with pytest.raises(FaultError, match=r"unknown fault 'stuck'; kinds: drop, delay, "):
        make_fault("stuck", message="X", start_s=0.0)
    with pytest.raises(FaultError, match=r"delay fault: .*delay_s"):
        make_fault("delay", message="WSS_WheelSpeeds", start_s=0.0)


def test_faults_are_immutable() -> None:
    fault = Drop(message="SAS_SteeringAngle", start_s=1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fault.start_s = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (
            lambda: Drop(message="SAS_SteeringAngle", start_s=0.0, duration_s=0.0),
            r"drop fault: duration_s must be > 0 s, got 0\.0",
        ),
        (
            lambda: Drop(message="SAS_SteeringAngle", start_s=0.0, count=0),
            r"drop fault: count must be a whole number >= 1, got 0",
        ),
        (
            lambda: Drop(message="SAS_SteeringAngle", start_s=math.nan),
            r"drop fault: start_s must be a finite number, got nan",
        ),
        (
            lambda: Delay(message="WSS_WheelSpeeds", delay_s=-0.004, start_s=0.0),
            r"delay fault: delay_s must be >= 0, got -0\.004",
        ),
        (
            lambda: BitFlip(message="WSS_WheelSpeeds", bit=-1, start_s=0.0),
            r"bit_flip fault: bit must be a payload bit number >= 0, got -1",
        ),
        (
            lambda: StuckAt(
                message="SAS_SteeringAngle",
                signal="SAS_SteeringWheelAngle",
                value="high",
                start_s=0.0,
            ),
            r"value fault: value must be a finite number, got 'high'",
        ),  # type: ignore[arg-type]
        (
            lambda: Freeze(
                message="SAS_SteeringAngle",
                signal="SAS_SteeringWheelAngle",
                counter="hold",
                start_s=0.0,
            ),
            r"freeze fault: counter must be 'continue' or 'freeze', got 'hold'",
        ),  # type: ignore[arg-type]
        (
            lambda: Noise(message="IMU_YawRateAccel", signal="IMU_YawRate", std=-1.0, start_s=0.0),
            r"random fault: std must be >= 0, got -1\.0",
        ),
        (
            lambda: Babble(frame_id=0x20000000, start_s=0.0),
            r"babble fault: frame_id must be a CAN identifier .*, got 536870912",
        ),
        (lambda: Babble(data=bytes(9), start_s=0.0), r"babble fault: data must be at most 8 bytes"),
        (lambda: BusOff(node="", start_s=0.0), r"bus_off fault: node must be a name, got ''"),
    ],
)
def test_a_bad_parameter_names_the_fault_and_the_value(make: object, expected: str) -> None:
    with pytest.raises(FaultError, match=expected):
        make()  # type: ignore[operator]


def test_the_injector_checks_the_fault_against_the_dbc(codec: Codec) -> None:
    injector = FaultInjector(codec)
    with pytest.raises(FaultError, match=r"bit_flip fault: bit must be below 64 .*, got 64"):
        injector.add(BitFlip(message="WSS_WheelSpeeds", bit=64, start_s=0.0))
    with pytest.raises(LookupError, match="no signal 'Nope'"):
        injector.add(Offset(message="IMU_YawRateAccel", signal="Nope", offset=1.0, start_s=0.0))
    with pytest.raises(ValueError, match="no messages are sent by node 'ABS'"):
        injector.add(BusOff(node="ABS", start_s=0.0))
    with pytest.raises(FaultError, match="not a fault the injector knows"):
        injector.add(SignalFault(message="IMU_YawRateAccel", signal="IMU_YawRate", start_s=0.0))
    assert injector.faults == []


def test_what_a_fault_has_done_is_kept_beside_it_not_in_it(codec: Codec) -> None:
    """The counter a ``freeze_counter`` repeats is the injector's, so one fault can be
    scheduled twice without the second seeing the first's frozen counter."""
    from espsim.dbc.e2e import COUNTER_BYTE, COUNTER_MASK
    from espsim.hil.testing.faults import FaultInjector as Reexported

    assert Reexported is FaultInjector

    def counter(msg: object) -> int:
        return msg.data[COUNTER_BYTE] & COUNTER_MASK  # type: ignore[attr-defined,no-any-return]

    fault = FreezeCounter(message="IMU_YawRateAccel", start_s=0.0, count=2)
    tx = codec.transmitter()
    values = {s.name: 0.0 for s in codec.network.message("IMU_YawRateAccel").signals}
    sent_counters = []
    for _ in range(2):  # the transmitter's counter runs on: the second run starts at 3
        injector = FaultInjector(codec)
        scheduled = injector.add(fault)
        assert isinstance(scheduled, ScheduledFault) and scheduled.fault is fault
        sent = [tx.encode("IMU_YawRateAccel", values) for _ in range(3)]
        out = [injector(m, 0.01 * i) for i, m in enumerate(sent)]
        assert [counter(m) for m in out] == [counter(sent[0])] * 2 + [counter(sent[2])]
        assert scheduled.hits == 2
        sent_counters.append(counter(sent[0]))
    assert sent_counters == [0, 3]
    assert fault == FreezeCounter(message="IMU_YawRateAccel", start_s=0.0, count=2)
