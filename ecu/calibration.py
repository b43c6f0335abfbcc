"""ECU calibration: the ECU's own nominal vehicle and every tuning value, from a TOML file.

The ECU never reads the plant's vehicle parameters: a calibration describes the car the ECU
was tuned for, so a deliberate mismatch with the simulated car is one file away.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import (
    CG_HEIGHT_RANGE_M,
    MASS_RANGE_KG,
    MAX_SCHEDULE_POINTS,
    SCHEDULE_SPEED_RANGE_MPS,
    cg_height_problem,
)
from espsim.dbc.paramfile import (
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
from espsim.ecu.plugins import SIDE_SLIP_ESTIMATORS, YAW_CONTROLLERS, check_name

CALIBRATION_DIR = Path(__file__).resolve().parent / "calibrations"

EstimatorKind = Literal["kf", "kf-filterpy", "ukf"]
"""``kf``: linear Kalman filter in plain floats; ``kf-filterpy``: the same filter run by filterpy's
``KalmanFilter`` (slower, identical estimates); ``ukf``: filterpy's UKF with saturating tires."""


@dataclass(frozen=True)
class NominalVehicle:
    mass_kg: float = param(between(*MASS_RANGE_KG), "kg")
    yaw_inertia_kgm2: float = param(positive, "kg·m²")
    cg_to_front_axle_m: float = param(positive, "m")
    cg_to_rear_axle_m: float = param(positive, "m")
    track_width_m: float = param(positive, "m")
    cg_height_m: float = param(between(*CG_HEIGHT_RANGE_M), "m", "below the track width too")
    steering_ratio: float = param(positive, "-")
    wheel_radius_m: float = param(positive, "m")
    front_axle_cornering_stiffness_n_per_rad: float = param(positive, "N/rad")
    rear_axle_cornering_stiffness_n_per_rad: float = param(positive, "N/rad")
    front_torque_gain_nm_per_bar: float = param(positive, "N·m/bar")
    rear_torque_gain_nm_per_bar: float = param(positive, "N·m/bar")

    @property
    def wheelbase_m(self) -> float:
        return self.cg_to_front_axle_m + self.cg_to_rear_axle_m

    @property
    def understeer_gradient(self) -> float:
        """Kus = m (b Cr − a Cf) / (L Cf Cr), rad per m/s²."""
        cf = self.front_axle_cornering_stiffness_n_per_rad
        cr = self.rear_axle_cornering_stiffness_n_per_rad
        a, b = self.cg_to_front_axle_m, self.cg_to_rear_axle_m
        return self.mass_kg * (b * cr - a * cf) / (self.wheelbase_m * cf * cr)


@dataclass(frozen=True)
class Estimator:
    kind: EstimatorKind = param(
        doc="kf (plain floats), kf-filterpy (filterpy KalmanFilter) or ukf (saturating tires)"
    )
    cornering_stiffness_scale: float = param(above_below(0.0, 2.0), "-", "model stiffness factor")
    process_noise_vy: float = param(positive, "(m/s)²/s", "Q per second, vy")
    process_noise_r: float = param(positive, "(rad/s)²/s", "Q per second, r")
    yaw_rate_noise_rad_s: float = param(positive, "rad/s", "1σ of the gyro")
    lat_accel_noise_m_s2: float = param(positive, "m/s²", "1σ of the lateral accelerometer")
    initial_variance_vy: float = param(positive, "(m/s)²", "P0, vy")
    initial_variance_r: float = param(positive, "(rad/s)²", "P0, r")
    side_slip: str = param(
        check_name(SIDE_SLIP_ESTIMATORS),
        doc="side slip: kinematic (the kinematic/model blend, ecu/side_slip.py), filter (the "
        "filter's vy), or a plug-in: an espsim.side_slip_estimators entry point or module:Class",
        default="kinematic",
    )


@dataclass(frozen=True)
class Reference:
    mu_mode: Literal["calibration", "estimate"] = param(doc="friction from here or from |ay|")
    mu: float = param(above_below(0.0, 2.0), "-", "friction (mode calibration) or its floor")
    mu_max: float = param(above_below(0.0, 2.0), "-", "ceiling of the estimated friction")
    friction_limit_factor: float = param(above_below(0.0, 2.0), "-", "k in |r| ≤ k·μ·g/vx")
    side_slip_gain: float = param(positive, "-", "c in |β| ≤ atan(c·μ·g)")


@dataclass(frozen=True)
class Controller:
    """The ESC yaw controller (ecu/control.py) and its LQR design at the friction limit
    (ecu/gains.py)."""

    cornering_stiffness_scale: float = param(
        above_below(0.0, 2.0), "-", "LQR design model: both axles' stiffness factor"
    )
    limit_rear_stiffness_scale: float = param(
        between(-0.5, 1.0),
        "-",
        "LQR design model: rear-axle stiffness on top of cornering_stiffness_scale, near 0 for "
        "the rear at its friction limit (the unstable car the feedback must hold)",
    )
    q_vy: float = param(between(0.0, 1e6), "-", "LQR state weight on vy error")
    q_r: float = param(between(1e-6, 1e6), "-", "LQR state weight on r error")
    r_mz: float = param(between(1e-12, 1.0), "-", "LQR input weight on Mz")
    schedule_min_speed_mps: float = param(between(*SCHEDULE_SPEED_RANGE_MPS), "m/s")
    schedule_max_speed_mps: float = param(between(*SCHEDULE_SPEED_RANGE_MPS), "m/s")
    schedule_step_mps: float = param(
        positive, "m/s", f"the table has at most {MAX_SCHEDULE_POINTS} speeds"
    )
    feedforward_gain: float = param(between(0.0, 1.0), "-", "share of the model feedforward")
    max_yaw_moment_nm: float = param(positive, "N·m")
    min_speed_kph: float = param(non_negative, "km/h", "no intervention below")
    entry_yaw_rate_error_deg_s: float = param(positive, "deg/s")
    exit_yaw_rate_error_deg_s: float = param(positive, "deg/s")
    entry_side_slip_margin_deg: float = param(non_negative, "deg", "beyond the β bound")
    deadband_yaw_rate_deg_s: float = param(non_negative, "deg/s")
    exit_hold_s: float = param(non_negative, "s", "errors below exit thresholds this long")
    yaw_controller: str = param(
        check_name(YAW_CONTROLLERS),
        doc="lqr (ecu/control.py), pd (seed 001's PD law, ecu/pd.py), or a plug-in: an "
        "espsim.yaw_controllers entry point or module:Class",
        default="lqr",
    )
    pd_kp_nm_per_rad_s: float = param(
        non_negative, "N·m/(rad/s)", "pd: moment per yaw-rate error (seed 001: 4500)", 4500.0
    )
    pd_kd_nm_per_rad_s2: float = param(
        non_negative, "N·m/(rad/s²)", "pd: moment per yaw-rate error rate (seed 001: 700)", 700.0
    )


@dataclass(frozen=True)
class Allocation:
    oversteer_front_share: float = param(
        between(0.0, 1.0),
        "-",
        "outer front share in oversteer; 1: the outer rear only beyond the front's friction cap",
    )
    understeer_rear_share: float = param(between(0.0, 1.0), "-", "inner rear share")
    max_pressure_bar: float = param(positive, "bar")
    build_rate_bar_per_s: float = param(positive, "bar/s")
    release_rate_bar_per_s: float = param(positive, "bar/s")
    lateral_reserve: float = param(between(0.0, 1.0), "-", "share of μ·Fz kept for lateral force")
    torque_reduction_per_nm: float = param(non_negative, "%/(N·m)")


@dataclass(frozen=True)
class Diagnostics:
    init_timeout_s: float = param(positive, "s", "no input after start: lost communication")
    recovery_debounce_s: float = param(positive, "s", "inputs ok this long: leave degraded")
    confirm_s: float = param(non_negative, "s", "failed this long: confirmed DTC")
    yaw_plausibility_deg_s: float = param(positive, "deg/s")
    yaw_plausibility_s: float = param(positive, "s")
    steering_integral_mismatch_deg: float = param(
        positive, "deg", "integrated steering speed vs angle change"
    )
    steering_model_error_deg_s: float = param(positive, "deg/s")
    steering_plausibility_s: float = param(positive, "s")
    degraded_release_s: float = param(positive, "s", "brake requests ramp to zero in this time")
    master_cylinder_mismatch_bar: float = param(
        positive,
        "bar",
        "a wheel the ESP does not control must read the master-cylinder pressure within this "
        "(or 30 % of it, whichever is larger)",
        default=10.0,
    )
    master_cylinder_plausibility_s: float = param(
        positive,
        "s",
        "mismatch for this long: implausible (longer than a brake step takes to fill the wheels)",
        default=0.5,
    )


@dataclass(frozen=True)
class AntiLock:
    """ABS (ecu/abs.py): Bosch-style build/hold/dump per wheel; an optional ``[abs]`` section
    (the defaults are the sedan's tuning). Wheel accelerations are circumferential, m/s²."""

    enabled: bool = param(
        doc="false: the ECU has no ABS (the driver can lock the wheels)", default=True
    )
    decel_threshold_mps2: float = param(positive, "m/s²", "−a: hold, then dump, below −a", 25.0)
    accel_threshold_mps2: float = param(positive, "m/s²", "+a: wheel re-accelerated", 4.0)
    strong_accel_threshold_mps2: float = param(positive, "m/s²", "+A: fast reapply", 40.0)
    slip_threshold: float = param(between(0.0, 1.0), "-", "λ1: dump in hold beyond it", 0.1)
    entry_slip: float = param(between(0.0, 1.0), "-", "no control below this slip", 0.02)
    dump_rate_bar_per_s: float = param(positive, "bar/s", "target fall while dumping", 600.0)
    fast_build_rate_bar_per_s: float = param(positive, "bar/s", "reapply above +A", 300.0)
    slow_build_rate_bar_per_s: float = param(positive, "bar/s", "pulsed reapply", 40.0)
    slow_build_full_speed_mps: float = param(
        positive, "m/s", "below it the slow build rate falls in proportion to speed", 5.0
    )
    release_after_s: float = param(positive, "s", "at the driver's pressure this long", 0.2)
    min_speed_mps: float = param(non_negative, "m/s", "no control below this speed", 0.5)
    slip_floor_speed_mps: float = param(
        non_negative, "m/s", "slip = speed difference / max(reference, this)", 2.0
    )
    yaw_initial_difference_bar: float = param(
        non_negative, "bar", "front pressure difference allowed at the first dump", 8.0
    )
    yaw_difference_rate_bar_per_s: float = param(
        non_negative, "bar/s", "growth of the allowed front difference without yaw feedback", 1.0
    )
    yaw_feedback_rate_bar_per_s: float = param(
        non_negative, "bar/s", "change of the allowed front difference with yaw feedback", 30.0
    )
    yaw_error_low_deg_s: float = param(
        non_negative, "deg/s", "below this yaw-rate error the front difference grows", 2.0
    )
    yaw_error_high_deg_s: float = param(
        non_negative, "deg/s", "beyond this (towards the braked side) it shrinks", 3.5
    )
    yaw_heading_budget_deg: float = param(
        positive, "deg", "split μ: the heading the car may have at the stop (predicted)", 9.0
    )
    yaw_heading_margin_deg: float = param(
        non_negative, "deg", "the difference grows while the prediction is this far below", 1.0
    )
    yaw_min_difference_bar: float = param(
        non_negative, "bar", "the allowed front difference shrinks at most to this", 2.0
    )
    reapply_fraction: float = param(
        between(0.0, 1.0), "-", "after a dump the build starts at this share of the lock", 0.7
    )


DrivenAxle = Literal["front", "rear", "all"]
"""The wheels the engine drives: front (FWD), rear (RWD) or all four (AWD)."""


@dataclass(frozen=True)
class Traction:
    """TCS (ecu/tcs.py): engine-torque reduction on the driven wheels' mean slip and a brake on
    a single spinning driven wheel; an optional ``[tcs]`` section (the defaults are the sedan's
    tuning). Slips are ``(v_wheel − v_ref) / max(v_ref, min_reference_speed_mps)``, −."""

    enabled: bool = param(doc="false: the ECU has no TCS (driven wheels may spin)", default=True)
    driven_axle: DrivenAxle = param(
        doc="front, rear or all: the wheels the engine drives", default="front"
    )
    min_reference_speed_mps: float = param(
        positive, "m/s", "v_min in the slip's denominator (a launch from standstill)", 0.5
    )
    driver_brake_bar: float = param(
        non_negative, "bar", "inactive while the master cylinder is above this", 2.0
    )
    wheel_speed_filter_s: float = param(
        non_negative,
        "s",
        "1/ω of the driven wheels' alpha-beta speed trackers (sensor noise; 0: raw speeds)",
        0.015,
    )
    free_speed_filter_s: float = param(
        non_negative,
        "s",
        "1/ω of the undriven wheels' mean-speed tracker (the slips' reference; 0: raw)",
        0.1,
    )
    target_slip: float = param(
        between(0.0, 1.0), "-", "the engine holds the mean slip here (at no acceleration)", 0.025
    )
    target_slip_per_mps2: float = param(
        non_negative, "s²/m", "the target grows with the car's acceleration (a grip measure)", 0.005
    )
    max_target_slip: float = param(between(0.0, 1.0), "-", "the grown target at most", 0.1)
    acceleration_filter_s: float = param(
        positive, "s", "time constant of the reference speed's derivative", 0.1
    )
    engine_gain_pct: float = param(
        non_negative, "%", "torque reduction per unit of slip above the target (P)", 425.0
    )
    engine_integral_pct_per_s: float = param(
        non_negative, "%/s", "reduction rate per unit of slip error (I)", 2000.0
    )
    fast_cut_slip: float = param(
        between(0.0, 1.0), "-", "beyond it the proportional cut is kept (integrator set)", 0.06
    )
    engine_slip_filter_s: float = param(
        non_negative, "s", "low-pass on the mean slip the PI sees (0: none; not the fast cut)", 0.03
    )
    engine_brake_limit_bar: float = param(
        positive,
        "bar",
        "a spinning wheel's brake above this cuts the engine too (its excess over max_brake_bar "
        "counts as slip error): the differential would pass the high-μ wheel more than it grips",
        30.0,
    )
    engine_release_share: float = param(
        between(0.0, 1.0), "-", "the integrator gives torque back at this share of its rate", 0.2
    )
    max_reduction_pct: float = param(between(0.0, 100.0), "%", "reduction at most", 100.0)
    axle_brake_slip: float = param(
        between(0.0, 10.0),
        "-",
        "with the engine's cut at its limit, both driven wheels are braked above this mean slip",
        0.2,
    )
    axle_brake_gain_bar: float = param(
        non_negative, "bar", "the axle brake's pressure per unit of slip above it (P; 0: off)", 20.0
    )
    axle_brake_integral_bar_per_s: float = param(
        non_negative, "bar/s", "the axle brake's rate per unit of slip error (I)", 200.0
    )
    brake_entry_slip_difference: float = param(
        between(0.0, 1.0),
        "-",
        "brake a driven wheel this far above its axle's other and the car",
        0.1,
    )
    brake_min_reference_speed_mps: float = param(
        positive, "m/s", "the brake's slips divide by at least this (near standstill)", 1.0
    )
    brake_target_slip_difference: float = param(
        between(0.0, 1.0), "-", "the brake holds the spinning wheel this far above the other", 0.02
    )
    brake_target_slip: float = param(
        between(0.0, 1.0),
        "-",
        "the braked wheel's own slip is held below this too (0: only the difference)",
        0.02,
    )
    brake_stall_acceleration_mps2: float = param(
        non_negative,
        "m/s²",
        "with brake_target_slip: a braked wheel below its targets while the car accelerates "
        "less than this is released at the full rate (the brake eats drive torque)",
        0.3,
    )
    brake_gain_bar: float = param(
        non_negative, "bar", "brake pressure per unit of slip above its target (P)", 50.0
    )
    brake_integral_bar_per_s: float = param(
        non_negative, "bar/s", "pressure rate per unit of slip error (I)", 600.0
    )
    brake_release_share: float = param(
        between(0.0, 1.0), "-", "the integrator releases at this share of its build rate", 0.3
    )
    brake_build_rate_bar_per_s: float = param(
        non_negative,
        "bar/s",
        "the HCU's pressure build rate above the master cylinder (return pump): the brake's "
        "integrator runs no further ahead of the pressure built (0: no anti-windup)",
        300.0,
    )
    brake_dump_rate_bar_per_s: float = param(
        positive, "bar/s", "the HCU's dump rate (outlet valve), for the same pressure model", 600.0
    )
    max_brake_bar: float = param(positive, "bar", "brake target at most", 100.0)
    brake_max_speed_mps: float = param(
        non_negative, "m/s", "no brake intervention above this reference speed", 20.0
    )


@dataclass(frozen=True)
class Calibration:
    name: str
    vehicle: NominalVehicle
    estimator: Estimator
    reference: Reference
    controller: Controller
    allocation: Allocation
    diagnostics: Diagnostics
    abs: AntiLock = field(default_factory=AntiLock)
    """Optional ``[abs]`` section."""
    tcs: Traction = field(default_factory=Traction)
    """Optional ``[tcs]`` section."""


def available_calibrations() -> list[str]:
    return packaged(CALIBRATION_DIR)


def load_calibration(name_or_path: str | Path) -> Calibration:
    """A packaged calibration by name or a TOML file by path, every key checked."""
    path = resolve(name_or_path, CALIBRATION_DIR, "calibration")
    data = read_toml(path)
    parsed = build(Calibration, data, str(path), given={"name": path.stem})
    c = parsed.controller
    if not c.schedule_min_speed_mps < c.schedule_max_speed_mps:
        raise ParameterError(
            str(path),
            "controller.schedule_max_speed_mps",
            f"{c.schedule_max_speed_mps!r} must exceed schedule_min_speed_mps",
        )
    span = c.schedule_max_speed_mps - c.schedule_min_speed_mps
    points = span / c.schedule_step_mps + 1
    if points > MAX_SCHEDULE_POINTS:
        raise ParameterError(
            str(path),
            "controller.schedule_step_mps",
            f"{c.schedule_step_mps!r} gives {points:.0f} table speeds, more than "
            f"{MAX_SCHEDULE_POINTS}; take a step of at least "
            f"{span / (MAX_SCHEDULE_POINTS - 1):.3g} m/s",
        )
    r = parsed.reference
    if r.mu > r.mu_max:
        raise ParameterError(
            str(path), "reference.mu", f"{r.mu!r} (the floor) must not exceed mu_max ({r.mu_max!r})"
        )
    v = parsed.vehicle
    problem = cg_height_problem(v.cg_height_m, v.track_width_m)
    if problem:
        raise ParameterError(str(path), "vehicle.cg_height_m", problem)
    check_gain_schedule(parsed, str(path))
    if c.exit_yaw_rate_error_deg_s > c.entry_yaw_rate_error_deg_s:
        raise ParameterError(
            str(path),
            "controller.exit_yaw_rate_error_deg_s",
            f"{c.exit_yaw_rate_error_deg_s!r} must not exceed entry_yaw_rate_error_deg_s",
        )
    return parsed


def check_gain_schedule(calibration: Calibration, file: str) -> None:
    """Solve the LQR gain table now (it is remembered for the ECU), so weights that give no
    finite, stabilising gain are blamed on the file and its keys, not found at the first run."""
    from espsim.ecu.gains import GainDesignError, GainSchedule

    try:
        GainSchedule.build(calibration.vehicle, calibration.controller)
    except GainDesignError as exc:
        raise ParameterError(file, "controller.q_vy, q_r, r_mz", str(exc)) from None
