"""The user's ECU in every runner: the SIL fixture (lockstep and processes), ``espsim run``
(both modes), ``espsim series`` and ``espsim ecu``; the packaged ``pd`` ECU."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import user_ecus
from cli_runs import run_report

from espsim.ecu.esp import EspFunction
from espsim.ecu.pd import PdYawController
from espsim.hil.cli import main
from espsim.hil.testing.sil import Sil


def _holds_front_left(sil: Sil, within: float) -> None:
    sil.expect_signal(
        "HCU_BrakePressure", "HCU_PressureFL", user_ecus.HOLD_BAR, tolerance=1.0, within=within
    )
    sil.expect_state("Intervening", within=0.1)
    last = sil.last("HCU_BrakePressure", "HCU_PressureFR")
    assert last is not None and last[1] < 1.0  # only the wheel it asked for


@pytest.mark.sil(ecu=user_ecus.HoldFrontLeft)
def test_sil_fixture_takes_a_class(sil: Sil) -> None:
    _holds_front_left(sil, within=1.5)
    assert isinstance(sil.ecu.esp, user_ecus.HoldFrontLeft)


@pytest.mark.sil(ecu="user_ecus:HoldFrontLeft")
def test_sil_fixture_takes_a_name(sil: Sil) -> None:
    _holds_front_left(sil, within=1.5)


@pytest.mark.sil(ecu="pd", scenario="sine-with-dwell", vehicle="article", calibration="article")
def test_sil_fixture_with_the_packaged_pd_ecu(sil: Sil) -> None:
    sil.expect_state("Intervening", within=4.0)
    esp = sil.ecu.esp
    assert isinstance(esp, EspFunction) and isinstance(esp.esc.controller, PdYawController)


@pytest.mark.sil(mode="processes", ecu=user_ecus.HoldFrontLeft)
@pytest.mark.processes
@pytest.mark.realtime
def test_sil_process_mode_loads_the_class_in_the_ecu_process(sil: Sil) -> None:
    _holds_front_left(sil, within=8.0)  # the ECU process starts in about a second


def test_run_lockstep_with_a_plugin(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    report = run_report(tmp_path, capsys, "--lockstep", "--ecu", "user_ecus:HoldFrontLeft")
    assert report["ecu_algorithm"] == "user_ecus:HoldFrontLeft"
    frames = report["frames"]
    assert isinstance(frames, dict) and frames["ESP_BrakeRequest"]["sent"] >= 190
    assert report["ecu"]["dtcs"] == []  # type: ignore[index]


@pytest.mark.processes
def test_run_processes_with_a_plugin(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    report = run_report(tmp_path, capsys, "--ecu", "user_ecus:HoldFrontLeft")
    assert report["mode"] == "realtime" and report["ecu_algorithm"] == "user_ecus:HoldFrontLeft"
    frames = report["frames"]
    assert isinstance(frames, dict) and frames["ESP_BrakeRequest"]["sent"] >= 150


def test_run_with_an_unknown_ecu_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["run", "--lockstep", "--ecu", "nope", "--out", str(tmp_path), "--no-plot"])
    err = capsys.readouterr().err
    assert code == 1
    assert "unknown ECU 'nope'" in err and "espsim, pd" in err
    assert not list(tmp_path.iterdir())  # nothing ran


def test_series_with_the_pd_ecu(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["series", "--ecu", "pd", "--max-a", "2", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert summary["ecu_algorithm"] == "pd"
    assert len(summary["runs"]) == 8  # 1.5 A and 2 A, two directions, ESP off and on
    assert code == (0 if summary["esp_on_passes"] else 1)


def test_ecus_lists_packaged_and_installed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    info = tmp_path / "my_esp-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-esp\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[espsim.ecus]\nmy-esp = user_ecus:HoldFrontLeft\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["ecus", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    names = [row["name"] for row in listed["ECU"]]
    assert names[:2] == ["espsim", "pd"] and "my-esp" in names
    assert [row["name"] for row in listed["yaw controller"]] == ["lqr", "pd"]


@pytest.mark.parametrize("command", ["bench", "series", "ecu"])
def test_every_runner_rejects_an_unknown_ecu_at_once(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main([command, "--ecu", "user_ecus:Missing", "--json"][: 3 if command == "ecu" else 4])
    assert code == 1
    assert "has no attribute 'Missing'" in capsys.readouterr().err


def test_the_readme_plugin_example_drives_the_car(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.syspath_prepend(str(Path(__file__).parents[2] / "examples"))
    report = run_report(
        tmp_path, capsys, "--lockstep", "--ecu", "plugin_ecu:YawRateP", "--duration", "3"
    )
    assert report["ecu_algorithm"] == "plugin_ecu:YawRateP"
    assert report["ecu"]["fault"] is None  # type: ignore[index]
    assert report["frames"]["ESP_BrakeRequest"]["sent"] >= 290  # type: ignore[index]
