"""``espsim dump`` prints each value at its signal's resolution, from the DBC's scale."""

from __future__ import annotations

import can
import pytest

from espsim.dbc import Codec
from espsim.hil.commands.dump import format_frame, format_value, signal_decimals


@pytest.mark.parametrize(
    ("scale", "offset", "decimals"),
    [(0.1, 0.0, 1), (0.05, 0.0, 2), (0.01, 0.0, 2), (0.2, 0.0, 1), (1, 0, 0), (20, 0, 0)],
)
def test_signal_decimals_follow_the_scale(scale: float, offset: float, decimals: int) -> None:
    assert signal_decimals(scale, offset) == decimals


def test_signal_decimals_take_the_offset_and_stop_somewhere() -> None:
    assert signal_decimals(1, -0.5) == 1
    assert signal_decimals(0.5, 0.25) == 2
    assert signal_decimals(1 / 3) == 9


def test_values_print_at_their_resolution() -> None:
    assert format_value(39.900000000000006, 1) == "39.9"
    assert format_value(0.30000000000000004, 2) == "0.30"
    assert format_value(-0.1, 1) == "-0.1"
    assert format_value(7, 0) == "7"
    assert format_value(3.14159, None) == "3.14159"  # an IEEE float signal: as it is


def test_dump_prints_the_steering_angle_at_the_dbc_resolution(codec: Codec) -> None:
    spec = codec.network.message("SAS_SteeringAngle")
    (angle,) = (s for s in spec.cantools_message.signals if s.name == "SAS_SteeringWheelAngle")
    assert signal_decimals(angle.scale, angle.offset) == 1
    raw = 399  # 39.9 deg, which decodes as 39.900000000000006
    assert raw * angle.scale != 39.9
    values = {s.name: 0 for s in spec.cantools_message.signals}
    values["SAS_SteeringWheelAngle"] = raw * angle.scale
    data = spec.cantools_message.encode(values, scaling=True, strict=False)
    msg = can.Message(arbitration_id=spec.frame_id, data=data, is_extended_id=False)
    line = format_frame(msg, codec, codec.receiver())
    assert " SAS_SteeringWheelAngle=39.9 deg " in line
