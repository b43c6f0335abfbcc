"""Parameter files: the packaged sets load; bad files are rejected naming file, key and value."""

from __future__ import annotations

from pathlib import Path

import pytest

from espsim.dbc.errors import EspsimError, ParameterError
from espsim.plant.vehicle import VEHICLE_DIR, available_vehicles, load_vehicle


def test_packaged_vehicles() -> None:
    assert {"assignment", "article", "sedan"} <= set(available_vehicles())
    for name in available_vehicles():
        vehicle = load_vehicle(name)
        assert vehicle.name == name
        assert vehicle.body.source


def test_seed_values_are_carried_over() -> None:
    a = load_vehicle("assignment")
    assert (a.body.mass_kg, a.body.yaw_inertia_kgm2) == (1780.0, 4400.0)
    assert (a.body.cg_to_front_axle_m, a.body.cg_to_rear_axle_m) == (1.32, 1.46)
    assert a.tires.front_axle_cornering_stiffness_n_per_rad == 70500.0
    assert a.tires.saturation_slip_angle_deg == 7.0
    b = load_vehicle("article")
    assert (b.body.mass_kg, b.body.yaw_inertia_kgm2) == (1400.0, 2500.0)
    assert (b.body.track_width_m, b.body.cg_height_m, b.road.mu) == (1.55, 0.55, 0.35)
    assert (
        b.tires.front_axle_cornering_stiffness_n_per_rad,
        b.tires.rear_axle_cornering_stiffness_n_per_rad,
    ) == (80000.0, 90000.0)
    assert b.sensors.yaw_rate.noise_std == pytest.approx(0.573, abs=1e-3)  # 0.01 rad/s
    assert b.sensors.lat_accel.noise_std == 0.2


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = (VEHICLE_DIR / "assignment.toml").read_text()
    assert old in text
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "key", "fragment"),
    [
        ("mass_kg = 1780.0", "mass_kg = 0.0", "vehicle.mass_kg", "0.0 must be in [100, 50000]"),
        ("mass_kg = 1780.0", "mass_kg = -5", "vehicle.mass_kg", "-5.0 must be in [100, 50000]"),
        (
            "cg_to_front_axle_m = 1.32",
            "cg_to_front_axle_m = -1.32",
            "vehicle.cg_to_front_axle_m",
            "-1.32 must be > 0",
        ),
        ("mu = 1.0", "mu = 0.0", "road.mu", "0.0 must be in (0, 2)"),
        ("mu = 1.0", 'mu = "wet"', "road.mu", "'wet' is not a number"),
        (
            'lateral_model = "magic-formula"',
            'lateral_model = "magic"',
            "tires.lateral_model",
            "'magic' is not one of",
        ),
        ("lag_s = 0.02", "lag_s = 0", "hydraulics.lag_s", "0.0 must be > 0"),
        (
            "dump_rate_bar_per_s = 600.0",
            "dump_rate_bar_per_s = -600.0",
            "hydraulics.dump_rate_bar_per_s",
            "-600.0 must be > 0",
        ),
        (
            "pump_build_rate_bar_per_s = 300.0  # return pump above the master cylinder: top of "
            "100-300 bar/s\n",
            "",
            "hydraulics.pump_build_rate_bar_per_s",
            "missing key",
        ),
        (
            "mass_kg = 1780.0",
            "mass_kg = 1780.0\nmass_lb = 3924",
            "vehicle.mass_lb",
            "unknown key (value 3924)",
        ),
        ("mass_kg = 1780.0\n", "", "vehicle.mass_kg", "missing key"),
        ("[road]\nmu = 1.0", "", "road", "missing key"),
    ],
)
def test_bad_values_name_file_key_and_value(
    tmp_path: Path, old: str, new: str, key: str, fragment: str
) -> None:
    path = _variant(tmp_path, old, new)
    with pytest.raises(ParameterError) as info:
        load_vehicle(path)
    text = str(info.value)
    assert text.startswith(f"{path}: {key}: ")
    assert fragment in text
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, EspsimError)


def test_sensor_sub_tables_are_checked(tmp_path: Path) -> None:
    path = _variant(
        tmp_path, "[sensors.yaw_rate]\nnoise_std = 0.0", "[sensors.yaw_rate]\nnoise_std = -1.0"
    )
    with pytest.raises(ParameterError, match=r"sensors\.yaw_rate\.noise_std: -1\.0 must be >= 0"):
        load_vehicle(path)


def test_malformed_and_missing_files(tmp_path: Path) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("[vehicle\nmass_kg = 1\n")
    with pytest.raises(ParameterError, match=r"broken\.toml: not valid TOML"):
        load_vehicle(broken)
    with pytest.raises(ParameterError, match=r"missing\.toml: no such file"):
        load_vehicle(tmp_path / "missing.toml")
    with pytest.raises(ParameterError, match="no-such-car: no such vehicle; packaged: article"):
        load_vehicle("no-such-car")


def test_with_mu() -> None:
    vehicle = load_vehicle("article").with_mu(0.8)
    assert vehicle.road.mu == 0.8
    with pytest.raises(ParameterError, match=r"road\.mu"):
        vehicle.with_mu(0.0)
