"""An FMU as the ECU (``--ecu-fmu``, ``--fmu-map``), FMI 2.0 (built with pythonfmu) and FMI 3.0
(pythonfmu3): the same frames as the same law as a plug-in, the map's checks, a failing FMU,
``espsim run`` in both modes, the missing extra, model-exchange FMUs rejected."""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import can
import fmu_ecus
import pytest
from cli_runs import run_report

from espsim.dbc import Codec
from espsim.dbc.errors import ParameterError
from espsim.hil.cli import main
from espsim.hil.fmi import EXTRA, EcuFmu, FmiError
from espsim.hil.fmi.fmu import Description, Variable, read_description
from espsim.hil.fmi.fmu_map import load_map
from espsim.hil.loop.rig import LockstepRig, resolve

ECU_IDS = {"ESP_BrakeRequest": 0x90, "ESP_EngineRequest": 0x98, "ESP_Status": 0x1A0}
"""The ECU's messages compared frame by frame (ESP_Monitor carries measured cycle times)."""


@pytest.fixture(scope="module")
def yaw_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("fmpy")  # the extra espsim[fmi]; the tests below without it still run
    pytest.importorskip("pythonfmu")
    return fmu_ecus.build_yaw_law_fmu(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="module")
def yaw_fmu3(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("fmpy")
    pytest.importorskip("pythonfmu3")  # builds the FMI 3.0 FMU
    return fmu_ecus.build_yaw_law_fmu3(tmp_path_factory.mktemp("fmu3"))


@pytest.fixture(params=["2.0", "3.0"])
def any_fmu(request: pytest.FixtureRequest) -> Path:
    """The yaw-law FMU of each FMI version (the same variables, the same map)."""
    path: Path = request.getfixturevalue("yaw_fmu" if request.param == "2.0" else "yaw_fmu3")
    return path


TYPE_NAMES = {"2.0": {"real": "Real", "int": "Integer"}, "3.0": {"real": "Float64", "int": "Int32"}}
"""The FMI types of the yaw-law FMU's variables in each version."""


class _Frames(can.Listener):
    def __init__(self) -> None:
        self.frames: list[tuple[float, int, bytes]] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))


def _lockstep(seconds: float, **ecu: object) -> tuple[list[tuple[float, int, bytes]], dict]:
    keep = _Frames()
    setup = resolve("sine-with-dwell", "sedan", **ecu)  # type: ignore[arg-type]
    with LockstepRig(setup, writer=keep) as rig:
        rig.run(seconds)
        summary = rig.ecu.summary()
    return keep.frames, summary


def test_fmu_ecu_sends_the_frames_of_the_same_law_as_a_plugin(any_fmu: Path) -> None:
    plugin, plugin_summary = _lockstep(4.0, ecu="fmu_ecus:YawLawEcu")
    fmu, fmu_summary = _lockstep(4.0, ecu_fmu=EcuFmu(any_fmu, fmu_ecus.YAW_LAW_MAP))
    ids = set(ECU_IDS.values())
    a = [f for f in plugin if f[1] in ids]
    b = [f for f in fmu if f[1] in ids]
    assert len(a) == 401 + 401 + 201  # 4 s: every cycle, every 2nd for the status
    assert a == b  # timestamps, IDs and bytes (counters, CRCs) alike
    controlled = [f for f in a if f[1] == ECU_IDS["ESP_BrakeRequest"] and f[2][1] >> 4]
    assert len(controlled) > 50  # the law brakes in the manoeuvre: the comparison means something
    assert fmu_summary["sent"] == plugin_summary["sent"]
    assert fmu_summary["fault"] is None
    assert fmu_summary["fmu"]["steps"] == 401  # type: ignore[index]
    version = read_description(any_fmu).fmi_version
    assert fmu_summary["fmu"]["fmi_version"] == version  # type: ignore[index]
    # the car does the same: the plant's sensor frames are the same too
    assert [f for f in plugin if f[1] not in ids | {0x1A8}] == [
        f for f in fmu if f[1] not in ids | {0x1A8}
    ]


def _assert_fault_from_1_s(frames: list[tuple[float, int, bytes]]) -> None:
    decode = Codec().network.message
    after = [f for f in frames if f[0] >= 1.0 - 1e-9]
    brake = [f for f in after if f[1] == ECU_IDS["ESP_BrakeRequest"]]
    status = [f for f in after if f[1] == ECU_IDS["ESP_Status"]]
    assert len(brake) == 101 and status  # 1.00 … 2.00 s
    for frame in brake:
        values = decode("ESP_BrakeRequest").cantools_message.decode(frame[2], decode_choices=False)
        assert not any(values[f"BrkReq_Control{w}"] for w in ("FL", "FR", "RL", "RR"))
        assert all(values[f"BrkReq_Pressure{w}"] == 0 for w in ("FL", "FR", "RL", "RR"))
    for frame in status:
        values = decode("ESP_Status").cantools_message.decode(frame[2], decode_choices=False)
        assert values["ESP_State"] == 4 and values["ESP_WarningLamp"] == 1  # Fault, lamp on


def test_a_failing_fmu_puts_the_node_in_fault_with_zero_requests(
    any_fmu: Path, tmp_path: Path
) -> None:
    mapping = tmp_path / "fails.toml"
    mapping.write_text(fmu_ecus.YAW_LAW_MAP.read_text() + "\n[parameters]\nfail_at = 1.0\n")
    frames, summary = _lockstep(2.0, ecu_fmu=EcuFmu(any_fmu, mapping))
    assert summary["fault"] is not None and "fails at 1.00 s" in str(summary["fault"])
    _assert_fault_from_1_s(frames)


def test_an_fmi3_fmu_that_asks_to_terminate_puts_the_node_in_fault(
    yaw_fmu3: Path, tmp_path: Path
) -> None:
    mapping = tmp_path / "stops.toml"
    mapping.write_text(fmu_ecus.YAW_LAW_MAP.read_text() + "\n[parameters]\nstop_at = 1.0\n")
    frames, summary = _lockstep(2.0, ecu_fmu=EcuFmu(yaw_fmu3, mapping))
    assert "step at t=1.000 s failed" in str(summary["fault"])
    assert "asked to terminate" in str(summary["fault"])
    _assert_fault_from_1_s(frames)


BAD_ENTRIES = [
    (
        '[inputs]\nnope = "IMU_YawRateAccel.IMU_YawRate"\n',
        ["[inputs] nope = 'IMU_YawRateAccel.IMU_YawRate'", "has no variable 'nope'"],
    ),
    (
        '[inputs]\nyaw_rad_s = "IMU_YawRateAccel.IMU_YawRat"\n',
        ["[inputs] yaw_rad_s", "IMU_YawRateAccel has no signal 'IMU_YawRat'"],
    ),
    (
        '[inputs]\np_fl = "HCU_BrakePressure.HCU_PressureFL"\n',
        ["[inputs] p_fl = 'HCU_BrakePressure.HCU_PressureFL'", "causality output, not input"],
    ),
    (
        '[inputs]\nsas_valid = "IMU_YawRateAccel.IMU_YawRate"\n',
        ["[inputs] sas_valid", "is {int} but IMU_YawRateAccel.IMU_YawRate is fractional"],
    ),
    (
        '[inputs]\nyaw_rad_s = "ESP_Status.ESP_YawRateRef"\n',
        ["[inputs] yaw_rad_s = 'ESP_Status.ESP_YawRateRef'", "not a message the ECU (ESP)"],
    ),
    (
        '[outputs]\n"ESP_BrakeRequest.BrkReq_PressureFL" = "swa_rad"\n',
        ["[outputs] ESP_BrakeRequest.BrkReq_PressureFL = 'swa_rad'", "causality input"],
    ),
    (
        '[outputs]\n"SAS_SteeringAngle.SAS_SteeringWheelAngle" = "p_fl"\n',
        ["[outputs] SAS_SteeringAngle.SAS_SteeringWheelAngle = 'p_fl'", "not a message the ECU"],
    ),
    (
        '[outputs]\n"ESP_BrakeRequest.BrkReq_Counter" = "p_fl"\n',
        ["[outputs] ESP_BrakeRequest.BrkReq_Counter", "counter and CRC are espsim's"],
    ),
    (
        '[outputs]\n"ESP_Status.ESP_State" = { variable = "state", convert = "furlongs" }\n',
        ["[outputs] ESP_Status.ESP_State", "convert 'furlongs'"],
    ),
    (
        '[outputs]\n"ESP_Status.ESP_State" = "state"\n[parameters]\nfail_at = "soon"\n',
        ["[parameters] fail_at = 'soon'", "is a {real}"],
    ),
]


@pytest.mark.parametrize(("text", "expected"), BAD_ENTRIES)
def test_a_bad_map_entry_is_rejected_naming_both_sides(
    any_fmu: Path, tmp_path: Path, text: str, expected: list[str]
) -> None:
    mapping = tmp_path / "bad.toml"
    mapping.write_text(text)
    description = read_description(any_fmu)
    with pytest.raises(ParameterError) as info:
        load_map(mapping, description, Codec().network)
    message = str(info.value)
    assert message.startswith(str(mapping))
    for part in expected:
        part = part.format(**TYPE_NAMES[description.fmi_version])
        assert part in message, message


def test_the_example_map_is_accepted(any_fmu: Path) -> None:
    checked = load_map(fmu_ecus.YAW_LAW_MAP, read_description(any_fmu), Codec().network)
    assert len(checked.inputs) == 9 and len(checked.outputs) == 11
    assert checked.defaults == {("ESP_EngineRequest", "EngReq_Active"): 0.0}


def test_run_lockstep_with_an_fmu_ecu(
    any_fmu: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["--ecu-fmu", str(any_fmu), "--fmu-map", str(fmu_ecus.YAW_LAW_MAP)]
    report = run_report(tmp_path, capsys, "--lockstep", *args)
    assert report["ecu_algorithm"] == f"fmu:{any_fmu.name}"
    frames = report["frames"]
    assert isinstance(frames, dict) and frames["ESP_BrakeRequest"]["sent"] == 201
    assert frames["ESP_BrakeRequest"]["missing"] == 0
    assert report["ecu"]["fault"] is None  # type: ignore[index]


@pytest.mark.processes
def test_run_processes_with_an_fmu_ecu(
    any_fmu: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["--ecu-fmu", str(any_fmu), "--fmu-map", str(fmu_ecus.YAW_LAW_MAP)]
    report = run_report(tmp_path, capsys, *args)
    assert report["mode"] == "realtime" and report["ecu_algorithm"] == f"fmu:{any_fmu.name}"
    frames = report["frames"]
    assert isinstance(frames, dict) and frames["ESP_BrakeRequest"]["sent"] >= 150
    assert report["ecu"]["fault"] is None  # type: ignore[index]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--ecu-fmu", "x.fmu"], "--ecu-fmu: needs --fmu-map too"),
        (["--fmu-map", "m.toml"], "--fmu-map: needs --ecu-fmu too"),
        (["--ecu-fmu", "x.fmu", "--fmu-map", "m.toml", "--ecu", "pd"], "do not give --ecu pd"),
        (["--ecu-fmu", "missing.fmu", "--fmu-map", "m.toml"], "missing.fmu: no such FMU file"),
    ],
)
@pytest.mark.parametrize("command", ["run", "ecu"])
def test_fmu_options_are_checked_before_anything_runs(
    command: str, args: list[str], expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if "missing.fmu" in args:
        pytest.importorskip("fmpy")
    extra = ["--lockstep", "--out", str(tmp_path / "out")] if command == "run" else []
    code = main([command, *extra, *args])
    assert code == 1
    assert expected in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_without_the_extra_the_options_name_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "fmpy", None)  # import fmpy now fails
    with pytest.raises(FmiError) as info:
        EcuFmu(tmp_path / "ecu.fmu", tmp_path / "map.toml").check()
    assert EXTRA in str(info.value) and "fmpy" in str(info.value)


MODEL_EXCHANGE = {
    "2.0": """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Me" guid="{0b7f4c3e-1}">
  <ModelExchange modelIdentifier="Me"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure>
</fmiModelDescription>
""",
    "3.0": """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Me" instantiationToken="{0b7f4c3e-1}">
  <ModelExchange modelIdentifier="Me"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="x" valueReference="1" causality="output" variability="continuous"/>
  </ModelVariables>
  <ModelStructure><Output valueReference="1"/></ModelStructure>
</fmiModelDescription>
""",
}


def _fmu_file(tmp_path: Path, xml: str) -> Path:
    path = tmp_path / "me.fmu"
    with zipfile.ZipFile(path, "w") as fmu:
        fmu.writestr("modelDescription.xml", xml)
    return path


@pytest.mark.parametrize(
    ("version", "interface", "kind"),
    [
        ("2.0", "ModelExchange", "model-exchange"),
        ("3.0", "ModelExchange", "model-exchange"),
        ("3.0", "ScheduledExecution", "scheduled-execution"),
    ],
)
def test_an_fmu_without_co_simulation_is_rejected_with_a_message(
    version: str, interface: str, kind: str, tmp_path: Path
) -> None:
    pytest.importorskip("fmpy")
    xml = MODEL_EXCHANGE[version].replace("<ModelExchange ", f"<{interface} ")
    path = _fmu_file(tmp_path, xml)
    with pytest.raises(FmiError) as info:
        read_description(path)
    message = str(info.value)
    assert message.startswith(f"{path}: a {kind} FMU (FMI {version}) without co-simulation")
    assert "the ECU must be a co-simulation FMU" in message


def test_an_fmi_version_other_than_2_and_3_is_rejected(tmp_path: Path) -> None:
    pytest.importorskip("fmpy")
    xml = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="1.0" modelName="Old" modelIdentifier="Old" guid="{1}"
    numberOfContinuousStates="0" numberOfEventIndicators="0">
  <ModelVariables/>
  <Implementation><CoSimulation_StandAlone><Capabilities/></CoSimulation_StandAlone>
  </Implementation>
</fmiModelDescription>
"""
    with pytest.raises(FmiError) as info:
        read_description(_fmu_file(tmp_path, xml))
    assert "FMI 1.0 FMU; espsim's FMU ECU runs FMI 2.0 and 3.0 co-simulation FMUs" in str(
        info.value
    )


def _fmi3_description(*variables: Variable) -> Description:
    """A model description of FMI 3.0 types that pythonfmu3 cannot declare (UInt8, arrays)."""
    out = Variable("p_fl", 99, "Float64", "output", "continuous")
    every = {v.name: v for v in (*variables, out)}
    return Description(Path("typed.fmu"), "3.0", "Typed", every, None)


@pytest.mark.parametrize(
    ("variable", "entry", "expected"),
    [
        (
            Variable("valid_u8", 1, "UInt8", "input", "discrete"),
            '[inputs]\nvalid_u8 = "SAS_SteeringAngle.SAS_Valid"\n',
            None,  # 0…1 fits a UInt8
        ),
        (
            Variable("swa_i8", 1, "Int8", "input", "discrete"),
            '[inputs]\nswa_i8 = { signal = "SAS_SteeringAngle.SAS_SteeringWheelAngle" }\n',
            "is Int8 but SAS_SteeringAngle.SAS_SteeringWheelAngle is fractional",
        ),
        (
            Variable("rate_u16", 1, "UInt16", "input", "discrete"),
            '[inputs]\nrate_u16 = "SAS_SteeringAngle.SAS_SteeringWheelSpeed"\n',
            "[inputs] rate_u16 = 'SAS_SteeringAngle.SAS_SteeringWheelSpeed': FMU input "
            "'rate_u16' is UInt16 (0…65535) but SAS_SteeringAngle.SAS_SteeringWheelSpeed "
            "ranges -2000…2000",
        ),
        (
            Variable("rate_i16", 1, "Int16", "input", "discrete"),
            '[inputs]\nrate_i16 = "SAS_SteeringAngle.SAS_SteeringWheelSpeed"\n',
            None,
        ),
        (
            Variable("yaws", 1, "Float64", "input", "continuous", array=True),
            '[inputs]\nyaws = "IMU_YawRateAccel.IMU_YawRate"\n',
            "FMU variable 'yaws' is an array; map scalar variables only",
        ),
        (
            Variable("tick", 1, "Clock", "input", "discrete"),
            '[inputs]\ntick = { valid = "IMU_YawRateAccel" }\n',
            "FMU variable 'tick' is a Clock; map numbers only",
        ),
        (
            Variable("mode", 1, "UInt8", "parameter", "fixed"),
            "[parameters]\nmode = 300\n",
            "[parameters] mode = 300: FMU parameter 'mode' is a UInt8: the value is not one",
        ),
        (
            Variable("mode", 1, "Int64", "parameter", "fixed"),
            "[parameters]\nmode = 300\n",
            None,
        ),
    ],
)
def test_fmi3_types_are_checked_in_the_map(
    variable: Variable, entry: str, expected: str | None, tmp_path: Path
) -> None:
    mapping = tmp_path / "typed.toml"
    mapping.write_text(entry + '[outputs]\n"ESP_BrakeRequest.BrkReq_PressureFL" = "p_fl"\n')
    description = _fmi3_description(variable)
    if expected is None:
        checked = load_map(mapping, description, Codec().network)
        assert variable in {e.variable for e in checked.inputs} | set(checked.parameters)
        return
    with pytest.raises(ParameterError) as info:
        load_map(mapping, description, Codec().network)
    assert expected in str(info.value), str(info.value)
