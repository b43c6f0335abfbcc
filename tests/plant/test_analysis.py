"""Seed-000 reference numbers and the ``espsim analyze`` contract."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from espsim.hil.cli import main
from espsim.plant.analysis import characteristic_speed, critical_speed, kph_to_mps, poles
from espsim.plant.vehicle import VEHICLE_DIR, load_vehicle


def _sig4(x: float) -> float:
    return float(f"{x:.4g}")


@pytest.mark.parametrize(("kph", "re", "im"), [(65.0, -3.9125, 1.4070), (135.0, -1.8838, 1.4772)])
def test_poles_of_seed_000(kph: float, re: float, im: float) -> None:
    p = poles(load_vehicle("assignment"), kph_to_mps(kph))
    # to 4 significant digits, both sides rounded the same way
    got = [(_sig4(z.real), _sig4(z.imag)) for z in p]
    assert got == [(_sig4(re), _sig4(im)), (_sig4(re), _sig4(-im))]
    assert p[0].real == pytest.approx(re, abs=5e-5)
    assert p[0].imag == pytest.approx(im, abs=5e-5)


def test_understeer_gradient_of_seed_000() -> None:
    vehicle = load_vehicle("assignment")
    assert _sig4(vehicle.understeer_gradient) == 0.001271  # 0.0012715 rad/(m/s²)
    assert vehicle.understeer_gradient == pytest.approx(0.0012715, abs=5e-8)
    v_char = characteristic_speed(vehicle)
    assert v_char == pytest.approx(math.sqrt(2.78 / vehicle.understeer_gradient))
    assert critical_speed(vehicle) is None


def test_oversteer_has_a_critical_speed(tmp_path: Path) -> None:
    text = (VEHICLE_DIR / "assignment.toml").read_text()
    text = text.replace(
        "rear_axle_cornering_stiffness_n_per_rad = 70500.0",
        "rear_axle_cornering_stiffness_n_per_rad = 50000.0",
    )
    path = tmp_path / "oversteer.toml"
    path.write_text(text)
    vehicle = load_vehicle(path)
    assert vehicle.understeer_gradient < 0
    v_crit = critical_speed(vehicle)
    assert v_crit is not None
    assert characteristic_speed(vehicle) is None
    assert max(z.real for z in poles(vehicle, v_crit * 1.05)) > 0
    assert max(z.real for z in poles(vehicle, v_crit * 0.95)) < 0


def test_analyze_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(
            [
                "analyze",
                "--vehicle",
                "assignment",
                "--speed-kph",
                "65",
                "--speed-kph",
                "135",
                "--json",
            ]
        )
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert data["understeer_gradient"] == pytest.approx(0.0012715, abs=5e-8)
    assert data["characteristic_speed_mps"] == pytest.approx(46.759, abs=1e-3)
    assert data["critical_speed_mps"] is None
    assert [e["speed_kph"] for e in data["poles"]] == [65.0, 135.0]
    first = data["poles"][0]["poles"][0]
    assert first["re"] == pytest.approx(-3.9125, abs=1e-4)
    assert first["im"] == pytest.approx(1.4070, abs=1e-4)


def test_analyze_table_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", "--plot", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Kus = 0.0012715" in out
    assert "-3.9125+1.4070j" in out
    png = tmp_path / "assignment_step_comparison.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 20_000
