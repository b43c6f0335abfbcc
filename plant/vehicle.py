"""Vehicle parameter sets: TOML files in ``plant/vehicles/`` (or any path), checked strictly."""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import CG_HEIGHT_RANGE_M, MASS_RANGE_KG, cg_height_problem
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
from espsim.dbc.units import GRAVITY
from espsim.plant.tires import MagicFormula, TirError

"""m/s²."""


def descending_positive(ratios: tuple[float, ...]) -> str | None:
    """Gear ratios: every one > 0, each gear longer than the one before."""
    if any(r <= 0.0 for r in ratios):
        return "must all be > 0"
    if any(b >= a for a, b in itertools.pairwise(ratios)):
        return "must fall from first gear to top gear"
    return None


VEHICLE_DIR = Path(__file__).resolve().parent / "vehicles"


@dataclass(frozen=True)
class Body:
    description: str = param(doc="what this vehicle is")
    source: str = param(doc="where the numbers come from")
    mass_kg: float = param(between(*MASS_RANGE_KG), "kg", "total mass m")
    yaw_inertia_kgm2: float = param(positive, "kg·m²", "yaw moment of inertia Iz")
    cg_to_front_axle_m: float = param(positive, "m", "a, CG to front axle")
    cg_to_rear_axle_m: float = param(positive, "m", "b, CG to rear axle")
    track_width_m: float = param(positive, "m", "t_w, the same front and rear")
    cg_height_m: float = param(
        between(*CG_HEIGHT_RANGE_M), "m", "h, CG above ground (load transfer); below the track"
    )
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
class Drivetrain:
    """Engine and driveline (see :mod:`plant.drivetrain` for how the keys are used)."""

    layout: Literal["FWD", "RWD", "AWD"] = param(doc="driven axles: front, rear or both")
    gear_ratios: tuple[float, ...] = param(
        descending_positive, "-", "gearbox ratios, first gear first (automatic: see shift keys)"
    )
    upshift_rpm: float = param(positive, "rpm", "shift up when the engine turns faster")
    downshift_rpm: float = param(
        positive, "rpm", "shift down when slower (below upshift × the next gear's step)"
    )
    final_drive_ratio: float = param(positive, "-", "differential ratio")
    efficiency: float = param(above_below(0.0, 1.0), "-", "gearbox and differential, 0..1")
    idle_rpm: float = param(positive, "rpm", "idle speed; below it the launch clutch slips")
    max_rpm: float = param(positive, "rpm", "rev limit: full-load torque fades to 0 over 5 %")
    max_torque_nm: float = param(positive, "N·m", "full-load torque plateau")
    max_torque_from_rpm: float = param(
        positive, "rpm", "full-load torque rises linearly from half the plateau at idle to it here"
    )
    max_power_kw: float = param(positive, "kW", "full-load torque is at most P/ω")
    drag_torque_at_max_rpm_nm: float = param(
        non_negative, "N·m", "engine drag (pedal released), linear from 0 at idle to this"
    )
    torque_lag_s: float = param(positive, "s", "first-order lag of the engine torque")
    engine_inertia_kgm2: float = param(
        positive, "kg·m²", "engine: crank, flywheel or flexplate and the converter's pump"
    )
    driveline_inertia_kgm2: float = param(
        non_negative,
        "kg·m²",
        "turbine, gearbox input and gears, at the gearbox input (× ratio² at the wheels)",
    )
    converter_k_factor: float = param(
        positive, "rpm/√(N·m)", "torque converter at stall: engine rpm = K·√(pump torque)"
    )
    converter_stall_torque_ratio: float = param(
        between(1.0, 5.0),
        "-",
        "turbine over pump torque at stall, falling to 1 at the coupling point",
    )
    converter_coupling_speed_ratio: float = param(
        above_below(0.0, 1.0), "-", "turbine over engine speed where the torque ratio reaches 1"
    )
    request_timeout_s: float = param(
        positive, "s", "no valid ESP torque request for this long: the driver's torque again"
    )
    awd_front_share: float | None = param(
        between(0.0, 1.0),
        "-",
        "AWD only (and required there): fixed share of the torque at the front axle",
        default=None,
    )


@dataclass(frozen=True)
class Road:
    mu: float = param(above_below(0.0, 2.0), "-", "default tire-road friction coefficient")


@dataclass(frozen=True)
class Hydraulics:
    lag_s: float = param(positive, "s", "first-order time constant of each wheel's pressure")
    build_rate_bar_per_s: float = param(
        positive, "bar/s", "fastest rise through the open inlet valve (from the master cylinder)"
    )
    release_rate_bar_per_s: float = param(
        positive, "bar/s", "fastest fall through the open inlet valve (back to the master cylinder)"
    )
    pump_build_rate_bar_per_s: float = param(
        positive, "bar/s", "fastest rise above the master cylinder with the return pump"
    )
    dump_rate_bar_per_s: float = param(
        positive, "bar/s", "fastest fall through the outlet valve (to the accumulator)"
    )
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
    drivetrain: Drivetrain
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
    _check_drivetrain(vehicle.drivetrain, str(path))
    problem = cg_height_problem(vehicle.body.cg_height_m, vehicle.body.track_width_m)
    if problem:
        raise ParameterError(str(path), "vehicle.cg_height_m", problem)
    tire_model = _tire_model(vehicle.tires, path)
    if tire_model is not None:
        _check_tire_load(vehicle, tire_model, str(path))
    return dataclasses.replace(vehicle, tire_model=tire_model)


TIRE_LOAD_FACTOR = 4.0
"""A wheel's static load may be at most this many times its tire's nominal load (FNOMIN ×
LFZO): far beyond it the fitted Magic Formula has no meaning (and overflows)."""


def _check_tire_load(vehicle: Vehicle, tire: MagicFormula, file: str) -> None:
    """The heavier axle's static wheel load against the tire's nominal load: a mass the tire
    file cannot carry is blamed on the mass."""
    b = vehicle.body
    share = max(b.cg_to_front_axle_m, b.cg_to_rear_axle_m) / vehicle.wheelbase_m
    load = b.mass_kg * GRAVITY * share / 2.0
    nominal = tire.fz_nominal_n * tire.scaling.lfzo
    if load > TIRE_LOAD_FACTOR * nominal:
        raise ParameterError(
            file,
            "vehicle.mass_kg",
            f"{b.mass_kg!r} kg puts {load:.0f} N on a wheel, more than {TIRE_LOAD_FACTOR:g} × "
            f"the {nominal:.0f} N nominal load of {vehicle.tires.tir_file}; use a tire file "
            "made for this mass",
        )


def _check_drivetrain(d: Drivetrain, file: str) -> None:
    """What one key cannot check alone: the AWD split and the engine's speeds."""
    if d.layout == "AWD" and d.awd_front_share is None:
        raise ParameterError(file, "drivetrain.awd_front_share", "missing key (AWD needs it)")
    if d.layout != "AWD" and d.awd_front_share is not None:
        raise ParameterError(
            file,
            "drivetrain.awd_front_share",
            f"{d.awd_front_share!r}: only for layout AWD, not {d.layout}",
        )
    if not d.idle_rpm < d.upshift_rpm <= d.max_rpm:
        raise ParameterError(
            file,
            "drivetrain.upshift_rpm",
            f"{d.upshift_rpm!r} must be above idle_rpm ({d.idle_rpm!r}) and at most max_rpm "
            f"({d.max_rpm!r})",
        )
    g = d.gear_ratios
    after_upshift = d.upshift_rpm * min((b / a for a, b in itertools.pairwise(g)), default=1.0)
    if not d.idle_rpm < d.downshift_rpm < after_upshift:
        raise ParameterError(
            file,
            "drivetrain.downshift_rpm",
            f"{d.downshift_rpm!r} must be above idle_rpm ({d.idle_rpm!r}) and below "
            f"{after_upshift:.0f} rpm (upshift_rpm × the closest gear step), or the gearbox hunts",
        )
    if not d.idle_rpm < d.max_torque_from_rpm < d.max_rpm:
        raise ParameterError(
            file,
            "drivetrain.max_torque_from_rpm",
            f"{d.max_torque_from_rpm!r} must be between idle_rpm ({d.idle_rpm!r}) "
            f"and max_rpm ({d.max_rpm!r})",
        )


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
