"""The codec scales signals itself and lets cantools pack and unpack raw values: frames and
decoded values must be cantools' scaled ones to the bit (same bytes, same values, same types)."""

from __future__ import annotations

import math

import pytest
from codec_strategies import physical_values
from hypothesis import given
from hypothesis import strategies as st

from espsim.dbc import Codec
from espsim.dbc.spec import SignalSpec

NETWORK = Codec().network
MESSAGE_NAMES = [spec.name for spec in NETWORK.messages]
SIGNALS = [(spec.name, sig) for spec in NETWORK.messages for sig in spec.signals]


def _cantools_signal(message: str, sig: SignalSpec):  # type: ignore[no-untyped-def]
    return NETWORK.message(message).cantools_message.get_signal_by_name(sig.name)


@pytest.mark.parametrize(("message", "sig"), SIGNALS, ids=lambda x: getattr(x, "name", x))
def test_every_raw_value_decodes_as_cantools_scales_it(message: str, sig: SignalSpec) -> None:
    spec = NETWORK.message(message)
    conversion = _cantools_signal(message, sig).conversion
    step = max(1, (sig.raw_max - sig.raw_min) // 4096)
    raws = {*range(sig.raw_min, sig.raw_max + 1, step), sig.raw_max, 0, 1, -1}
    for raw in sorted(r for r in raws if sig.raw_min <= r <= sig.raw_max):
        raw_frame: dict[str, int] = {s.name: 0 for s in spec.signals} | {sig.name: raw}
        ours = spec.scale_in_place(raw_frame)[sig.name]
        theirs = conversion.raw_to_scaled(raw, False)
        assert type(ours) is type(theirs), (raw, ours, theirs)
        assert math.copysign(1.0, ours) == math.copysign(1.0, theirs)
        assert ours == theirs, raw


@pytest.mark.parametrize(("message", "sig"), SIGNALS, ids=lambda x: getattr(x, "name", x))
def test_physical_values_encode_to_cantools_raw_values(message: str, sig: SignalSpec) -> None:
    conversion = _cantools_signal(message, sig).conversion
    plan = {p[0]: p for p in NETWORK.message(message).encode_plan}
    _, low, high, scale, offset = plan[sig.name]
    values = [low, high, 0.0, sig.minimum, sig.maximum]
    # exact raw steps, half steps (ties round to even) and values between them
    for k in range(-40, 41):
        base = sig.to_physical(round((sig.minimum - sig.offset) / sig.scale) + k)
        values += [base, base + sig.scale / 2, base + sig.scale * 0.37, base - sig.scale * 0.5]
    for value in values:
        if not low <= value <= high:
            continue
        assert round((value - offset) / scale) == conversion.numeric_scaled_to_raw(value), value
    if sig.integer and low <= 1 <= high:  # an int value (a flag, an enum) as the nodes send it
        assert round((1 - offset) / scale) == conversion.numeric_scaled_to_raw(1)


@pytest.mark.parametrize("name", MESSAGE_NAMES)
@given(data=st.data())
def test_frames_and_decoded_values_are_cantools_own(name: str, data: st.DataObject) -> None:
    spec = NETWORK.message(name)
    values = data.draw(physical_values(spec))
    jitter = data.draw(st.floats(-0.49, 0.49))
    sigs = {s.name: s for s in spec.signals}
    values = {
        k: min(max(v + jitter * sigs[k].scale, sigs[k].minimum), sigs[k].maximum)
        for k, v in values.items()
    }
    codec = Codec()
    frame = codec.transmitter().encode(name, values)
    full = dict(values)
    message = spec.cantools_message
    if spec.e2e is not None:
        full[spec.counter_signal] = 0  # type: ignore[index]
        full[spec.crc_signal] = frame.data[0]  # type: ignore[index]
    assert bytes(frame.data) == message.encode(full, strict=False)
    rx = codec.receiver()
    rx.receive(frame, now=0.0)
    got = rx[name].values
    expected = message.decode(bytes(frame.data), decode_choices=False)
    assert list(got) == list(expected)
    assert [(type(v), v) for v in got.values()] == [(type(v), v) for v in expected.values()]
