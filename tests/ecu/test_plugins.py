"""ECU plug-ins by name: packaged, entry point, module:Class; errors that say what is wrong; a
user's algorithm and components in the loop; a plug-in that fails puts the node in Fault."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import pytest
import user_ecus

from espsim.dbc import Codec
from espsim.dbc.errors import ParameterError
from espsim.ecu.calibration import load_calibration
from espsim.ecu.control import Intervention, YawController
from espsim.ecu.esp import EspFunction, EspState
from espsim.ecu.node import EcuNode
from espsim.ecu.pd import PdYawController, pd_ecu
from espsim.ecu.plugins import (
    ECUS,
    SIDE_SLIP_ESTIMATORS,
    YAW_CONTROLLERS,
    PluginError,
    load,
    reference,
    validate,
)
from espsim.ecu.reference import Target
from espsim.ecu.side_slip import SideSlipEstimator
from espsim.hil.loop.lockstep import virtual_buses
from espsim.hil.loop.rig import LockstepRig, resolve

CODEC = Codec()
CAL = load_calibration("sedan")


def test_packaged_names_load_their_objects() -> None:
    assert load(ECUS, "espsim") is EspFunction
    assert load(ECUS, "pd") is pd_ecu
    assert load(YAW_CONTROLLERS, "pd") is PdYawController
    assert load(SIDE_SLIP_ESTIMATORS, "kinematic") is SideSlipEstimator
    assert load(SIDE_SLIP_ESTIMATORS, "filter") is None
    assert load(ECUS, "user_ecus:HoldFrontLeft") is user_ecus.HoldFrontLeft
    assert load(ECUS, user_ecus.HoldFrontLeft) is user_ecus.HoldFrontLeft


@pytest.mark.parametrize(
    ("name", "words"),
    [
        ("nope", ["unknown ECU 'nope'", "espsim, pd", "espsim.ecus", "module:Class"]),
        ("no_such_module:X", ["cannot import module 'no_such_module'", "ModuleNotFoundError"]),
        ("user_ecus:Missing", ["module 'user_ecus' has no attribute 'Missing'"]),
        ("user_ecus:HOLD_BAR", ["is 20.0, not a class or function"]),
        (":X", ["write module:Class"]),
    ],
)
def test_a_bad_name_says_what_is_wrong(name: str, words: list[str]) -> None:
    with pytest.raises(PluginError) as err:
        load(ECUS, name)
    for word in words:
        assert word in str(err.value)


def test_entry_points_of_an_installed_distribution(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A distribution's metadata on the path (as pip installs it) declares the entry point."""
    info = tmp_path / "my_esp-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-esp\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[espsim.ecus]\nmy-esp = user_ecus:HoldFrontLeft\n"
        "[espsim.yaw_controllers]\nsilent = user_ecus:NoYawMoment\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert load(ECUS, "my-esp") is user_ecus.HoldFrontLeft
    assert "my-esp" in ECUS.names()
    assert load(YAW_CONTROLLERS, "silent") is user_ecus.NoYawMoment
    (info / "entry_points.txt").write_text("[espsim.ecus]\nbad = user_ecus:Nothing\n")
    with pytest.raises(PluginError, match="module 'user_ecus' has no attribute 'Nothing'"):
        load(ECUS, "bad")


def test_reference_of_a_class_for_a_child_process() -> None:
    assert reference(user_ecus.HoldFrontLeft) == "user_ecus:HoldFrontLeft"

    class Local(user_ecus.HoldFrontLeft):
        pass

    with pytest.raises(PluginError, match="top level of an importable module"):
        reference(Local)


def test_validate_does_not_import_packaged_names() -> None:
    validate(ECUS, "pd")
    with pytest.raises(PluginError):
        validate(ECUS, "user_ecus:Missing")


def _run_node(factory: object, seconds: float) -> EcuNode:
    with virtual_buses(2) as (bus, _probe):
        node = EcuNode(bus, CODEC, CAL, algorithm=factory)  # type: ignore[arg-type]
        for k in range(int(seconds * 1000) + 1):
            node.poll(k * 0.001)
    return node


def test_a_user_algorithm_runs_every_cycle_with_decoded_inputs() -> None:
    node = _run_node(user_ecus.HoldFrontLeft, 1.0)
    algorithm = node.esp
    assert isinstance(algorithm, user_ecus.HoldFrontLeft)
    assert algorithm.cycles == node.cycles > 80
    assert algorithm.last_inputs is not None
    assert algorithm.last_inputs.imu.age_s is None  # nothing on the bus: no IMU frame yet
    assert node.last_output is not None and node.last_output.controlled[0]
    assert node.summary()["dtcs"] == []  # no DTC memory: an empty list, not an error


@pytest.mark.parametrize(
    ("factory", "fault"),
    [
        (user_ecus.RaisesAfter, "RuntimeError: user bug at 1 s"),
        (user_ecus.ReturnsDict, "TypeError: the ECU algorithm's step returned dict"),
    ],
)
def test_a_plugin_that_fails_means_fault_for_the_rest_of_the_run(
    factory: object, fault: str, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.ERROR, logger="espsim.ecu.node"):
        node = _run_node(factory, 1.5)
    assert node.fault is not None and node.fault.startswith(fault)
    out = node.last_output
    assert out is not None and out.state is EspState.FAULT and out.warning_lamp
    assert out.controlled == (False,) * 4 and out.targets_bar == (0.0,) * 4
    failures = [r for r in caplog.records if "entering Fault" in r.getMessage()]
    assert len(failures) == 1 and failures[0].exc_info is not None  # logged once, traceback


def test_a_plugin_that_cannot_start_is_a_clear_error() -> None:
    with pytest.raises(PluginError, match="failed to start: ValueError: no licence key"):
        LockstepRig(resolve("step-steer", "sedan", ecu="user_ecus:broken_factory"))


def test_the_rig_puts_the_named_algorithm_in_the_loop() -> None:
    with LockstepRig(resolve("step-steer", "sedan", ecu="user_ecus:HoldFrontLeft")) as rig:
        rig.run(1.5)
        pressure = rig.sim.pressures[0]
    assert rig.ecu.fault is None
    assert isinstance(rig.ecu.esp, user_ecus.HoldFrontLeft)
    assert pressure == pytest.approx(user_ecus.HOLD_BAR, abs=1.0)  # the HCU obeyed it


def _calibration_with(tmp_path: Path, section: str, key: str, value: str) -> Path:
    source = Path(__file__).parents[2] / "ecu" / "calibrations" / "sedan.toml"
    text = source.read_text()
    assert f"[{section}]" in text
    text = text.replace(f"[{section}]\n", f'[{section}]\n{key} = "{value}"\n', 1)
    path = tmp_path / "cal.toml"
    path.write_text(text)
    return path


def test_components_named_in_the_calibration(tmp_path: Path) -> None:
    cal = load_calibration(
        _calibration_with(tmp_path, "controller", "yaw_controller", "user_ecus:NoYawMoment")
    )
    esp = EspFunction(cal)
    assert isinstance(esp.esc.controller, user_ecus.NoYawMoment)
    cal = load_calibration(
        _calibration_with(tmp_path, "estimator", "side_slip", "user_ecus:ZeroSideSlip")
    )
    assert isinstance(EspFunction(cal).estimators.side_slip, user_ecus.ZeroSideSlip)
    assert EspFunction(load_calibration("sedan")).esc.controller.__class__ is YawController


def test_a_bad_component_name_names_file_key_and_value(tmp_path: Path) -> None:
    path = _calibration_with(tmp_path, "controller", "yaw_controller", "user_ecus:Nope")
    with pytest.raises(ParameterError) as err:
        load_calibration(path)
    text = str(err.value)
    assert str(path) in text and "controller.yaw_controller" in text
    assert "'user_ecus:Nope'" in text and "no attribute 'Nope'" in text


def _target(r_ref: float) -> Target:
    return Target(r_ref, r_ref, 0.0, math.radians(5.0), 0.0)


def test_pd_law_on_the_error_and_its_rate() -> None:
    """Mz = −(Kp·e + Kd·ė) with the filtered rate; entry and exit from the shared logic."""
    ctl = PdYawController(CAL)
    c = CAL.controller
    deadband = math.radians(c.deadband_yaw_rate_deg_s)
    vx, r_ref = 20.0, 0.2
    e1 = math.radians(c.entry_yaw_rate_error_deg_s) + 0.05
    first = ctl.step(0.0, vx, 0.0, r_ref + e1, 0.0, _target(r_ref), True)
    assert first.intervening and first.oversteer
    assert first.mz == pytest.approx(-c.pd_kp_nm_per_rad_s * (e1 - deadband))
    e2 = e1 + 0.01
    second = ctl.step(0.01, vx, 0.0, r_ref + e2, 0.0, _target(r_ref), True)
    rate = (e2 - e1) / 0.01 * (0.01 / 0.05)  # one filter step, tau 50 ms
    expected = -(c.pd_kp_nm_per_rad_s * (e2 - deadband) + c.pd_kd_nm_per_rad_s2 * rate)
    assert second.mz == pytest.approx(max(-c.max_yaw_moment_nm, expected))
    assert not ctl.step(0.02, vx, 0.0, r_ref + e2, 0.0, _target(r_ref), False).intervening


def test_intervention_logic_hysteresis() -> None:
    logic = Intervention(CAL.controller)
    entry = math.radians(CAL.controller.entry_yaw_rate_error_deg_s)
    assert not logic.update(0.0, 20.0, entry * 0.9, -1.0, True, True)
    assert logic.update(0.01, 20.0, entry * 1.1, -1.0, True, True)
    assert logic.update(0.02, 20.0, entry * 1.1, -1.0, True, True)
    t = 0.03
    while logic.update(t, 20.0, 0.0, -1.0, True, True):
        t += 0.01
    assert t - 0.03 == pytest.approx(CAL.controller.exit_hold_s, abs=0.011)


def test_pd_ecu_is_espsim_esp_with_the_pd_controller() -> None:
    esp = pd_ecu(CAL)
    assert isinstance(esp, EspFunction)
    assert isinstance(esp.esc.controller, PdYawController)
    assert esp.cal.name == CAL.name
    assert pd_ecu(CAL, enabled=False).state is EspState.OFF
