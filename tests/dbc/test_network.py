"""The DBC checks itself: the network contract of issue 2, item 2."""

from __future__ import annotations

import os
import re
from pathlib import Path

import cantools
import pytest

from espsim import dbc
from espsim.dbc import DBC_PATH, Codec, NetworkDefinitionError
from espsim.dbc.receive import MessageStatus
from espsim.dbc.spec import MessageSpec

NODES = {"ESP", "SAS", "IMU", "WSS", "HCU", "EMS", "DIAG"}

# (message, sender, receivers that must be included, cycle time in s); 8 bytes unless in SHORT
MESSAGES = [
    ("SAS_SteeringAngle", "SAS", {"ESP"}, 0.010),
    ("WSS_WheelSpeeds", "WSS", {"ESP"}, 0.010),
    ("IMU_YawRateAccel", "IMU", {"ESP"}, 0.010),
    ("ESP_BrakeRequest", "ESP", {"HCU"}, 0.010),
    ("HCU_BrakePressure", "HCU", {"ESP"}, 0.010),
    ("ESP_Status", "ESP", NODES - {"ESP", "EMS"}, 0.020),
    ("ESP_Monitor", "ESP", {"DIAG"}, 0.100),
    ("ESP_EngineRequest", "ESP", {"EMS"}, 0.010),
    ("EMS_EngineTorque", "EMS", {"ESP"}, 0.010),
]
SHORT = {"ESP_EngineRequest": 4}  # a reduction and a flag: 4 bytes keep the bus below 20 %
COUNTS = {"ESP_ActiveDTCs", "ESPMon_OverrunCount"}  # plain counts: no unit
COUNTS |= {f"{m}Auth_{s}" for m in ("BrkReq", "EngReq") for s in ("Freshness", "MAC")}  # SecOC

# (message, signal, coarsest resolution, physical range it must cover, signed)
RESOLUTIONS = [
    ("SAS_SteeringAngle", "SAS_SteeringWheelAngle", 0.1, (-780.0, 780.0), True),
    ("IMU_YawRateAccel", "IMU_YawRate", 0.01, (-150.0, 150.0), True),
    ("IMU_YawRateAccel", "IMU_LatAccel", 0.01, (-20.0, 20.0), True),
    ("IMU_YawRateAccel", "IMU_LongAccel", 0.01, (-20.0, 20.0), True),
    *[
        ("WSS_WheelSpeeds", f"WSS_Speed{w}", 0.05, (0.0, 300.0), False)
        for w in ("FL", "FR", "RL", "RR")
    ],
    *[
        ("ESP_BrakeRequest", f"BrkReq_Pressure{w}", 0.5, (0.0, 250.0), False)
        for w in ("FL", "FR", "RL", "RR")
    ],
    *[
        ("HCU_BrakePressure", f"HCU_Pressure{w}", 0.5, (0.0, 250.0), False)
        for w in ("FL", "FR", "RL", "RR")
    ],
]

REQUIRED_SIGNALS = {
    "SAS_SteeringAngle": {"SAS_SteeringWheelSpeed", "SAS_Valid"},
    "IMU_YawRateAccel": {"IMU_YawRateValid", "IMU_LatAccelValid", "IMU_LongAccelValid"},
    "ESP_BrakeRequest": {f"BrkReq_Control{w}" for w in ("FL", "FR", "RL", "RR")},
    "ESP_Status": {
        "ESP_State",
        "ESP_WarningLamp",
        "ESP_SideSlipAngle",
        "ESP_YawRateRef",
        "ESP_YawMomentReq",
        "ESP_VehicleSpeed",
        "ESP_ActiveDTCs",
        "ESP_TorqueReduction",
    },
}


def test_loads_strictly_from_the_installed_package() -> None:
    db = cantools.database.load_file(str(DBC_PATH), strict=True)
    assert DBC_PATH.parent.resolve() == Path(dbc.__file__).parent.resolve()
    assert {n.name for n in db.nodes} == NODES
    assert db.buses[0].baudrate == 500_000


@pytest.mark.skipif(
    os.environ.get("ESPSIM_EXPECT_INSTALLED") != "1", reason="only under .ci/run's plain install"
)
def test_tests_run_against_a_plain_install() -> None:
    """.ci/run installs without -e: the DBC must have been shipped into site-packages."""
    assert "site-packages" in DBC_PATH.parts
    assert DBC_PATH.is_file()


def test_identifiers_in_the_file_are_unique_and_11_bit() -> None:
    ids = [int(m) for m in re.findall(r"^BO_ (\d+) ", DBC_PATH.read_text(), flags=re.M)]
    assert len(ids) == len(set(ids)) >= len(MESSAGES)
    assert all(0 <= i <= 0x7FF for i in ids)


@pytest.mark.parametrize(("name", "sender", "receivers", "cycle"), MESSAGES)
def test_message_contract(
    codec: Codec, name: str, sender: str, receivers: set[str], cycle: float
) -> None:
    spec = codec.network.message(name)
    assert spec.senders == (sender,)
    assert receivers <= set(spec.receivers)
    assert spec.cycle_time_s == pytest.approx(cycle)
    assert spec.length == SHORT.get(name, 8)


DIAG = {"DIAG_Request": 0x713, "DIAG_Response": 0x77D, "DIAG_Functional": 0x7DF}
"""The diagnostic messages (ISO-TP frames of UDS): event-driven, no E2E."""


def test_the_diagnostic_messages_are_event_driven_iso_tp_frames_without_e2e(codec: Codec) -> None:
    without_e2e = {s.name for s in codec.network.messages if s.e2e is None}
    assert without_e2e == set(DIAG)
    for name, frame_id in DIAG.items():
        spec = codec.network.message(name)
        assert (spec.frame_id, spec.length, spec.cycle_time_s) == (frame_id, 8, None)
        assert spec.counter_signal is None and spec.crc_signal is None
        assert spec.cantools_message.dbc.attributes["DiagPadding"].value == 0xCC
        tx, rx = codec.transmitter(), codec.receiver()
        values = {f"{sig.name}": float(i) for i, sig in enumerate(spec.signals)}
        msg = tx.encode(name, values)
        assert rx.receive(msg, 0.0) is MessageStatus.OK
        assert rx[name].values == values  # decoded as they were sent, nothing checked away


def test_every_message_has_cycle_time_sender_comment_counter_and_crc(codec: Codec) -> None:
    for spec in codec.network.messages:
        if spec.name in DIAG:
            continue
        msg = spec.cantools_message
        assert spec.cycle_time_s and spec.cycle_time_s > 0, spec.name
        assert len(spec.senders) == 1 and set(spec.senders) <= NODES, spec.name
        assert spec.receivers and set(spec.receivers) <= NODES, spec.name
        assert spec.comment, spec.name
        assert spec.e2e is not None, spec.name
        crc = msg.get_signal_by_name(spec.crc_signal)
        counter = msg.get_signal_by_name(spec.counter_signal)
        assert (crc.start, crc.length) == (0, 8), spec.name
        assert (counter.start, counter.length) == (8, 4), spec.name
        assert len(set(spec.e2e.data_ids)) == 16, spec.name


def test_data_id_lists_do_not_overlap_between_messages(codec: Codec) -> None:
    seen: dict[int, str] = {}
    for spec in codec.network.messages:
        if spec.e2e is None:
            continue
        for data_id in spec.e2e.data_ids:
            assert data_id not in seen, f"{spec.name} and {seen.get(data_id)} share {data_id}"
            seen[data_id] = spec.name


def test_every_signal_has_comment_range_unit_and_value_table(codec: Codec) -> None:
    for spec in codec.network.messages:
        for sig in spec.cantools_message.signals:
            where = f"{spec.name}.{sig.name}"
            assert sig.comment, where
            assert sig.minimum is not None and sig.maximum is not None, where
            is_e2e = sig.name in (spec.crc_signal, spec.counter_signal)
            if spec.name in DIAG:  # raw ISO-TP bytes: no unit
                continue
            is_enum = sig.length <= 3 and not is_e2e and sig.name not in COUNTS
            if is_enum:
                assert sig.choices, f"{where}: enumeration without value table"
            elif not is_e2e and sig.name not in COUNTS:
                assert sig.unit, f"{where}: physical signal without unit"


@pytest.mark.parametrize(("message", "signal", "resolution", "covers", "signed"), RESOLUTIONS)
def test_resolution_and_range(
    codec: Codec,
    message: str,
    signal: str,
    resolution: float,
    covers: tuple[float, float],
    signed: bool,
) -> None:
    sig = codec.network.message(message).signal(signal)
    assert sig.scale <= resolution + 1e-12
    assert sig.is_signed is signed
    assert sig.minimum <= covers[0] and sig.maximum >= covers[1]
    assert (
        sig.to_physical(sig.raw_min) <= sig.minimum and sig.to_physical(sig.raw_max) >= sig.maximum
    )


@pytest.mark.parametrize(("message", "signals"), REQUIRED_SIGNALS.items())
def test_required_signals_exist(codec: Codec, message: str, signals: set[str]) -> None:
    assert signals <= codec.network.message(message).payload_names


def test_esp_state_value_table(codec: Codec) -> None:
    sig = codec.network.message("ESP_Status").signal("ESP_State")
    assert sig.choices == {
        "Init": 0,
        "Ready": 1,
        "Intervening": 2,
        "Degraded": 3,
        "Fault": 4,
        "Off": 5,
    }
    assert sig.maximum == 5


def test_wheel_speed_invalid_marker_is_outside_the_range(codec: Codec) -> None:
    sig = codec.network.message("WSS_WheelSpeeds").signal("WSS_SpeedFL")
    assert sig.choices == {"Invalid": sig.raw_max}
    assert sig.to_physical(sig.raw_max) in sig.named_physical


def test_missing_and_malformed_files_are_named(tmp_path: Path) -> None:
    missing = tmp_path / "nope.dbc"
    with pytest.raises(NetworkDefinitionError, match=r"nope.dbc"):
        Codec(missing)
    bad = tmp_path / "bad.dbc"
    bad.write_text("this is not a dbc\n")
    with pytest.raises(NetworkDefinitionError, match=r"bad.dbc"):
        Codec(bad)


def test_contract_violations_are_rejected(tmp_path: Path) -> None:
    text = DBC_PATH.read_text()
    # a CRC that is not at bit 0
    moved = text.replace("SG_ SAS_CRC : 0|8@1+", "SG_ SAS_CRC : 48|8@1+")
    (tmp_path / "crc.dbc").write_text(moved)
    with pytest.raises(NetworkDefinitionError, match=r"SAS_SteeringAngle.*CRC"):
        Codec(tmp_path / "crc.dbc")
    # only 15 data IDs
    short = text.replace(
        '"0x48,0x7B,0x7E,0x85,0xF7,0x01,0xCB,0xA2,0x11,0x4E,0xFC,0x3F,0x38,0x67,0x61,0xEC"',
        '"0x48,0x7B,0x7E,0x85,0xF7,0x01,0xCB,0xA2,0x11,0x4E,0xFC,0x3F,0x38,0x67,0x61"',
    )
    (tmp_path / "ids.dbc").write_text(short)
    with pytest.raises(NetworkDefinitionError, match=r"ids.dbc: SAS_SteeringAngle.*E2E_DataIDList"):
        Codec(tmp_path / "ids.dbc")
    # a range wider than the bits can carry
    wide = text.replace("(0.1,0) [-780|780]", "(0.1,0) [-7800|7800]")
    (tmp_path / "wide.dbc").write_text(wide)
    with pytest.raises(NetworkDefinitionError, match=r"SAS_SteeringWheelAngle.*does not fit"):
        Codec(tmp_path / "wide.dbc")


def test_message_spec_lookup_errors(codec: Codec) -> None:
    with pytest.raises(LookupError, match="unknown message 'Nope'"):
        codec.network.message("Nope")
    spec: MessageSpec = codec.network.message("SAS_SteeringAngle")
    with pytest.raises(LookupError, match="no signal 'Nope'"):
        spec.signal("Nope")
