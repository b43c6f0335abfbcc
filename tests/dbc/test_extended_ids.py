"""Extended (29-bit, CAN 2.0B) identifiers in a third-party DBC are valid: they load, encode,
decode and are told apart from a standard identifier of the same number."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from espsim.dbc import Codec
from espsim.dbc.errors import NetworkDefinitionError
from espsim.dbc.receive import MessageStatus
from espsim.hil.cli import main
from espsim.hil.commands.dump import format_frame

DBC = """VERSION ""

NS_ :

BS_:

BU_: A B

BO_ 2147484160 EngineData: 8 A
 SG_ Speed : 0|16@1+ (0.01,0) [0|655.35] "km/h" B

BO_ 512 Std200: 8 A
 SG_ Torque : 0|16@1+ (1,0) [0|65535] "Nm" B

BO_ 2565799678 J1939Msg: 8 A
 SG_ Temp : 0|8@1+ (1,-40) [-40|215] "degC" B
"""


@pytest.fixture
def third_party(tmp_path: Path) -> Path:
    path = tmp_path / "third_party.dbc"
    path.write_text(DBC)
    return path


def test_extended_and_standard_0x200_are_two_messages(third_party: Path) -> None:
    network = Codec(third_party).network
    extended = network.by_frame_id(0x200, extended=True)
    standard = network.by_frame_id(0x200)
    assert extended is not None and extended.name == "EngineData" and extended.is_extended
    assert standard is not None and standard.name == "Std200" and not standard.is_extended
    j1939 = network.by_frame_id(0x18EEFEFE, extended=True)
    assert j1939 is not None and network.by_frame_id(0x18EEFEFE) is None


def test_an_extended_message_round_trips_and_is_not_taken_for_the_standard_one(
    third_party: Path,
) -> None:
    codec = Codec(third_party)
    frame = codec.transmitter().encode("EngineData", {"Speed": 88.5})
    assert frame.is_extended_id and frame.arbitration_id == 0x200
    rx = codec.receiver()
    assert rx.receive(frame, 0.0) is MessageStatus.OK
    assert rx.value("EngineData", "Speed") == pytest.approx(88.5)
    assert rx["Std200"].status is MessageStatus.NO_DATA
    plain = can.Message(arbitration_id=0x200, data=bytes(8), is_extended_id=False)
    assert rx.receive(plain, 0.01) is MessageStatus.OK
    assert rx.value("Std200", "Torque") == 0
    assert "EngineData Speed=88.50 km/h" in format_frame(frame, codec, codec.receiver())


def test_the_table_shows_extended_ids_with_29_bits(
    third_party: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["dbc", "--dbc", str(third_party)]) == 0
    out = capsys.readouterr().out
    assert "0x00000200  EngineData" in out and "0x200       Std200" in out
    assert "0x18EEFEFE  J1939Msg" in out


def test_a_standard_id_beyond_11_bits_is_still_refused(tmp_path: Path) -> None:
    path = tmp_path / "bad.dbc"
    path.write_text(DBC.replace("BO_ 512 Std200", "BO_ 2048 Std800"))
    with pytest.raises(
        NetworkDefinitionError, match=r"bad\.dbc: .*0x800 is more than 11 bits in message Std800"
    ):
        Codec(path)
