"""Vehicle parameter sets: TOML files in ``plant/vehicles/`` (or any path), checked strictly."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from espsim.dbc.errors import ParameterError
from espsim.dbc.paramfile import (
    FILE_KEY,
    above_below,
    between,
    build,
    non_negative,
    packaged,
    param,
    positive,
    read_toml,
    resolve,
)
from espsim.plant.tires import MagicFormula, TirError

"""m/s²."""

VEHICLE_DIR = Path(__file__).resolve().parent / "vehicles"


@dataclass(frozen=True)
class Body:
    description: str = param(doc="what this vehicle is")
    source: str = param(doc="where the numbers come from")
    mass_kg: float = param(positive, "kg", "total mass m")
    yaw_inertia_kgm2: float = param(positive, "kg·m²", "yaw moment of inertia Iz")
    cg_to_front_axle_m: float = param(positive, "m", "a, CG to front axle")
    cg_to_rear_axle_m: float = param(positive, "m", "b, CG to rear axle")
    track_width_m: float = param(positive, "m", "t_w, the same front and rear")
    cg_height_m: float = param(non_negative, "m", "h, CG above ground (load transfer)")
    steering_ratio: float = param(positive, "-", "steering-wheel angle / road-wheel angle")
    wheel_radius_m: float = param(positive, "m", "rolling radius R")
    wheel_inertia_kgm2: float = param(positive, "kg·m²", "spin inertia of one wheel")
    roll_stiffness_front_share: float = param(
        between(0.0, 1.0), "-", "share of lateral load transfer taken by the front axle"
    )


@dataclass(frozen=True)
class Tires:
    front_axle_cornering_stiffness_n_per_rad: float = param(positive, "N/rad", "Cf, both tires")
    rear_axle_cornering_stiffness_n_per_rad: float = param(positive, "N/rad", "Cr, both tires")
    lateral_model: Literal["bilinear", "pacejka", "magic-formula"] = param(
        doc="tire forces of the four-wheel model: bilinear or pacejka lateral curve on a "
        "friction circle, or magic-formula (MF 5.2 combined slip from tir_file)"
    )
    saturation_slip_angle_deg: float = param(
        above_below(0.0, 45.0), "deg", "αs of the bilinear curve: linear up to it, flat beyond"
    )
    pacejka_shape: float = param(above_below(1.0, 2.0), "-", "Magic Formula C (lateral)")
    pacejka_curvature: float = param(between(-5.0, 1.0), "-", "Magic Formula E (lateral)")
    longitudinal_stiffness_per_load: float = param(
        positive, "1/slip", "longitudinal slip stiffness divided by wheel load"
    )
    tir_file: str = param(
        doc="MF 5.2 / PAC2002 tire property file (.tir) for lateral_model = 'magic-formula', "
        "relative to the vehicle file (a bare name not found there: the packaged tire of that "
        "name); required by that model, unused by the others",
        default="",
    )
    relaxation_length_longitudinal_m: float = param(
        between(0.0, 5.0),
        "m",
        "σκ: the slip ratio the magic-formula tire sees lags the wheel's by this distance "
        "rolled (0 = no lag)",
        default=0.0,
    )
    relaxation_length_lateral_m: float = param(
        between(0.0, 5.0),
        "m",
        "σα: the slip angle the magic-formula tire sees lags the wheel's by this distance "
        "rolled (0 = no lag)",
        default=0.0,
    )


@dataclass(frozen=True)
class Brakes:
    front_torque_gain_nm_per_bar: float = param(positive, "N·m/bar", "brake torque per bar, front")
    rear_torque_gain_nm_per_bar: float = param(positive, "N·m/bar", "brake torque per bar, rear")


@dataclass(frozen=True)
class Resistance:
    rolling_resistance_coefficient: float = param(between(0.0, 0.1), "-", "f_r; 0 = off")
    drag_area_m2: float = param(non_negative, "m²", "Cd·A; 0 = no aerodynamic drag")
    air_density_kg_m3: float = param(positive, "kg/m³", "ρ")


@dataclass(frozen=True)
class Road:
    mu: float = param(above_below(0.0, 2.0), "-", "default tire-road friction coefficient")


@dataclass(frozen=True)
class Hydraulics:
    lag_s: float = param(positive, "s", "first-order time constant of each wheel's pressure")
    build_rate_bar_per_s: float = param(positive, "bar/s", "fastest pressure rise")
    release_rate_bar_per_s: float = param(positive, "bar/s", "fastest pressure fall")
    max_pressure_bar: float = param(positive, "bar", "highest wheel pressure")
    request_timeout_s: float = param(positive, "s", "no valid request for this long: release")


@dataclass(frozen=True)
class SensorError:
    noise_std: float = param(non_negative, "signal unit", "1σ of white Gaussian noise")
    bias: float = param(doc="constant offset, signal unit")
    latency_s: float = param(between(0.0, 1.0), "s", "transport delay")
    min_reading: float = param(
        non_negative,
        "signal unit",
        "below this magnitude the sensor sees nothing and reads 0 (an active wheel-speed "
        "sensor's minimum speed, about 0.1 km/h)",
        default=0.0,
    )


@dataclass(frozen=True)
class Sensors:
    steering_angle: SensorError = param(doc="steering-wheel angle, deg")
    yaw_rate: SensorError = param(doc="yaw rate, deg/s")
    lat_accel: SensorError = param(doc="lateral acceleration, m/s²")
    long_accel: SensorError = param(doc="longitudinal acceleration, m/s²")
    wheel_speed: SensorError = param(doc="each wheel speed, km/h")
    brake_pressure: SensorError = param(doc="each measured wheel pressure, bar")


@dataclass(frozen=True)
class Vehicle:
    """One vehicle parameter set: every section and key is required."""

    name: str
    body: Body = field(metadata={FILE_KEY: "vehicle"})  # the file's [vehicle] table
    tires: Tires
    brakes: Brakes
    resistance: Resistance
    road: Road
    hydraulics: Hydraulics
    sensors: Sensors
    tire_model: MagicFormula | None = None
    """The tire read from ``tires.tir_file`` (set by :func:`load_vehicle`; not a file key)."""

    # -- derived quantities ----------------------------------------------------------------
    @property
    def wheelbase_m(self) -> float:
        return self.body.cg_to_front_axle_m + self.body.cg_to_rear_axle_m

    @property
    def understeer_gradient(self) -> float:
        """Kus = m (b Cr − a Cf) / (L Cf Cr), rad per m/s² (> 0: understeer)."""
        b, t = self.body, self.tires
        cf, cr = (
            t.front_axle_cornering_stiffness_n_per_rad,
            t.rear_axle_cornering_stiffness_n_per_rad,
        )
        a_m, b_m = b.cg_to_front_axle_m, b.cg_to_rear_axle_m
        return b.mass_kg * (b_m * cr - a_m * cf) / (self.wheelbase_m * cf * cr)

    def with_mu(self, mu: float) -> Vehicle:
        """The same vehicle on another default road friction."""
        if not 0.0 < mu < 2.0:
            raise ParameterError(self.name, "road.mu", f"{mu!r} must be in (0, 2)")
        return dataclasses.replace(self, road=Road(mu=mu))


def available_vehicles() -> list[str]:
    """Names of the packaged parameter sets."""
    return packaged(VEHICLE_DIR)


def vehicle_path(name_or_path: str | Path) -> Path:
    """The file behind a packaged name (``article``) or a path to a TOML file."""
    return resolve(name_or_path, VEHICLE_DIR, "vehicle")


def load_vehicle(name_or_path: str | Path) -> Vehicle:
    """Load a packaged vehicle by name or a TOML file by path, checking every key."""
    path = vehicle_path(name_or_path)
    data = read_toml(path)
    vehicle = build(Vehicle, data, str(path), given={"name": path.stem, "tire_model": None})
    return dataclasses.replace(vehicle, tire_model=_tire_model(vehicle.tires, path))


def _tire_model(tires: Tires, path: Path) -> MagicFormula | None:
    """The ``.tir`` of a magic-formula vehicle, checked strictly: a missing or bad file names
    the vehicle file, the key and its value. The path is relative to the vehicle file; a bare
    file name that is not there is looked up among the packaged tires (``plant/vehicles/``)."""
    key = "tires.tir_file"
    if tires.lateral_model != "magic-formula":
        return None
    if not tires.tir_file:
        raise ParameterError(str(path), key, "missing key (required by 'magic-formula')")
    tir = path.parent / tires.tir_file
    if not tir.is_file() and Path(tires.tir_file).name == tires.tir_file:
        tir = VEHICLE_DIR / tires.tir_file  # a copied packaged vehicle keeps its packaged tire
    if not tir.is_file():
        where = path.parent / tires.tir_file
        raise ParameterError(str(path), key, f"{tires.tir_file!r}: no such file {where}")
    try:
        return MagicFormula.from_tir(tir)
    except TirError as exc:
        raise ParameterError(str(path), key, f"{tires.tir_file!r}: {exc}") from None
